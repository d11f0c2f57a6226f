"""MPC expert solve times: the chosen ("fast") configuration vs plain IPOPT, side by side.

Pins itself to one core, runs closed-loop episodes of ``tte/ConstrainedCartPole-v0`` with
both solvers on the same seeds (interleaved, so load changes hit both alike), and reports
median / p99 wall time per warm-started solve, their ratio, and closed-loop scores (the
nominal and the mismatched "fast" expert also over ``--score-episodes`` randomised episodes).
Writes ``results/bench_expert.json``.  Usage: ``python benchmarks/bench_expert.py``.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from datetime import UTC, datetime  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "results" / "bench_expert.json"


def run_episode(env, expert, seed: int, times: list[float] | None = None) -> int:
    """One episode; appends the wall time (s) of each warm-started solve to ``times``."""
    obs, _ = env.reset(seed=seed)
    expert.reset()
    for t in range(500):
        t0 = time.perf_counter()
        act = expert.act(obs)
        dt = time.perf_counter() - t0
        if times is not None and expert.last_warm:
            times.append(dt)
        obs, _, terminated, truncated, _ = env.step(act)
        if terminated or truncated:
            return t + 1
    return 500


def score_summary(scores: list[int]) -> dict[str, float]:
    s = np.asarray(scores, dtype=float)
    return {"episodes": len(s), "mean": float(s.mean()), "std": float(s.std()),
            "median": float(np.median(s)), "frac_500": float(np.mean(s >= 500))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=6, help="timed episodes per solver")
    ap.add_argument("--score-episodes", type=int, default=50, help="scoring episodes (fast, nominal + mismatched); 0 skips")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--core", type=int, default=None, help="CPU to pin to (default: the last allowed)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.score_episodes < 0:
        ap.error("--episodes must be >= 1 and --score-episodes >= 0")
    allowed = sorted(os.sched_getaffinity(0))
    core = allowed[-1] if args.core is None else args.core
    if core not in allowed:
        ap.error(f"--core {core} not in the allowed CPUs {allowed}")
    os.sched_setaffinity(0, {core})
    if "torch" in sys.modules:  # not needed here; keep it single-threaded if something loaded it
        sys.modules["torch"].set_num_threads(1)

    import gymnasium as gym

    import tte.envs  # noqa: F401
    from tte.experts.mpc import make_mpc, make_mpc_mismatched

    env = gym.make("tte/ConstrainedCartPole-v0").unwrapped
    experts = {"fast": make_mpc(), "ipopt": make_mpc(solver="ipopt")}
    times: dict[str, list[float]] = {k: [] for k in experts}
    scores: dict[str, list[int]] = {k: [] for k in experts}
    t0 = time.time()
    for ep in range(args.episodes):
        for name, ex in experts.items():
            scores[name].append(run_episode(env, ex, args.seed + ep, times[name]))
        print(f"timed episode {ep + 1}/{args.episodes}: " + ", ".join(f"{k} {v[-1]}" for k, v in scores.items())
              + f"  ({time.time() - t0:.0f}s)", flush=True)
    timing = {}
    for name, ex in experts.items():
        ms = np.asarray(times[name]) * 1e3
        timing[name] = {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)),
                        "mean_ms": float(ms.mean()), "warm_solves": len(ms), "solves": ex.n_solves,
                        "fallbacks": ex.n_fallbacks, "scores": score_summary(scores[name]),
                        "settings": ex.settings()}
    ratio = {"median": timing["ipopt"]["median_ms"] / timing["fast"]["median_ms"],
             "p99": timing["ipopt"]["p99_ms"] / timing["fast"]["p99_ms"]}

    closed_loop = {}
    if args.score_episodes:
        for name, ex in {"mpc": experts["fast"], "mpc_mismatched": make_mpc_mismatched()}.items():
            fb0, s0 = ex.n_fallbacks, ex.n_solves
            sc = []
            for ep in range(args.score_episodes):
                sc.append(run_episode(env, ex, ep))
                if (ep + 1) % 10 == 0:
                    print(f"score {name}: {ep + 1}/{args.score_episodes} episodes, mean {np.mean(sc):.1f}", flush=True)
            closed_loop[name] = {**score_summary(sc), "fallbacks": ex.n_fallbacks - fb0, "solves": ex.n_solves - s0}

    print(f"\n{'solver':8s} {'median ms':>10s} {'p99 ms':>8s} {'warm solves':>12s} {'fallbacks':>10s} {'mean score':>11s}")
    for name, r in timing.items():
        print(f"{name:8s} {r['median_ms']:10.3f} {r['p99_ms']:8.3f} {r['warm_solves']:12d} {r['fallbacks']:10d} "
              f"{r['scores']['mean']:11.1f}")
    print(f"ratio ipopt/fast: median {ratio['median']:.1f}x, p99 {ratio['p99']:.1f}x")
    for name, r in closed_loop.items():
        print(f"{name:15s} score {r['mean']:.1f} +- {r['std']:.1f}, median {r['median']:.0f}, "
              f"reach 500: {r['frac_500']:.0%} of {r['episodes']} (fallbacks {r['fallbacks']}/{r['solves']})")
    result = {
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": {"cpu": platform.processor() or platform.machine(), "pinned_core": core,
                    "load_avg_1m": os.getloadavg()[0], "python": platform.python_version()},
        "note": "wall time of act() (plan matching, shift, solve, Python overhead) per warm-started "
                "closed-loop solve, one core; "
                "the two solvers ran interleaved on the same seeds",
        "timing": timing, "ratio_ipopt_over_fast": ratio, "closed_loop": closed_loop,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
