"""platform/cluster/: the `ray up` config and the KubeRay RayJob parse and run a real sweep."""

from __future__ import annotations

import shlex
from pathlib import Path

import yaml

import tte.sweeps as sweeps
from tte.platform.cli import build_parser

CLUSTER = Path(__file__).resolve().parents[1] / "platform" / "cluster"


def test_ray_up_config():
    cfg = yaml.safe_load((CLUSTER / "ray-cluster.yaml").read_text())
    for key in ("cluster_name", "provider", "available_node_types", "head_node_type",
                "setup_commands", "head_start_ray_commands", "worker_start_ray_commands",
                "file_mounts"):
        assert key in cfg, key
    assert cfg["provider"]["type"] in ("aws", "local")
    assert cfg["head_node_type"] in cfg["available_node_types"]
    assert any("pip install" in c and "-e ." in c for c in cfg["setup_commands"])
    assert "." in cfg["file_mounts"].values()  # the repo is synced to the nodes
    assert any("ray start --head" in c for c in cfg["head_start_ray_commands"])


def test_rayjob_manifest_runs_a_real_sweep():
    job = yaml.safe_load((CLUSTER / "rayjob.yaml").read_text())
    assert job["apiVersion"].startswith("ray.io/") and job["kind"] == "RayJob"
    spec = job["spec"]
    argv = shlex.split(spec["entrypoint"])
    assert argv[0] == "tte"
    args = build_parser().parse_args(argv[1:])
    assert args.command == "sweep" and args.name in sweeps.names()
    assert (args.name, args.scale) == ("cartpole", "paper")
    sweeps.load(args.name, args.scale)  # the grid validates
    env = yaml.safe_load(spec["runtimeEnvYAML"])["env_vars"]
    assert "RAY_ADDRESS" in env
    cluster = spec["rayClusterSpec"]
    assert cluster["headGroupSpec"]["template"]["spec"]["containers"]
    assert cluster["workerGroupSpecs"][0]["template"]["spec"]["containers"]
