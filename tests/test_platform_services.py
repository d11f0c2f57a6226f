"""Expert services (tte.platform.run.services): batching, pools, a 2-node cluster, restarts."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import ray
from ray import cloudpickle
from ray.cluster_utils import Cluster

from tte.experts import ExpertUnavailable
from tte.platform.run.services import (
    ExpertClient,
    ServiceExpertFactory,
    percentiles,
    replica_name,
    service_metrics,
    service_stats,
    start_service,
    stop_service,
)

# Ray workers cannot import this test module: ship its classes and functions by value.
# (The tests use the session-wide `ray_local` fixture of conftest.py; the 2-node cluster
# runs this file as a script in a subprocess, so it never tears that Ray down.)
if __name__ != "__main__":
    cloudpickle.register_pickle_by_value(sys.modules[__name__])

OBS_DIM = 4


class PDExpert:
    """Cheap deterministic expert: a = clip(-K obs, -1, 1), K [1, 4]; optional delays."""

    name = "pd"
    K = np.array([[0.5, 1.0, -0.25, 2.0]])

    def __init__(self, build_s: float = 0.0, solve_s: float = 0.0) -> None:
        time.sleep(build_s)  # an expensive build (think: CasADi) makes restarts visible
        self.solve_s = solve_s

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.act_batch(np.asarray(obs)[None])[0]

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        time.sleep(self.solve_s)
        if np.isnan(obs).any():
            raise ExpertUnavailable("no answer for NaN observations")
        if np.isinf(obs).any():
            raise ValueError("a bug in the expert")
        return np.clip(-np.asarray(obs, np.float64) @ self.K.T, -1, 1).astype(np.float32)


class PDFactory:
    def __init__(self, build_s: float = 0.0, solve_s: float = 0.0) -> None:
        self.build_s, self.solve_s = build_s, solve_s

    def __call__(self) -> PDExpert:
        return PDExpert(self.build_s, self.solve_s)


def test_percentiles_exact():
    p = percentiles([1.0, 2.0, 3.0, 4.0, 5.0])
    assert p == {"mean": 3.0, "p50": 3.0, "p90": 4.6, "p99": pytest.approx(4.96), "max": 5.0}
    assert np.isnan(percentiles([])["p50"])
    assert replica_name("mpc", 0) == "mpc" and replica_name("mpc", 2) == "mpc#2"


def test_factory_and_client_pickle_without_handles():
    f = ServiceExpertFactory("mpc", timeout_s=0.5)
    assert pickle.loads(pickle.dumps(f)) == f
    client = f()
    assert isinstance(client, ExpertClient) and client.name == "mpc" and client.timeout_s == 0.5
    client._handles = ["not picklable", threading.Lock()]
    assert pickle.loads(pickle.dumps(client))._handles is None


def test_missing_service_raises_unavailable_fast(ray_local):
    client = ExpertClient("no-such-service", timeout_s=0.5)
    t0 = time.perf_counter()
    with pytest.raises(ExpertUnavailable):
        client.act(np.zeros(OBS_DIM))
    assert time.perf_counter() - t0 < 0.5
    assert client.fallbacks == 1 and client.fallback_reasons == {"missing": 1}


def test_batching_fewer_expert_calls_same_answers(ray_local):
    name = "t-batch"
    handles = start_service(name, PDFactory(solve_s=0.003), num_cpus=0, max_wait_s=0.001)
    try:
        local = PDExpert()
        rng = np.random.default_rng(0)
        n_threads, n_calls = 4, 20
        obs = rng.normal(size=(n_threads, n_calls, OBS_DIM))
        got = np.zeros((n_threads, n_calls, 1), np.float32)
        errors: list[BaseException] = []

        def worker(t: int) -> None:
            client = ServiceExpertFactory(name, timeout_s=5.0)()
            try:
                for i in range(n_calls):
                    got[t, i] = client.act(obs[t, i])
            except BaseException as exc:  # surfaced below
                errors.append(exc)

        threads = [threading.Thread(target=worker, args=(t,)) for t in range(n_threads)]
        for th in threads:
            th.start()
        for th in threads:
            th.join(60)
        assert not errors, errors
        np.testing.assert_allclose(got, local.act_batch(obs.reshape(-1, OBS_DIM)).reshape(got.shape))

        # a burst of raw requests submitted at once
        burst = rng.normal(size=(64, OBS_DIM))
        answers = ray.get([handles[0].act.remote(o) for o in burst], timeout=30)
        np.testing.assert_allclose(np.stack(answers), local.act_batch(burst))

        # act_batch through the client
        rows = rng.normal(size=(7, OBS_DIM))
        np.testing.assert_allclose(ServiceExpertFactory(name)().act_batch(rows), local.act_batch(rows))

        s = service_stats(name)
        total = n_threads * n_calls + 64 + 1
        assert s["calls"] == total and s["rows"] == total - 1 + 7
        assert s["batches"] < s["calls"] * 0.75, s
        assert s["mean_batch_size"] > 1.3
        assert s["queue_len"] == 0 and s["errors"] == 0
        assert s["solve_ms"]["p50"] >= 3.0  # the expert's own 3 ms sleep
        assert s["latency_ms"]["p99"] >= s["solve_ms"]["p50"]
    finally:
        stop_service(name)


def test_no_batching_one_expert_call_per_request(ray_local):
    name = "t-nobatch"
    handles = start_service(name, PDFactory(solve_s=0.001), num_cpus=0, batching=False)
    try:
        burst = np.random.default_rng(1).normal(size=(20, OBS_DIM))
        answers = ray.get([handles[0].act.remote(o) for o in burst], timeout=30)
        np.testing.assert_allclose(np.stack(answers), PDExpert().act_batch(burst))
        s = service_stats(name)
        assert s["calls"] == s["batches"] == 20 and s["mean_batch_size"] == 1.0
    finally:
        stop_service(name)


def test_expert_errors_fail_their_request_only(ray_local):
    name = "t-errors"
    start_service(name, PDFactory(), num_cpus=0)
    try:
        client = ServiceExpertFactory(name, timeout_s=5.0)()
        with pytest.raises(ExpertUnavailable):
            client.act(np.full(OBS_DIM, np.nan))
        assert client.fallback_reasons == {"expert": 1}
        with pytest.raises(ValueError, match="a bug in the expert"):  # bugs are not hidden
            client.act(np.full(OBS_DIM, np.inf))
        np.testing.assert_allclose(client.act(np.ones(OBS_DIM)), PDExpert().act(np.ones(OBS_DIM)))
        assert client.fallbacks == 1 and client.calls == 3
        s = service_stats(name)
        assert s["errors"] == 2 and s["calls"] == 1
    finally:
        stop_service(name)


def test_pool_spreads_requests_over_replicas(ray_local):
    name = "t-pool"
    handles = start_service(name, PDFactory(), num_replicas=3, num_cpus=0)
    try:
        assert len(handles) == 3
        client = ServiceExpertFactory(name, timeout_s=5.0, report_interval_s=0.0)()
        obs = np.random.default_rng(2).normal(size=(30, OBS_DIM))
        got = np.stack([client.act(o) for o in obs])
        np.testing.assert_allclose(got, PDExpert().act_batch(obs))
        rows = obs[:9]
        np.testing.assert_allclose(client.act_batch(rows), PDExpert().act_batch(rows))
        s = service_stats(name)
        assert s["num_replicas"] == s["available_replicas"] == 3
        per = [r["calls"] for r in s["replicas"]]
        assert per == [11, 11, 11], per  # round-robin: 10 acts + one 3-row chunk each
        assert len({r["actor_id"] for r in s["replicas"]}) == 3
        assert s["rows"] == 39
        # rejoining with get_if_exists gives the same actors
        again = start_service(name, PDFactory(), num_replicas=3, num_cpus=0)
        assert [h._actor_id for h in again] == [h._actor_id for h in handles]
        m = service_metrics(name)
        assert m["service/t-pool/calls"] == 33.0 and m["service/t-pool/num_replicas"] == 3.0
        assert m["service/t-pool/clients"] == 1.0 and m["service/t-pool/fallbacks"] == 0.0
    finally:
        assert stop_service(name) == 3


def test_killed_service_restarts_outage_fails_fast(ray_local):
    name = "t-restart"
    timeout_s = 0.3
    handles = start_service(name, PDFactory(build_s=2.0), num_cpus=0, max_restarts=-1)
    try:
        before = service_stats(name)["replicas"][0]
        actor_id, pid = before["actor_id"], before["pid"]
        client = ServiceExpertFactory(name, timeout_s=timeout_s, retry_after_s=0.1)()
        obs = np.ones(OBS_DIM)
        expected = PDExpert().act(obs)
        for _ in range(5):
            np.testing.assert_allclose(client.act(obs), expected)

        ray.kill(handles[0], no_restart=False)  # asynchronous: a call or two may still pass
        t_kill = time.perf_counter()
        ok_before, failures, durations = 0, 0, []
        while True:
            t0 = time.perf_counter()
            try:
                out = client.act(obs)
                if failures:
                    break
                ok_before += 1
            except ExpertUnavailable:
                failures += 1
                durations.append(time.perf_counter() - t0)
            assert time.perf_counter() - t_kill < 30, "service did not come back"
        np.testing.assert_allclose(out, expected)
        assert failures >= 3  # the restart takes > 2 s (the expert's build)
        assert max(durations) < timeout_s + 0.5, max(durations)  # never hangs
        assert client.fallbacks == failures
        assert set(client.fallback_reasons) <= {"timeout", "unavailable", "backoff"}
        for _ in range(5):
            np.testing.assert_allclose(client.act(obs), expected)
        assert ok_before < 20 and client.calls == 5 + ok_before + failures + 1 + 5

        client.report()
        deadline = time.perf_counter() + 5
        while True:
            s = service_stats(name)
            if s["clients"]["count"] == 1 or time.perf_counter() > deadline:
                break
            time.sleep(0.05)
        assert s["replicas"][0]["restarted"] is True
        assert s["replicas"][0]["actor_id"] == actor_id  # the same actor, restarted
        assert s["replicas"][0]["pid"] != pid
        assert s["calls"] == 6  # counters restart with the replica
        assert s["clients"]["fallbacks"] == failures and s["clients"]["calls"] == client.calls
    finally:
        stop_service(name)


@ray.remote(num_cpus=0)
def _use_service(name: str, n: int) -> dict:
    """Runs on whichever node its resources pin it to: n calls through a fresh client."""
    client = ServiceExpertFactory(name, timeout_s=10.0, report_interval_s=0.0)()
    obs = np.random.default_rng(n).normal(size=(n, OBS_DIM))
    acts = np.stack([client.act(o) for o in obs])
    return {"node_id": ray.get_runtime_context().get_node_id(), "obs": obs, "acts": acts,
            "fallbacks": client.fallbacks}


def _two_node_cluster_scenario(n: int = 25) -> dict:
    """Head + worker node; one service pinned to the head, a client task on each node."""
    cluster = Cluster(initialize_head=True, enable_token_auth=False,
                      head_node_args={"num_cpus": 1, "resources": {"head_node": 1},
                                      "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1, resources={"worker_node": 1})
        ray.init(address=cluster.address, log_to_driver=False)
        cluster.wait_for_nodes()
        name = "t-shared"
        start_service(name, PDFactory(), num_cpus=0, resources={"head_node": 0.01})
        refs = [_use_service.options(resources={res: 0.01}).remote(name, n)
                for res in ("head_node", "worker_node")]
        results = ray.get(refs, timeout=120)
        s = service_stats(name)
        # a second start_service from the driver joins, it does not duplicate
        start_service(name, PDFactory(), num_cpus=0, resources={"head_node": 0.01})
        again = service_stats(name)
        return {
            "n": n,
            "client_nodes": [r["node_id"] for r in results],
            "answers_ok": all(np.allclose(r["acts"], PDExpert().act_batch(r["obs"]))
                              for r in results),
            "client_fallbacks": [r["fallbacks"] for r in results],
            "num_replicas": s["num_replicas"], "calls": s["calls"],
            "service_node": s["replicas"][0]["node_id"],
            "clients": s["clients"]["count"], "client_calls": s["clients"]["calls"],
            "num_replicas_after_rejoin": again["num_replicas"],
            "actor_id_after_rejoin_same": again["replicas"][0]["actor_id"] == s["replicas"][0]["actor_id"],
        }
    finally:
        ray.shutdown()
        cluster.shutdown()


def test_two_node_cluster_shares_one_service():
    proc = subprocess.run([sys.executable, __file__, "--two-node-cluster"], capture_output=True,
                          text=True, timeout=170)
    assert proc.returncode == 0, proc.stderr[-3000:]
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    n = r["n"]
    head, worker = r["client_nodes"]
    assert head != worker  # clients on both nodes
    assert r["answers_ok"] and r["client_fallbacks"] == [0, 0]
    assert r["num_replicas"] == 1 and r["calls"] == 2 * n  # one actor served both
    assert r["service_node"] == head  # pinned to the head by its resource
    assert r["clients"] == 2 and r["client_calls"] == 2 * n
    assert r["num_replicas_after_rejoin"] == 1 and r["actor_id_after_rejoin_same"]


if __name__ == "__main__" and sys.argv[1:] == ["--two-node-cluster"]:
    print(json.dumps(_two_node_cluster_scenario()))
