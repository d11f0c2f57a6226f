"""Expert-service throughput and latency (``make bench-services``).

Clients are Ray actors (one process each) calling ``act`` in a closed loop for
``--duration`` seconds, all starting together: 1, 4 and 8 of them against

- ``service-batched``: one :class:`tte.platform.run.services.ExpertService` with batching,
- ``service-unbatched``: the same with ``batching=False`` (one expert call per request),
- ``in-process``: every client builds its own expert and calls it directly (the
  alternative to a service: one expert copy per env runner).

Plus the single-call latency of the expert in this process.  The expert is the CasADi
MPC when ``tte.experts.make("mpc")`` works on a CartPole observation (``--expert auto``),
else a deterministic stand-in that burns ~1 ms of CPU per observation (its
``act_batch`` costs 1 ms per row, as a solver that loops over rows would).
Writes ``results/bench_services.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform as _stdlib_platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import ray

from tte.platform.run.services import (
    ServiceExpertFactory,
    percentiles,
    service_stats,
    start_service,
    stop_service,
)

CLIENTS = (1, 4, 8)
OUT = Path(__file__).resolve().parents[1] / "results" / "bench_services.json"


class SpinExpert:
    """Stand-in: a PD law plus a fixed amount of pure-Python work per observation."""

    name = "spin"

    def __init__(self, iters: int) -> None:
        self.iters = int(iters)

    def _burn(self) -> float:
        x = 0.0
        for i in range(self.iters):
            x += (i % 7) * 1e-9
        return x

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.act_batch(np.asarray(obs)[None])[0]

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float64)
        for _ in range(len(obs)):
            self._burn()
        k = np.linspace(0.5, 1.5, obs.shape[1])
        return np.clip(-(obs @ k)[:, None], -1, 1).astype(np.float32)


class SpinFactory:
    def __init__(self, iters: int) -> None:
        self.iters = iters

    def __call__(self) -> SpinExpert:
        return SpinExpert(self.iters)


def calibrate_spin(target_ms: float = 1.0) -> int:
    """Iterations of :meth:`SpinExpert._burn` that take ``target_ms`` here (best of 5)."""
    probe = SpinExpert(20_000)
    best = min(_timed(probe._burn) for _ in range(5))
    return max(1, int(20_000 * target_ms / (best * 1e3)))


def _timed(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


def pick_expert(kind: str) -> tuple[Any, str, np.ndarray, str | None]:
    """(factory, description, observations [64, obs_dim], why not the MPC) for ``kind``."""
    if kind in ("auto", "mpc"):
        try:
            import tte.envs
            from tte.experts import ExpertFactory

            env = tte.envs.make("cartpole")
            obs, _ = env.reset(seed=0)
            factory = ExpertFactory("mpc")
            expert = factory()
            rows = []
            for _ in range(64):  # observations along an MPC-controlled rollout
                rows.append(obs)
                obs, _, term, trunc, _ = env.step(expert.act(obs))
                if term or trunc:
                    obs, _ = env.reset()
            return (factory, "CasADi MPC (tte.experts.make('mpc')) on ConstrainedCartPole",
                    np.stack(rows), None)
        except Exception as exc:  # noqa: BLE001 - any failure means: not usable yet
            if kind == "mpc":
                print(f"error: the MPC expert is not usable: {type(exc).__name__}: {exc}",
                      file=sys.stderr)
                raise SystemExit(2) from None
            reason = f"{type(exc).__name__}: {str(exc)[:160]}"
            print(f"MPC expert not usable ({reason}); using the stand-in")
            return (*_standin(), reason)
    return (*_standin(), None)


def _standin() -> tuple[Any, str, np.ndarray]:
    iters = calibrate_spin(1.0)
    obs = np.random.default_rng(0).normal(size=(64, 5))
    label = f"stand-in: PD law + {iters} pure-Python loop iterations (~1 ms CPU) per observation"
    return SpinFactory(iters), label, obs


@ray.remote(num_cpus=0)
class BenchClient:
    """One client process: a closed loop of ``act`` calls."""

    def ready(self) -> bool:
        return True

    def run_service(self, service: str, obs: np.ndarray, t_start: float, duration: float) -> dict:
        client = ServiceExpertFactory(service, timeout_s=30.0)()
        client.act(obs[0])  # resolve the handle before the clock starts
        return self._loop(client.act, obs, t_start, duration) | {"fallbacks": client.fallbacks}

    def run_local(self, factory: Any, obs: np.ndarray, t_start: float, duration: float) -> dict:
        expert = factory()
        expert.act(obs[0])
        return self._loop(expert.act, obs, t_start, duration) | {"fallbacks": 0}

    @staticmethod
    def _loop(act, obs: np.ndarray, t_start: float, duration: float) -> dict:
        time.sleep(max(0.0, t_start - time.time()))
        t_end = t_start + duration
        rtt, i = [], 0
        while time.time() < t_end:
            t0 = time.perf_counter()
            act(obs[i % len(obs)])
            rtt.append(time.perf_counter() - t0)
            i += 1
        return {"calls": i, "rtt_ms": [x * 1e3 for x in rtt]}


def measure(clients: list, mode: str, target: Any, obs: np.ndarray, duration: float) -> dict:
    t_start = time.time() + 1.0  # every client starts together (after its warm-up call)
    method = "run_local" if mode == "in-process" else "run_service"
    refs = [getattr(c, method).remote(target, obs, t_start, duration) for c in clients]
    res = ray.get(refs, timeout=duration + 120)
    calls = sum(r["calls"] for r in res)
    rtt = percentiles([x for r in res for x in r["rtt_ms"]])
    return {"mode": mode, "clients": len(clients), "queries": calls, "qps": calls / duration,
            "rtt_ms_p50": rtt["p50"], "rtt_ms_p99": rtt["p99"], "rtt_ms_mean": rtt["mean"],
            "fallbacks": sum(r["fallbacks"] for r in res)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=3.0, help="seconds per measurement")
    p.add_argument("--expert", choices=("auto", "mpc", "standin"), default="auto")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    if not 0.2 <= args.duration <= 30:
        print("error: --duration must be in [0.2, 30] seconds", file=sys.stderr)
        return 2
    t_bench = time.time()
    load_start = list(os.getloadavg())
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        factory, label, obs, no_mpc = pick_expert(args.expert)
        print(f"expert: {label}")
        local = factory()
        local.act(obs[0])
        lat = []
        for i in range(max(50, int(200 * min(1.0, args.duration)))):
            lat.append(_timed(local.act, obs[i % len(obs)]) * 1e3)
        in_proc = percentiles(lat)
        print(f"in-process act latency (this process): p50 {in_proc['p50']:.3f} ms, "
              f"p99 {in_proc['p99']:.3f} ms")
        clients = [BenchClient.remote() for _ in range(max(CLIENTS))]
        ray.get([c.ready.remote() for c in clients], timeout=120)
        rows = []
        for mode in ("service-batched", "service-unbatched", "in-process"):
            name = f"bench-{mode}"
            if mode != "in-process":
                start_service(name, factory, num_cpus=0, batching=mode == "service-batched")
            for n in CLIENTS:
                s0 = service_stats(name) if mode != "in-process" else None
                row = measure(clients[:n], mode, factory if mode == "in-process" else name,
                              obs, args.duration)
                if mode != "in-process":
                    s = service_stats(name)
                    row.update(mean_batch_size=(s["rows"] - s0["rows"]) / max(1, s["batches"] - s0["batches"]),
                               solve_ms_p50=s["solve_ms"]["p50"])
                rows.append(row)
                print(f"  {mode:18s} clients={n}: {row['qps']:8.1f} q/s  "
                      f"rtt p50 {row['rtt_ms_p50']:7.2f} ms  p99 {row['rtt_ms_p99']:7.2f} ms",
                      flush=True)
            if mode != "in-process":
                stop_service(name)
        for c in clients:
            ray.kill(c)
    finally:
        ray.shutdown()

    table(rows, in_proc, label)
    result = {
        "expert": label,
        "mpc_not_used_because": no_mpc,
        "command": "make bench-services  (python benchmarks/bench_services.py)",
        "duration_s_per_measurement": args.duration,
        "machine": {"cpus": os.cpu_count(), "loadavg_at_start": load_start,
                    "loadavg_at_end": list(os.getloadavg()),
                    "python": _stdlib_platform.python_version(), "ray": ray.__version__},
        "in_process_latency_ms": in_proc,
        "rows": rows,
        "notes": [
            "Clients are Ray actors (separate processes) in a closed loop: qps = queries / duration.",
            "Service actors and clients reserve 0 CPUs; everything shares the machine's cores,"
            " so with 4 and 8 clients the numbers are CPU-bound (clients, Ray and the expert compete).",
            "mean_batch_size: rows per expert call during the measurement (incl. warm-up calls);"
            " solve_ms_p50: expert call time, over the service's recent window.",
        ],
        "wall_s": time.time() - t_bench,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out} ({result['wall_s']:.0f} s)")
    return 0


def table(rows: list[dict], in_proc: dict, label: str) -> None:
    print(f"\nexpert: {label}; {os.cpu_count()} CPUs")
    print(f"in-process act: p50 {in_proc['p50']:.3f} ms  p99 {in_proc['p99']:.3f} ms")
    print(f"{'mode':18s} {'clients':>7s} {'q/s':>9s} {'rtt p50':>9s} {'rtt p99':>9s} "
          f"{'batch':>6s} {'fallbk':>6s}")
    for r in rows:
        b = r.get("mean_batch_size")
        print(f"{r['mode']:18s} {r['clients']:7d} {r['qps']:9.1f} {r['rtt_ms_p50']:9.2f} "
              f"{r['rtt_ms_p99']:9.2f} {'' if b is None else f'{b:6.2f}':>6s} {r['fallbacks']:6d}")


if __name__ == "__main__":
    sys.exit(main())
