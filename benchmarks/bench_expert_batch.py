"""Expert time per lockstep inner step of a seed pack: per-member calls against one batched
call, in process and through the Ray expert service (``make bench-expert-batch``).

K = 10 skip envs (constrained CartPole, the MPC expert, J = 4, β = 1) take the same fixed
decisions ``(a, j = J)`` (so every member asks the expert at each of the J - 1 inner steps),
stepped by :class:`tte.algorithms.lockstep.Lockstep` in four set-ups, interleaved over
``--repeats`` rounds:

- ``in_process_per_member``: each member its own MPC (``share_expert="auto"``, the default:
  the MPC is not shareable): K calls per inner step, each on its guard's worker thread;
- ``in_process_batched``: one MPC for the pack (``share_expert="always"``): one
  ``act_batch`` of K rows per inner step;
- ``service_per_member``: each member its own client of one expert service: K round trips;
- ``service_batched``: one client for the pack (what a pack does with a service, whose
  client is shareable): one round trip of K rows.

Expert time per inner step: the wall time of a round's expert calls (asks gathered,
answered, each row checked by its member's guard), over the rounds; the median over the
repeats.  It also reports whether one shared MPC answers as K own MPCs do (the decisions
until a member's transitions first differ, and by how much: member 0 starts a new episode
at decision ``--reset-at``, which resets its own MPC; a shared one is not reset).  Writes
``results/bench_expert_batch.json`` with its provenance (commit, date, CPU).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import ray

from tte.algorithms.lockstep import Lockstep, pack_experts
from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper
from tte.platform import provenance
from tte.platform.run.services import (
    ServiceExpertFactory,
    service_stats,
    start_service,
    stop_service,
)

OUT = Path(__file__).resolve().parents[1] / "results" / "bench_expert_batch.json"
SETUPS = ("in_process_per_member", "in_process_batched", "service_per_member", "service_batched")
SERVICE = "bench-expert-batch"
J = 4


class TimedLockstep(Lockstep):
    """A :class:`Lockstep` that times each round's expert calls."""

    def __init__(self, envs: list[SkipMDPWrapper]) -> None:
        super().__init__(envs)
        self.round_s: list[float] = []

    def _answer(self, asks: dict, out: dict) -> dict:
        t0 = time.perf_counter()
        try:
            return super()._answer(asks, out)
        finally:
            self.round_s.append(time.perf_counter() - t0)


def experts_for(setup: str, k: int) -> list[Any]:
    """Each member's expert (an object or a factory) in ``setup``."""
    from tte.experts import ExpertFactory

    if setup.startswith("in_process"):
        return pack_experts(ExpertFactory("mpc"), k, "always" if setup.endswith("batched") else "auto")
    factory = ServiceExpertFactory(SERVICE, timeout_s=30.0)
    return pack_experts(factory, k, "auto" if setup.endswith("batched") else "never")


def run(setup: str, seeds: list[int], plan: np.ndarray, reset_at: int | None = None) -> dict[str, Any]:
    """Step K envs through ``plan [decisions, K]`` (the agent's action) in ``setup``; member
    0 starts a new episode before decision ``reset_at``."""
    import tte.envs

    experts = experts_for(setup, len(seeds))
    envs = [SkipMDPWrapper(tte.envs.make("cartpole"), expert=e, mode="expert", max_skip=J,
                           seed=s, expert_timeout_s=30.0) for s, e in zip(seeds, experts, strict=True)]
    for env, s in zip(envs, seeds, strict=True):
        env.reset(seed=s)
    lock = TimedLockstep(envs)
    acts: list[list[np.ndarray]] = [[] for _ in seeds]
    t0 = time.perf_counter()
    for i, row in enumerate(plan):
        if i == reset_at:
            envs[0].reset(seed=1000)
        res = lock.step({k: (np.array([a], np.float32), J - 1) for k, a in enumerate(row)})
        for k, r in res.items():
            if isinstance(r, BaseException):
                raise r
            acts[k].append(r[4][SKIP_INFO_KEY].act)
            if r[2] or r[3]:
                envs[k].reset()
    wall = time.perf_counter() - t0
    fallbacks = sum(env.expert_fallbacks for env in envs)
    for env in envs:
        env.close()
    rounds = np.asarray(lock.round_s)
    return {"expert_ms_per_inner_step": float(rounds.mean() * 1e3),
            "expert_ms_per_inner_step_p50": float(np.median(rounds) * 1e3),
            "inner_steps": len(rounds), "expert_calls": lock.expert_calls,
            "rows_per_call": lock.expert_rows / max(lock.expert_calls, 1),
            "fallbacks": fallbacks, "wall_s": wall, "acts": acts}


def divergence(a: list[list[np.ndarray]], b: list[list[np.ndarray]]) -> dict[str, Any]:
    """Per member: the first decision whose executed actions differ, and by how much."""
    first, delta = [], []
    for ma, mb in zip(a, b, strict=True):
        d = next((i for i, (x, y) in enumerate(zip(ma, mb, strict=True))
                  if x.shape != y.shape or not np.array_equal(x, y)), None)
        first.append(d)
        if d is not None and ma[d].shape == mb[d].shape:
            delta.append(float(np.max(np.abs(ma[d] - mb[d]))))
    return {"first_differing_decision": first, "max_abs_action_difference_there": delta}


def cold_start_effect(steps: int = 60) -> dict[str, float]:
    """What an MPC reset changes: along an MPC rollout of CartPole, ``|u|`` of a solve
    warm-started from the own previous plan against a cold start at the same state (what a
    shared MPC answers after another member's episode reset cleared its plans)."""
    import tte.envs
    from tte.experts import make

    env = tte.envs.make("cartpole")
    obs, _ = env.reset(seed=3)
    warm, cold, diff = make("mpc"), make("mpc"), []
    for _ in range(steps):
        u = warm.act(obs)
        cold.reset()
        diff.append(float(np.max(np.abs(u - cold.act(obs)))))
        obs, *_ = env.step(u)
    return {"steps": steps, "warm_fraction": warm.n_warm / warm.n_solves,
            "max_abs_u_difference": max(diff), "median_abs_u_difference": float(np.median(diff))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--members", type=int, default=10)
    p.add_argument("--decisions", type=int, default=40, help="skip decisions per run")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--reset-at", type=int, default=20,
                   help="member 0 starts a new episode before this decision")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    seeds = list(range(args.members))
    plan = np.random.default_rng(0).uniform(-0.2, 0.2, (args.decisions, args.members))
    t_bench = time.time()
    load_start = list(os.getloadavg())
    from tte.experts import ExpertFactory

    ExpertFactory("mpc")().act(np.zeros(8))  # build (and compile) the solver before timing
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    runs: dict[str, list[dict]] = {s: [] for s in SETUPS}
    try:
        start_service(SERVICE, ExpertFactory("mpc"), num_cpus=0)
        run("service_batched", seeds, plan[:2])  # connect, warm the service's solver
        for rep in range(args.repeats):
            for setup in SETUPS:
                r = run(setup, seeds, plan, args.reset_at)
                runs[setup].append(r)
                print(f"  repeat {rep} {setup:22s} {r['expert_ms_per_inner_step']:7.2f} ms per "
                      f"inner step, {r['rows_per_call']:4.1f} rows per call", flush=True)
        svc = service_stats(SERVICE)
        stop_service(SERVICE)
    finally:
        ray.shutdown()
    per_step = {s: float(np.median([r["expert_ms_per_inner_step"] for r in runs[s]])) for s in SETUPS}
    result = {
        **provenance.stamp(),
        "command": "make bench-expert-batch  (python benchmarks/bench_expert_batch.py)",
        "expert": "CasADi MPC (tte.experts.make('mpc')) on ConstrainedCartPole",
        "members": args.members, "max_skip": J, "decisions_per_run": args.decisions,
        "repeats": args.repeats, "member_0_reset_at_decision": args.reset_at,
        "expert_ms_per_inner_step": per_step,
        "runs": {s: [{k: v for k, v in r.items() if k != "acts"} for r in runs[s]] for s in SETUPS},
        "ratios": {
            "in_process_per_member_over_batched": per_step["in_process_per_member"] / per_step["in_process_batched"],
            "service_per_member_over_batched": per_step["service_per_member"] / per_step["service_batched"],
            "service_batched_over_in_process_batched": per_step["service_batched"] / per_step["in_process_batched"],
            "service_batched_over_in_process_per_member": per_step["service_batched"] / per_step["in_process_per_member"],
            "service_per_member_over_in_process_per_member": per_step["service_per_member"] / per_step["in_process_per_member"],
        },
        "shared_mpc_against_own_mpcs": divergence(runs["in_process_per_member"][0]["acts"],
                                                  runs["in_process_batched"][0]["acts"]),
        "mpc_cold_start_against_warm": cold_start_effect(),
        "service_mean_batch_size": svc["mean_batch_size"],
        "machine": {"cpus": os.cpu_count(), "loadavg_at_start": load_start,
                    "loadavg_at_end": list(os.getloadavg())},
        "notes": [
            "Every member asks at every inner step (j = J): K rows per round, the most a pack batches;"
            " in a training pack members ask at different rounds (their j differ), so fewer.",
            "Expert time per inner step: wall time of the round's expert calls, answers checked"
            " by each member's guard; the median over the repeats of each run's mean.",
            "The service actor and the bench share the machine's cores (num_cpus=0).",
            "shared_mpc_against_own_mpcs: the in-process batched run (one MPC, not reset at a"
            " member's new episode) against the per-member run (own MPCs, each reset at its"
            " member's new episode), same decisions: the first decision whose transitions differ"
            " per member (null: none), and by how much; mpc_cold_start_against_warm: how much the"
            " plan an MPC solve starts from moves its answer (cold start against the own warm"
            " start), what a row that starts from another member's plan risks.",
        ],
        "wall_s": time.time() - t_bench,
    }
    print(json.dumps({k: result[k] for k in ("expert_ms_per_inner_step", "ratios",
                                             "shared_mpc_against_own_mpcs",
                                             "mpc_cold_start_against_warm")}, indent=1))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out} ({result['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
