"""Is a seeded trial bit-identical across processes on this machine?

Trains ``--method`` (default td3) on LunarLander without wind for ``--steps`` real steps
with seed 1, once per child process (``PYTHONHASHSEED`` 1 and 2), and prints each run's
final evaluation return, critic loss and a SHA-256 digest of the learner's weights.
Equal digests: the learner is deterministic here, so curves of one seed that differ between
runs come from the machine they ran on.
Usage: ``python benchmarks/same_seed_twice.py [--steps 3000]``.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys


def train_once(method: str, steps: int) -> str:
    import ray

    from tte.algorithms import build_config

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, configure_logging=False)
    cfg = build_config(method, "lunarlander-nowind", None if method == "td3" else "ppo", seed=1,
                       beta_horizon=300_000, eval_interval=steps // 2, steps_per_iteration=steps // 2)
    algo = cfg.build_algo()
    for _ in range(2):
        r = algo.train()["tte"]
    digest = hashlib.sha256()
    for _, v in sorted(algo.learner_group._learner.module["default_policy"].state_dict().items()):
        digest.update(v.detach().numpy().tobytes())
    return (f"steps {r['real_env_steps']} eval {r['eval_return_mean']:.6f} "
            f"critic_loss {r['critic_loss']:.6f} weights {digest.hexdigest()[:16]}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--method", default="td3")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(train_once(args.method, args.steps), flush=True)
        return 0
    lines = []
    for hash_seed in ("1", "2"):
        out = subprocess.run([sys.executable, __file__, "--child", "--method", args.method,
                              "--steps", str(args.steps)], capture_output=True, text=True,
                             env={**os.environ, "PYTHONHASHSEED": hash_seed}, check=True).stdout
        lines.append(out.strip().splitlines()[-1])
        print(f"PYTHONHASHSEED={hash_seed}: {lines[-1]}", flush=True)
    print("identical" if lines[0] == lines[1] else "DIFFERENT")
    return 0 if lines[0] == lines[1] else 1


if __name__ == "__main__":
    sys.exit(main())
