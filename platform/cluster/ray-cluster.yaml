# `ray up` config for a trust-the-expert cluster (AWS; see README.md next to this file).
#
#   ray up platform/cluster/ray-cluster.yaml          # start head + workers
#   ray attach platform/cluster/ray-cluster.yaml      # shell on the head node
#   ray exec platform/cluster/ray-cluster.yaml \
#       'cd ~/tte && RAY_ADDRESS=auto tte sweep cartpole --scale paper'
#   ray down platform/cluster/ray-cluster.yaml
#
# Every node installs this package (editable) from the synced repo, so trials and expert
# services import `tte` the same way everywhere.  Each trial takes 1 CPU; each MPC expert
# service replica takes 1 CPU (sweeps/*.yaml `service:`).  Tune's results must be on
# storage every node sees for multi-node runs: mount a shared filesystem (EFS/NFS) at the
# same path on all nodes and set TTE_STORAGE_PATH to it in the sweep command.  MLflow
# logging happens on the head (the driver), in ~/tte/runs/mlflow.db, unless
# MLFLOW_TRACKING_URI points at an MLflow server.
cluster_name: tte

# Ray's token authentication on every node (Ray's default, said here so that it stays):
# `ray up` ships this machine's token (~/.ray/auth_token; `ray get-auth-token --generate`
# makes one) to the cluster; the dashboard asks for it (`ray get-auth-token` prints it).
auth_mode: token

max_workers: 4
upscaling_speed: 1.0
idle_timeout_minutes: 10

provider:
  type: aws
  region: eu-central-1
  cache_stopped_nodes: false

auth:
  ssh_user: ubuntu

available_node_types:
  head:
    resources: {}
    node_config:
      InstanceType: c6i.4xlarge          # 16 vCPUs: the driver, MLflow, 14 trials
      ImageId: ami-0084a47cc718c111a     # Ubuntu 22.04 (eu-central-1); replace for your region
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs: {VolumeSize: 100}
  cpu_worker:
    min_workers: 0
    max_workers: 4
    resources: {}
    node_config:
      InstanceType: c6i.8xlarge          # 32 vCPUs: 32 trials or MPC replicas
      ImageId: ami-0084a47cc718c111a
      InstanceMarketOptions:
        MarketType: spot                 # trials resume from checkpoints if a node goes

head_node_type: head

file_mounts:
  ~/tte: .                               # this repository (run `ray up` from its root)

rsync_exclude:
  - .venv
  - runs
  - "**/__pycache__"
  - .git

initialization_commands: []

setup_commands:
  - sudo apt-get update -y && sudo apt-get install -y python3.11 python3.11-venv swig build-essential
  - test -x ~/venv/bin/python || python3.11 -m venv ~/venv
  - echo 'source ~/venv/bin/activate' >> ~/.bashrc
  - ~/venv/bin/pip install -q --upgrade pip
  - cd ~/tte && ~/venv/bin/pip install -q -e .
  - cd ~/tte && (test -f envs/data/cartpole_band_configs.json || ~/venv/bin/python -m tte.envs.band_configs)

head_setup_commands: []
worker_setup_commands: []

head_start_ray_commands:
  - ~/venv/bin/ray stop
  - ulimit -n 65536; ~/venv/bin/ray start --head --port=6379 --dashboard-host=127.0.0.1 --autoscaling-config=~/ray_bootstrap_config.yaml

worker_start_ray_commands:
  - ~/venv/bin/ray stop
  - ulimit -n 65536; ~/venv/bin/ray start --address=$RAY_HEAD_IP:6379
