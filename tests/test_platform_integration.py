"""Learner + expert service + Tune on a simulated 2-node cluster.

Two real trials (one per node, 1 CPU each) query ONE shared expert service; the service is
killed mid-trial, restarts, the trials count their fallbacks (j = 1) and finish.  Runs in a
subprocess so its cluster never disturbs the session's shared local Ray.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

SERVICE = "it-point-reach"
STEPS = 1500


def _scenario() -> dict:
    import ray
    from ray import tune
    from ray.cluster_utils import Cluster

    from tte.algorithms import build_config
    from tte.experts import ExpertFactory
    from tte.platform.run.services import (
        ServiceExpertFactory,
        resolve_service,
        service_stats,
        start_service,
    )

    cluster = Cluster(initialize_head=True, enable_token_auth=False,
                      head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        ray.init(address=cluster.address, log_to_driver=False)
        cluster.wait_for_nodes()
        start_service(SERVICE, ExpertFactory("point_reach"), num_cpus=0)
        config = build_config(
            "ours_o", "tte/PointReach-v0", ServiceExpertFactory(SERVICE, timeout_s=0.5, report_interval_s=0.5),
            seed=tune.grid_search([0, 1]), beta_horizon=STEPS, max_skip=3, hidden=(32, 32),
            batch_size=32, learning_starts=200, eval_interval=500, eval_episodes=2,
            steps_per_iteration=250)

        killed = {}

        def kill_when_busy() -> None:  # kill the service once both trials are using it
            deadline = time.time() + 240
            while time.time() < deadline:
                s = service_stats(SERVICE)
                if s.get("calls", 0) >= 400:
                    (handle,) = resolve_service(SERVICE)
                    killed["at_calls"] = s["calls"]
                    ray.kill(handle, no_restart=False)
                    return
                time.sleep(0.2)

        killer = threading.Thread(target=kill_when_busy, daemon=True)
        killer.start()
        tuner = tune.Tuner(config.algo_class, param_space=config,
                           run_config=tune.RunConfig(stop={"tte/real_env_steps": STEPS}, verbose=0,
                                                     storage_path="/tmp/tte-it-results"))
        grid = tuner.fit()
        killer.join(timeout=5)
        time.sleep(1.0)
        s = service_stats(SERVICE)
        finals = [r.metrics["tte"] for r in grid]
        return {
            "errors": [str(r.error) for r in grid if r.error],
            "steps": [f["real_env_steps"] for f in finals],
            "fallbacks": [f["expert_fallbacks"] for f in finals],
            "killed": killed,
            "restarted": s["replicas"][0].get("restarted"),
            "calls_after_restart": s["calls"],
            "clients": s["clients"]["count"],
            "nodes": len({n["NodeID"] for n in ray.nodes() if n["Alive"]}),
        }
    finally:
        ray.shutdown()
        cluster.shutdown()


def test_two_nodes_share_one_service_that_dies_and_comes_back():
    proc = subprocess.run([sys.executable, __file__, "--scenario"], capture_output=True, text=True,
                          timeout=480)
    assert proc.returncode == 0, proc.stderr[-4000:]
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert r["errors"] == [] and r["nodes"] == 2
    assert all(s >= STEPS for s in r["steps"]), r  # both trials finished
    assert r["killed"], "the service was never busy enough to be killed"
    assert sum(r["fallbacks"]) > 0, r  # calls during the outage fell back to j = 1
    assert r["restarted"] is True and r["calls_after_restart"] > 0, r  # it came back and served
    assert r["clients"] == 2, r  # one shared service, a client in each trial


if __name__ == "__main__" and sys.argv[1:] == ["--scenario"]:
    print(json.dumps(_scenario()))
