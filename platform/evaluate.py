"""Evaluate trained agents without the expert on more episodes than during training.

    tte evaluate cartpole --episodes 20        # every trial of the newest cartpole run
    tte evaluate runs/ray_results/cartpole/paper-.../ours-mpc-cartpole-s0_...

The low-level policy alone (deterministic, no expert, no skips), as the training-time
evaluation runs it, on episodes seeded ``seed, seed + 1, ...``: mean, median, min and max
return, how many episodes ran to the time limit (truncated, not terminated) and why the
others ended (the env's ``info["termination"]`` where it has one).  Writes
``results/<sweep>/evaluation.json``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tte.platform.checkpoints import find_checkpoints, load_module, trial_dirs, trial_params
from tte.platform.plots import RESULTS_DIR, PlotError


def evaluate_module(module: Any, env_name: str, episodes: int, seed: int) -> dict[str, Any]:
    """Returns, time-limit count and termination causes of ``module.pi`` on seeded episodes."""
    from tte.algorithms.config import make_base_env
    from tte.algorithms.evaluation import evaluate_episodes
    from tte.algorithms.skip_env import unit_action_env

    env = unit_action_env(make_base_env(env_name))
    res = evaluate_episodes(module.pi, env, episodes, seed)
    env.close()
    r = res.returns
    return {"episodes": episodes, "first_seed": seed, "mean": float(r.mean()),
            "median": float(np.median(r)), "min": float(r.min()), "max": float(r.max()),
            "ran_to_time_limit": res.ran_to_time_limit, "terminations": res.terminations,
            "returns": r.tolist()}


def evaluate(targets: Sequence[str], episodes: int = 20, seed: int = 10_000, scale: str | None = None,
             env: str | None = None, out_dir: str | None = None) -> Path:
    """Every trial of ``targets`` (sweep names or trial/checkpoint dirs); returns the JSON."""
    dirs, name = trial_dirs(targets, scale)
    out: dict[str, Any] = {}
    for d, _ in dirs:
        checkpoints = find_checkpoints(d)
        params = trial_params(checkpoints[0])
        env_name = env or params.get("env")
        if not env_name:
            raise PlotError(f"{d}: cannot tell the env; pass --env")
        module, ckpt = load_module(checkpoints)
        title = params.get("name", d.name)
        res = evaluate_module(module, env_name, episodes, seed)
        print(f"[evaluate] {title:<36} mean {res['mean']:8.1f}  median {res['median']:8.1f}  "
              f"[{res['min']:.1f}, {res['max']:.1f}]  {res['ran_to_time_limit']}/{episodes} to the "
              f"time limit {res['terminations'] or ''}", flush=True)
        out[title] = {"checkpoint": str(ckpt), "env": env_name, **res}
    path = (Path(out_dir) if out_dir else RESULTS_DIR / (name or "evaluate")) / "evaluation.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    return path
