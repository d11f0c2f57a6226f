"""What the expert's time budget costs (``python benchmarks/bench_expert_calls.py``).

- per call: a trivial expert (a constant action) called directly, through
  :class:`tte.algorithms.expert_calls.GuardedExpert` on its worker thread (the default for
  an in-process expert), and through the guard inline (``expert_timeout_s=inf``, and the
  path of the service client, which bounds its own calls); best of 5 × 5000 calls, µs;
- per trial: real env steps per second of Ours on PointReach (400-300 nets, Table 2), its
  expert (a proportional controller) on the worker thread against inline.

Prints JSON with its provenance (commit, date, CPU); ``--out PATH`` also writes it
(``make bench-expert-calls``: ``results/bench_expert_calls.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from tte.algorithms.expert_calls import GuardedExpert
from tte.platform import provenance


class Constant:
    name = "constant"

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.array([0.5], np.float32)


def per_call_us(fn, obs: np.ndarray, n: int = 5000, repeats: int = 5) -> float:
    """The best mean duration of ``fn(obs)`` over ``repeats`` runs of ``n`` calls, µs."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn(obs)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def trial_steps_per_s(timeout_s: float | None, steps: int) -> float:
    """Real env steps per second of Ours on PointReach after its warm-up."""
    from tte.algorithms import build_config
    from tte.envs.point_reach import PointReachExpert, make_point_reach

    algo = build_config("ours", make_point_reach, PointReachExpert(), seed=0, max_skip=3,
                        beta_horizon=10 * steps, learning_starts=200, eval_interval=10 * steps,
                        steps_per_iteration=steps, expert_timeout_s=timeout_s).build_algo()
    try:
        algo.train()  # warm-up: random steps, the first updates
        t0 = time.perf_counter()
        algo.train()
        return steps / (time.perf_counter() - t0)
    finally:
        algo.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="real env steps per timing")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    expert, obs = Constant(), np.zeros(4, np.float32)
    threaded = GuardedExpert(expert, (1,))
    inline = GuardedExpert(expert, (1,), timeout_s=float("inf"))
    threaded.act(obs)
    direct = per_call_us(expert.act, obs)
    out = {**provenance.stamp(), "per_call_us": {"direct": direct,
                                              "guarded_worker_thread": per_call_us(threaded.act, obs),
                                              "guarded_inline": per_call_us(inline.act, obs)}}
    out["overhead_us"] = {k: v - direct for k, v in out["per_call_us"].items() if k != "direct"}
    out["load_avg_at_end"] = os.getloadavg()
    out["ours_point_reach_steps_per_s"] = {"worker_thread": trial_steps_per_s(None, args.steps),
                                           "inline": trial_steps_per_s(float("inf"), args.steps)}
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
