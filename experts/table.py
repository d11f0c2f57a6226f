"""Table 1 of the paper, for every expert: ``python -m tte.experts.table --episodes N``.

Runs each expert for N seeded episodes (seeds ``0..N-1``, the same for every expert of an
env) on each env variant and prints mean +- std and median of the undiscounted returns:
``mpc``/``mpc_mismatched``/``mpc_mismatched_strong`` on ConstrainedCartPole,
``ppo``/``heuristic``/``half`` on LunarLander no-wind / wind / max-wind.  Writes ``results/experts.json`` (per-episode returns;
entries from earlier runs with other selections are kept).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import multiprocessing as mp
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import tte.envs  # noqa: F401  (registers the env ids)

#: short env name (tte.envs.ENV_IDS) -> experts evaluated on it.
TABLE: dict[str, list[str]] = {
    "cartpole": ["mpc", "mpc_mismatched", "mpc_mismatched_strong"],
    "lunarlander-nowind": ["ppo", "heuristic", "half"],
    "lunarlander-wind": ["ppo", "heuristic", "half"],
    "lunarlander-maxwind": ["ppo", "heuristic", "half"],
}
#: experts without per-episode state: all episodes can share one act_batch call per step.
STATELESS = {"ppo", "heuristic", "half"}
#: options per expert name; ``half`` is seeded per process with ``seed + first episode seed``
#: (its random actions depend on --workers, which the JSON records).
OPTIONS: dict[str, dict[str, Any]] = {"half": {"seed": 0}}
RESULTS = Path(__file__).resolve().parents[1] / "results" / "experts.json"


def run_episodes(
    expert: Any, env_id: str, seeds: Sequence[int], lockstep: bool = True
) -> list[float]:
    """Undiscounted return of one episode per seed.

    ``lockstep``: all episodes step together with one ``act_batch`` call per step over the
    still-running ones (the expert must be stateless across rows).  Otherwise episodes run
    one after another with ``act`` and ``expert.reset()`` (if any) before each.
    """
    if not lockstep:
        returns = []
        env = gym.make(env_id)
        for seed in seeds:
            if hasattr(expert, "reset"):
                expert.reset()
            obs, _ = env.reset(seed=int(seed))
            total, done = 0.0, False
            while not done:
                obs, r, term, trunc, _ = env.step(np.asarray(expert.act(obs), dtype=np.float32))
                total += float(r)
                done = term or trunc
            returns.append(total)
        env.close()
        return returns
    envs = [gym.make(env_id) for _ in seeds]
    obs = np.stack([env.reset(seed=int(s))[0] for env, s in zip(envs, seeds, strict=True)])
    returns_arr = np.zeros(len(seeds))
    alive = np.ones(len(seeds), dtype=bool)
    while alive.any():
        idx = np.flatnonzero(alive)
        actions = np.asarray(expert.act_batch(obs[idx]), dtype=np.float32)
        for k, i in enumerate(idx):
            o, r, term, trunc, _ = envs[i].step(actions[k])
            obs[i] = o
            returns_arr[i] += r
            if term or trunc:
                alive[i] = False
    for env in envs:
        env.close()
    return returns_arr.tolist()


def _worker(name: str, env_id: str, seeds: list[int]) -> list[float]:
    """One process's share: build the expert by name and run its seeds."""
    import torch

    from tte.experts import make

    torch.set_num_threads(1)
    options = dict(OPTIONS.get(name, {}))
    if "seed" in options:
        options["seed"] += int(seeds[0])
    expert = make(name, **options)
    return run_episodes(expert, env_id, seeds, lockstep=name in STATELESS)


def evaluate(name: str, env_id: str, seeds: list[int], workers: int) -> list[float]:
    """Returns for ``seeds`` (in order), split over ``workers`` processes."""
    if workers <= 1 or len(seeds) < 2:
        return _worker(name, env_id, seeds)
    chunks = [c.tolist() for c in np.array_split(np.asarray(seeds), workers) if len(c)]
    with mp.get_context("spawn").Pool(len(chunks)) as pool:
        parts = pool.starmap(_worker, [(name, env_id, c) for c in chunks])
    return [r for part in parts for r in part]


def unavailable(name: str, env_id: str) -> str | None:
    """Why ``name`` on ``env_id`` cannot run here (module or env not built yet), else None."""
    from tte.experts import make

    try:
        gym.make(env_id).close()
    except Exception as exc:  # noqa: BLE001 - any failure means: skip it
        return f"env {env_id} not available ({type(exc).__name__}: {exc})"
    try:
        make(name, **OPTIONS.get(name, {}))
    except Exception as exc:  # noqa: BLE001
        return f"expert {name!r} not available ({type(exc).__name__}: {exc})"
    return None


def summarize(returns: Sequence[float]) -> dict[str, float]:
    """Mean, (population) std and median of ``returns``."""
    r = np.asarray(returns, dtype=np.float64)
    return {"mean": float(r.mean()), "std": float(r.std()), "median": float(np.median(r))}


def format_table(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Markdown table: one row per (expert, env)."""
    lines = ["| expert | env | N | mean ± std | median |", "|---|---|---|---|---|"]
    for expert, per_env in results.items():
        for env, e in per_env.items():
            lines.append(
                f"| {expert} | {env} | {e['episodes']} | {e['mean']:.1f} ± {e['std']:.1f} "
                f"| {e['median']:.1f} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=50, help="seeded episodes per expert x env")
    p.add_argument("--experts", nargs="+", help="subset of experts (default: all in the table)")
    p.add_argument("--envs", nargs="+", help=f"subset of envs: {', '.join(TABLE)}")
    p.add_argument("--workers", type=int, default=2, help="processes per expert x env")
    p.add_argument("--out", default=str(RESULTS))
    args = p.parse_args(argv)
    all_experts = sorted({e for v in TABLE.values() for e in v})
    bad = [e for e in args.envs or [] if e not in TABLE]
    bad += [x for x in args.experts or [] if x not in all_experts]
    if bad or args.episodes <= 0 or args.workers <= 0:
        print(
            f"error: bad selection {bad or ''} (envs: {', '.join(TABLE)}; experts: "
            f"{', '.join(all_experts)}; --episodes/--workers must be positive)",
            file=sys.stderr,
        )
        return 2

    seeds = list(range(args.episodes))
    out = Path(args.out)
    doc: dict[str, Any] = json.loads(out.read_text()) if out.exists() else {}
    results: dict[str, dict[str, Any]] = doc.get("results", {})
    skipped: dict[str, str] = {}
    t_all = time.time()
    for env in args.envs or list(TABLE):
        env_id = tte.envs.env_id(env)
        for name in TABLE[env]:
            if args.experts and name not in args.experts:
                continue
            why = unavailable(name, env_id)
            if why:
                print(f"skip {name:15s} {env:20s} {why}", flush=True)
                skipped[f"{name}@{env}"] = why
                continue
            t0 = time.time()
            returns = evaluate(name, env_id, seeds, args.workers)
            entry = {
                **summarize(returns),
                "episodes": len(returns),
                "seeds": seeds,
                "options": OPTIONS.get(name, {}),
                "workers": args.workers,
                "env_id": env_id,
                "returns": [round(r, 3) for r in returns],
                "wall_time_s": round(time.time() - t0, 1),
            }
            results.setdefault(name, {})[env] = entry
            print(
                f"{name:15s} {env:20s} mean {entry['mean']:8.1f} ± {entry['std']:6.1f}  "
                f"median {entry['median']:8.1f}  ({entry['wall_time_s']:.0f}s)",
                flush=True,
            )
    wall = time.time() - t_all
    doc = {
        "description": "Table 1: undiscounted episode returns of each expert, seeds 0..N-1",
        "episodes": args.episodes,
        "workers": args.workers,
        "wall_time_s": round(wall, 1),
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "skipped": skipped,
        "results": results,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(format_table(results))
    print(f"wrote {out}  ({wall:.0f}s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
