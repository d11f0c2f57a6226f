"""What the expert's queries cost the query-time baselines (``python benchmarks/bench_guided.py``).

One training iteration of each method on CartPole with the MPC expert (Table 2 nets and
settings, ``learning_starts`` 500, one evaluation episode at step 0): real env steps per
second, the expert's calls per real step during training (IBRL and residual RL ask once per
step, for ``expert(s')``, which is the next step's proposal, plus once at a truncated
episode's last state), the mean time per call and the share of the iteration's wall time
spent in the expert.  TD3 (no expert) is the reference.  The calls of the evaluations (the
hybrid's, JSRL's combined policy's) are not run: ``eval_interval`` and ``jsrl_eval_interval``
lie beyond the run, so JSRL stays at its first stage (h = H0) and the timed expert is the env's.

``target_query`` prices the alternative IBRL's target could take: querying the expert afresh
for every sampled next state of every update (one ``act_batch`` of ``batch_size`` states from
the expert's own rollouts) rather than reading ``expert(s')`` recorded at collection; the
projection is that cost times one update per real step over a 1e5-step trial.

Prints JSON with its provenance (commit, date, CPU); ``--out PATH`` also writes it
(``make bench-guided``: ``results/bench_guided.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from tte.platform import provenance


class TimedExpert:
    """An expert that counts its calls and the seconds they take."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.name, self.calls, self.seconds = inner, inner.name, 0, 0.0

    def act(self, obs: np.ndarray) -> np.ndarray:
        t = time.perf_counter()
        a = self.inner.act(obs)
        self.seconds += time.perf_counter() - t
        self.calls += 1
        return a

    def reset(self) -> None:
        if callable(getattr(self.inner, "reset", None)):
            self.inner.reset()


class TimedFactory:
    """A picklable factory of the timed expert (built inside the env runner, like any)."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __call__(self) -> TimedExpert:
        import tte.experts

        return TimedExpert(tte.experts.make(self.name))


def one_method(method: str, env: str, expert: str, steps: int) -> dict[str, float]:
    from tte.algorithms import build_config, methods
    from tte.algorithms.rllib.algorithm import _skip_wrappers

    uses = methods.get(method).uses_expert
    algo = build_config(method, env, TimedFactory(expert) if uses else None, seed=0,
                        steps_per_iteration=steps, learning_starts=500, eval_interval=10**9,
                        jsrl_eval_interval=10**9, eval_episodes=1).build_algo()
    (wrapper,) = _skip_wrappers(algo.env_runner)
    t = time.perf_counter()
    r = algo.train()["tte"]
    wall = time.perf_counter() - t
    algo.stop()
    e = wrapper.expert if uses else None
    calls, secs = (e.calls, e.seconds) if e is not None else (0, 0.0)
    n = r["real_env_steps"]
    return {"real_env_steps": n, "episodes": r["episodes"], "wall_s": round(wall, 2),
            "steps_per_s": round(n / wall, 1), "expert_calls_per_step": round(calls / n, 4),
            "ms_per_expert_call": round(1000 * secs / calls, 3) if calls else None,
            "expert_share_of_wall": round(secs / wall, 4), "expert_fraction": r["expert_fraction"]}


def target_query(env: str, expert: str, batch: int, repeats: int = 3) -> dict[str, float]:
    """The cost of one fresh expert query per sampled next state: ``act_batch`` of ``batch``
    states visited by the expert (fresh expert, no warm start from the previous call)."""
    import tte.envs
    import tte.experts
    from tte.experts.base import act_batch

    e, env_ = tte.experts.make(expert), tte.envs.make(env)
    states: list[np.ndarray] = []
    obs, _ = env_.reset(seed=0)
    while len(states) < batch * repeats:
        states.append(np.asarray(obs, np.float64))
        obs, _, term, trunc, _ = env_.step(e.act(obs))
        if term or trunc:
            obs, _ = env_.reset(seed=len(states))
    order = np.random.default_rng(0).permutation(len(states))  # a replay batch is unordered
    timings = []
    for r in range(repeats):
        fresh = tte.experts.make(expert)
        rows = np.stack([states[i] for i in order[r * batch:(r + 1) * batch]])
        t = time.perf_counter()
        act_batch(fresh, rows)
        timings.append(time.perf_counter() - t)
    ms = 1000 * float(np.median(timings))
    return {"batch": batch, "ms_per_batch": round(ms, 1), "ms_per_state": round(ms / batch, 3),
            "projected_hours_per_1e5_updates": round(ms * 1e5 / 3.6e6, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--methods", default="td3,ibrl,residual,jsrl,ours")
    parser.add_argument("--env", default="cartpole")
    parser.add_argument("--expert", default="mpc")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    import ray

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, configure_logging=False)
    out: dict[str, Any] = {**provenance.stamp(), "env": args.env, "expert": args.expert,
                           "steps": args.steps}
    out["methods"] = {m: one_method(m, args.env, args.expert, args.steps)
                      for m in args.methods.split(",")}
    from tte.algorithms.defaults import TABLE2

    out["target_query"] = target_query(args.env, args.expert, TABLE2.batch_size)
    out["load_avg_at_end"] = os.getloadavg()
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
