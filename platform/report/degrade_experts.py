"""``J_expert`` of the degradation sweep: each cell's degraded expert alone on the clean env.

For a trial of seed ``s`` in cell ``(kind, σ)`` the expert is degraded as in training
(:func:`tte.algorithms.degradation.degrade`, drawn from ``s``: the same bias, the same noise
stream) and rolled out alone for ``episodes`` episodes seeded like the trial's evaluation
(``10_000 + 1000 · s + i``); ``J_expert`` is their mean return.  The rewards are those of the
clean env's dynamics (observation noise changes what the expert sees, not the env).

Measured once and kept in ``expert_returns.json`` beside the figures (keyed by cell, seed and
episode count), so a report is redrawn without rolling the MPC out again.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from tte.algorithms.degradation import Degradation, degrade, mismatch_expert

EVAL_SEED_BASE = 10_000  # the learner's evaluation seeds: 10_000 + 1000 · seed + episode


def expert_return(kind: str, sigma: float, seed: int, episodes: int, env: str = "cartpole",
                  expert: str = "mpc") -> float:
    """The mean return of ``expert`` degraded by ``(kind, sigma)`` from ``seed``, alone on
    ``env`` over ``episodes`` seeded episodes (``mismatch``: the mismatched MPC itself)."""
    import tte.envs
    import tte.experts

    name = mismatch_expert(sigma) if kind == "mismatch" else expert
    clean_env = tte.envs.make(env)
    agent, run_env = degrade(tte.experts.make(name), clean_env, Degradation(kind, sigma, seed))
    returns = []
    for i in range(episodes):
        obs, _ = run_env.reset(seed=EVAL_SEED_BASE + 1000 * seed + i)
        if hasattr(agent, "reset"):
            agent.reset()
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = run_env.step(agent.act(obs))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    run_env.close()
    return float(np.mean(returns))


def _key(kind: str, sigma: float, seed: int, episodes: int) -> str:
    return f"{kind}/{sigma:g}/s{seed}/{episodes}ep"


def expert_returns(cells_and_seeds: Iterable[tuple[str, float, int]], episodes: int,
                   cache: Path) -> dict[tuple[str, float, int], float]:
    """``{(kind, sigma, seed): J_expert}``, measured where ``cache`` (a JSON file) lacks it and
    written back."""
    known: dict[str, float] = json.loads(cache.read_text()) if cache.is_file() else {}
    out: dict[tuple[str, float, int], float] = {}
    for kind, sigma, seed in sorted(set(cells_and_seeds)):
        key = _key(kind, sigma, seed, episodes)
        if key not in known:
            known[key] = expert_return(kind, sigma, seed, episodes)
        out[(kind, sigma, seed)] = float(known[key])
    if not out:
        return out
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(known, indent=1, sort_keys=True) + "\n")
    return out
