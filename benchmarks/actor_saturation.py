"""Does the actor saturate? One trial trained in-process, its tanh watched at every iteration.

Trains ``--method`` on ``--env`` with ``--expert`` (one seed, the paper's protocol: β over
``--beta-horizon``, 10 evaluation episodes every 5k steps, ``sample_chunk`` 1) and prints, per
1k real steps, the last evaluation return and the actor's outputs before tanh ``u`` on 200
fixed probe states (a random-action rollout, reset seed 10000, actions from
``np.random.default_rng(0)``): the median ``|u|``, the share of states with ``|u| > 3``
(``tanh'(u) < 0.01``) and the mean action.  An actor stuck at ``|u| ≳ 9`` gets no gradient
from any critic (``tanh'(u)`` is exactly 0 in fp32); ``--override actor_preact_penalty=λ``
trains the same seed with the penalty ``λ E[‖u‖²]``.
``--out PATH`` also writes the rows as JSON with their provenance (commit, date, CPU).
Usage: ``python benchmarks/actor_saturation.py --seed 2 --beta-schedule exponential
[--steps 100000] [--override actor_preact_penalty=0.001] [--out results/actor_saturation/x.json]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from tte.algorithms.defaults import check_overrides  # pure: no Ray, no RLlib

PROBE_STATES = 200


def probe_states(env_name: str, n: int = PROBE_STATES) -> torch.Tensor:
    """``[n, obs_dim]``: the states of a random-action rollout (resets as episodes end)."""
    from tte import envs

    env = envs.make(env_name)
    obs, _ = env.reset(seed=10000)
    rng = np.random.default_rng(0)
    states = []
    while len(states) < n:
        states.append(obs)
        action = rng.uniform(-1, 1, size=env.action_space.shape).astype(np.float32)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
    return torch.as_tensor(np.array(states), dtype=torch.float32)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--method", default="ours")
    p.add_argument("--env", default="cartpole")
    p.add_argument("--expert", default="mpc")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--beta-schedule", default=None)
    p.add_argument("--beta-horizon", type=int, default=100_000)
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="a learner setting (VALUE read as YAML), repeatable")
    p.add_argument("--out", type=Path, default=None, help="also write the rows here (JSON)")
    args = p.parse_args()
    settings = {"eval_interval": 5000, "eval_episodes": 10, "steps_per_iteration": 1000, "sample_chunk": 1}
    for item in args.override:
        key, sep, value = item.partition("=")
        if not sep:
            p.error(f"--override {item!r}: expected KEY=VALUE")
        try:
            settings.update(check_overrides({key: yaml.safe_load(value)}))
        except yaml.YAMLError:
            p.error(f"--override {item!r}: VALUE is not YAML")
        except ValueError as exc:
            p.error(f"--override {exc}")

    import ray

    from tte.algorithms import build_config
    from tte.platform import provenance

    try:
        cfg = build_config(args.method, args.env, args.expert, seed=args.seed, beta_horizon=args.beta_horizon,
                           beta_schedule=args.beta_schedule, **settings)
    except ValueError as exc:
        p.error(str(exc))
    states = probe_states(args.env)
    torch.set_num_threads(1)
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, configure_logging=False)
    algo = cfg.build_algo()
    schedule = args.beta_schedule or "the method's"
    print(f"{args.method} on {args.env}, seed {args.seed}, β schedule {schedule}, settings {settings}",
          flush=True)
    print(f"{'steps':>7} {'eval':>7} {'med |u|':>8} {'|u|>3':>6} {'mean a':>7} {'wall s':>7}", flush=True)
    t0 = time.perf_counter()
    module = algo.learner_group._learner.module["default_policy"]
    rows = []
    while True:
        r = algo.train()["tte"]
        with torch.no_grad():
            u = module.pi.pre_tanh(states)
        rows.append({"steps": int(r["real_env_steps"]), "eval_return_mean": float(r["eval_return_mean"]),
                     "median_abs_u": float(u.abs().median()), "share_abs_u_above_3": float((u.abs() > 3).float().mean()),
                     "mean_action": float(torch.tanh(u).mean()), "wall_s": round(time.perf_counter() - t0, 1)})
        row = rows[-1]
        print(f"{row['steps']:7d} {row['eval_return_mean']:7.1f} {row['median_abs_u']:8.2f} "
              f"{row['share_abs_u_above_3']:6.2f} {row['mean_action']:+7.2f} {row['wall_s']:7.0f}", flush=True)
        if args.out is not None:  # after every iteration: a stopped run keeps what it measured
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps({
                **provenance.stamp(), "method": args.method, "env": args.env, "expert": args.expert,
                "seed": args.seed, "beta_schedule": args.beta_schedule, "beta_horizon": args.beta_horizon,
                "settings": settings, "probe_states": PROBE_STATES, "rows": rows}, indent=1) + "\n")
        if r["real_env_steps"] >= args.steps:
            break
    algo.stop()
    ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
