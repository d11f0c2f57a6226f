# KubeRay RayJob: a Ray cluster on Kubernetes that runs the paper-scale CartPole sweep and
# is torn down when it finishes (see README.md next to this file).
#
#   kubectl apply -f platform/cluster/rayjob.yaml
#   kubectl logs -f job/tte-sweep-cartpole           # Tune's progress table
#   kubectl port-forward svc/tte-sweep-cartpole-head-svc 8265:8265   # Ray dashboard
#
# Ray's token authentication stays on (authOptions, KubeRay >= 1.5.1): KubeRay generates the
# token into a Secret of the cluster and sets RAY_AUTH_MODE / RAY_AUTH_TOKEN in every pod;
# the dashboard asks for that token (see README.md next to this file).
#
# The image must contain this package installed (`pip install .` in a python:3.11 image
# with swig; see README.md).  The entrypoint runs on the head node; RAY_ADDRESS makes
# `tte sweep` connect to this cluster instead of starting a local Ray.  Results: Tune's
# experiment on the shared volume (TTE_STORAGE_PATH), MLflow to the tracking server
# (MLFLOW_TRACKING_URI).
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: tte-sweep-cartpole
spec:
  entrypoint: tte sweep cartpole --scale paper
  runtimeEnvYAML: |
    env_vars:
      RAY_ADDRESS: "auto"
      TTE_STORAGE_PATH: "/mnt/tte/ray_results"
      TTE_RUNS_DIR: "/mnt/tte/runs"
      MLFLOW_TRACKING_URI: "http://mlflow.mlflow.svc.cluster.local:5000"
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 600
  backoffLimit: 0                        # continue a failed run with a --resume job
  rayClusterSpec:
    rayVersion: "2.61.0"
    authOptions: {mode: token}
    headGroupSpec:
      rayStartParams:
        dashboard-host: "0.0.0.0"
        num-cpus: "4"
      template:
        spec:
          containers:
            - name: ray-head
              image: ghcr.io/example/trust-the-expert:0.1.0
              resources:
                requests: {cpu: "4", memory: 8Gi}
                limits: {cpu: "4", memory: 8Gi}
              ports:
                - {containerPort: 6379, name: gcs-server}
                - {containerPort: 8265, name: dashboard}
                - {containerPort: 10001, name: client}
              volumeMounts:
                - {name: tte-results, mountPath: /mnt/tte}
          volumes:
            - name: tte-results
              persistentVolumeClaim: {claimName: tte-results}   # ReadWriteMany
    workerGroupSpecs:
      - groupName: cpu
        replicas: 3
        minReplicas: 0
        maxReplicas: 8
        rayStartParams:
          num-cpus: "16"
        template:
          spec:
            containers:
              - name: ray-worker
                image: ghcr.io/example/trust-the-expert:0.1.0
                resources:
                  requests: {cpu: "16", memory: 32Gi}
                  limits: {cpu: "16", memory: 32Gi}
                volumeMounts:
                  - {name: tte-results, mountPath: /mnt/tte}
            volumes:
              - name: tte-results
                persistentVolumeClaim: {claimName: tte-results}
