"""Choose the CartPole band configurations that the nominal MPC solves (appendix A.1).

``python -m tte.envs.band_configs`` (``make band-configs``) runs the nominal MPC expert in
closed loop on a grid of candidate ``(speed, amplitude, width)`` (rad/s, m, m), a few
seeded episodes each (random phase and start state, as the env draws them), and keeps the
candidates where every episode lasts the full 500 steps (10 s).  Writes
``envs/data/cartpole_band_configs.json``: the kept ``configs``, the candidate grid, the
per-candidate episode lengths, the MPC settings and a timestamp.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from tte.envs.constrained_cartpole import CONFIGS_FILE, DT, MAX_FORCE, ConstrainedCartPoleEnv

DEFAULT_OUT = Path(__file__).parent / "data" / CONFIGS_FILE
SPEEDS = (0.3, 0.6, 0.9, 1.2, 1.5)
AMPLITUDES = (0.2, 0.5, 0.8, 1.1, 1.5)
WIDTHS = (0.5, 1.0, 1.5, 2.0)


def episode_length(env: ConstrainedCartPoleEnv, expert, seed: int, band: dict[str, float], max_steps: int = 500) -> int:
    """Steps the expert survives (up to ``max_steps``) in one seeded episode of ``band``."""
    obs, _ = env.reset(seed=seed, options=band)
    expert.reset()
    for t in range(max_steps):
        obs, _, terminated, _, _ = env.step(expert.act(obs))
        if terminated:
            return t + 1
    return max_steps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=list(SPEEDS), help="rad/s")
    ap.add_argument("--amplitudes", type=float, nargs="+", default=list(AMPLITUDES), help="m")
    ap.add_argument("--widths", type=float, nargs="+", default=list(WIDTHS), help="m")
    ap.add_argument("--episodes", type=int, default=5, help="episodes per candidate (all must reach 500)")
    ap.add_argument("--seed", type=int, default=0, help="first episode seed")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    if min(args.speeds) <= 0 or min(args.amplitudes) < 0 or min(args.widths) <= 0 or args.episodes < 1:
        ap.error("speeds and widths must be > 0, amplitudes >= 0, episodes >= 1")

    from tte.experts.mpc import make_mpc  # heavy (CasADi); only when really run

    expert = make_mpc()
    grid = list(itertools.product(args.speeds, args.amplitudes, args.widths))
    env = ConstrainedCartPoleEnv(band_configs=[dict(speed=s, amplitude=a, width=w) for s, a, w in grid])
    results, kept = [], []
    t0 = time.time()
    for i, (speed, amp, width) in enumerate(grid):
        band = {"speed": speed, "amplitude": amp, "width": width}
        steps = []
        for ep in range(args.episodes):  # stop at the first failure
            steps.append(episode_length(env, expert, args.seed + ep, band))
            if steps[-1] < 500:
                break
        ok = len(steps) == args.episodes and min(steps) == 500
        results.append({**band, "steps": steps, "kept": ok})
        if ok:
            kept.append(band)
        print(f"[{i + 1:3d}/{len(grid)}] speed {speed:.2f} amp {amp:.2f} width {width:.2f}: "
              f"steps {steps} {'kept' if ok else '-'}  ({time.time() - t0:.0f}s)", flush=True)
    if not kept:
        print("error: the MPC solves none of the candidates; nothing written", file=sys.stderr)
        return 1
    data = {
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "description": "band configurations (speed rad/s, amplitude m, width m) the nominal MPC keeps to 500 steps",
        "env": {"dt": DT, "max_force": MAX_FORCE, "max_steps": 500},
        "episodes_per_candidate": args.episodes,
        "first_seed": args.seed,
        "mpc_settings": expert.settings(),
        "mpc_fallbacks": expert.n_fallbacks,
        "mpc_solves": expert.n_solves,
        "candidate_grid": {"speeds": args.speeds, "amplitudes": args.amplitudes, "widths": args.widths},
        "results": results,
        "configs": kept,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    print(f"kept {len(kept)}/{len(grid)} candidates -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
