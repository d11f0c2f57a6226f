"""Learner throughput: real env steps/s of one 1-CPU trial on LunarLander (no wind).

Side by side in one run, pinned to one core with one torch thread:
- the RLlib algorithm (``tte.algorithms``) for ``td3`` and ``ours`` (sample chunks 1 and 8, and
  chunk 8 with bf16 autocast in the losses),
- the project's raw-PyTorch loop doing the same updates (``benchmarks/raw_loop.py``),
- Stable-Baselines3 TD3 with the same nets and Table 2 settings.
Each is timed over ``--steps`` real steps after 1000 warm-up steps (one update per step).
Writes results/bench.json.  ``make bench-learner``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))
ENV = "lunarlander-nowind"
LEARNING_STARTS = 1000


def lunar_expert():
    import tte.experts

    try:
        return tte.experts.make("ppo"), "ppo"
    except Exception:  # weights not trained yet
        return tte.experts.make("heuristic"), "heuristic"


def bench_sb3(steps: int) -> dict:
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    import tte.envs

    class Clock(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps == LEARNING_STARTS:
                self.t0 = time.perf_counter()
            return True

    env = tte.envs.make(ENV)
    model = TD3("MlpPolicy", env, learning_rate=3e-4, buffer_size=1_000_000, learning_starts=LEARNING_STARTS,
                batch_size=256, tau=0.005, gamma=0.99, train_freq=1, gradient_steps=1,
                action_noise=NormalActionNoise(np.zeros(2), 0.1 * np.ones(2)), policy_delay=2,
                target_policy_noise=0.2, target_noise_clip=0.5,
                policy_kwargs={"net_arch": [400, 300]}, seed=0, device="cpu")
    clock = Clock()
    model.learn(LEARNING_STARTS + steps, callback=clock)
    dt = time.perf_counter() - clock.t0
    return {"steps": steps, "seconds": dt, "steps_per_s": steps / dt}


def bench_raw(method: str, steps: int, expert) -> dict:
    import raw_loop

    return raw_loop.run(method, ENV, steps, expert, learning_starts=LEARNING_STARTS)


def bench_rllib(method: str, steps: int, expert, chunk: int, bf16: bool = False) -> dict:
    from tte.algorithms import build_config

    algo = build_config(method, ENV, expert, steps_per_iteration=250, eval_interval=10**9, eval_episodes=1,
                        sample_chunk=chunk, learning_starts=LEARNING_STARTS, bf16_autocast=bf16).build_algo()
    while algo.real_steps < LEARNING_STARTS:
        algo.train()
    s0, t0 = algo.real_steps, time.perf_counter()
    while algo.real_steps < s0 + steps:
        algo.train()
    dt = time.perf_counter() - t0
    n = algo.real_steps - s0
    algo.stop()
    return {"steps": n, "seconds": dt, "steps_per_s": n / dt}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000, help="timed real env steps per entry")
    ap.add_argument("--only", nargs="*", help="subset of entries to run")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench.json"))
    args = ap.parse_args()
    if args.steps <= 0:
        sys.exit("bench_learner: --steps must be positive")

    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    torch.set_num_threads(1)
    import ray

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, configure_logging=False)
    expert, expert_name = lunar_expert()
    entries = {
        "sb3_td3": lambda: bench_sb3(args.steps),
        "raw_td3": lambda: bench_raw("td3", args.steps, None),
        "rllib_td3_chunk1": lambda: bench_rllib("td3", args.steps, None, 1),
        "rllib_td3_chunk8": lambda: bench_rllib("td3", args.steps, None, 8),
        "rllib_td3_chunk8_bf16": lambda: bench_rllib("td3", args.steps, None, 8, bf16=True),
        "raw_ours": lambda: bench_raw("ours", args.steps, expert),
        "rllib_ours_chunk1": lambda: bench_rllib("ours", args.steps, expert, 1),
        "rllib_ours_chunk8": lambda: bench_rllib("ours", args.steps, expert, 8),
        "rllib_ours_chunk8_bf16": lambda: bench_rllib("ours", args.steps, expert, 8, bf16=True),
    }
    results = {}
    for name, fn in entries.items():
        if args.only and name not in args.only:
            continue
        print(f"[bench] {name} ...", flush=True)
        results[name] = fn()
        print(f"[bench] {name}: {results[name]['steps_per_s']:.1f} real steps/s", flush=True)
    ray.shutdown()

    sb3 = results.get("sb3_td3", {}).get("steps_per_s")
    print(f"\n{'entry':<20} {'steps/s':>9} {'× SB3':>7} {'× raw':>7}")
    for name, r in results.items():
        raw = results.get("raw_ours" if "ours" in name else "raw_td3", {}).get("steps_per_s")
        r["vs_sb3"] = r["steps_per_s"] / sb3 if sb3 else None
        r["vs_raw"] = r["steps_per_s"] / raw if raw else None
        fmt = lambda x: f"{x:7.2f}" if x else "      -"  # noqa: E731
        print(f"{name:<20} {r['steps_per_s']:9.1f} {fmt(r['vs_sb3'])} {fmt(r['vs_raw'])}")
    out = {"env": ENV, "expert": expert_name, "timed_steps": args.steps, "learning_starts": LEARNING_STARTS,
           "cpu": platform.processor() or platform.machine(), "torch": torch.__version__,
           "date": time.strftime("%Y-%m-%d %H:%M"), "load_avg_at_end": os.getloadavg(), "results": results}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
