"""Fig. 4: where does the learned skip policy trust the expert?

Rolls out trained agents *with* their expert (β = 1, deterministic: ``a = π(s)``,
``j = argmax_j Q̄(s, a, j)``) and draws every decision at its state, coloured by the skip
length chosen, over the path the episode took.  With the "half" expert (random where
``x < 0``) a skip policy that learned when to trust the expert picks longer skips where
``x > 0``; :func:`skip_stats` puts a number on it (mean j on each side of the split).

    tte skipmap half                       # newest `half` sweep: one panel per trial
    tte skipmap runs/ray_results/half/paper-.../ours-ppo-...   # or trial / checkpoint dirs

Writes ``results/<name>/skip_map.png``: one panel per expert (the normal one beside the
half one), every agent of that expert pooled, the colour scale over the skip lengths that
occur, and the agents' budget and seed count in the caption; and ``skip_map.json``: per
agent its statistics, its training budget, and the decisions ``[x, y, j]`` and paths drawn,
so :func:`redraw` draws the figure again without the checkpoints.
"""

from __future__ import annotations

import json
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tte.algorithms.policy import SkipPolicy
from tte.platform.locations import in_repo, results_dir
from tte.platform.report.data import PlotError
from tte.platform.report.figures import paper_budget
from tte.platform.report.json_files import read_json, write_json
from tte.platform.report.trials import (
    agents,
    find_checkpoints,
    newest_policy,
    trial_dirs,
    trial_params,
)

#: env name prefix -> (obs indices drawn, axis names); LunarLander: position x, y.
AXES: dict[str, tuple[tuple[int, int], tuple[str, str]]] = {
    "cartpole": ((0, 2), ("cart x (m)", "pole angle θ (rad)")),
    "lunarlander": ((0, 1), ("x", "y")),
}


def axes_for(env_name: str) -> tuple[tuple[int, int], tuple[str, str]]:
    for prefix, value in AXES.items():
        if env_name.lower().startswith(prefix):
            return value
    return (0, 1), ("obs[0]", "obs[1]")


@dataclass
class Trajectory:
    """One episode in the skip MDP: ``decisions [n, obs_dim]`` with ``skips [n]`` (the j the
    skip policy chose), and ``path [m, obs_dim]``: every real state visited after the start."""

    decisions: np.ndarray
    skips: np.ndarray
    path: np.ndarray
    episode_return: float


def skip_stats(trajectories: Sequence[Trajectory], index: int = 0, threshold: float = 0.0) -> dict[str, Any]:
    """Mean chosen j where ``obs[index] < threshold`` and where it is ``>=``, and counts."""
    obs = np.concatenate([t.decisions[:, index] for t in trajectories]) if trajectories else np.zeros(0)
    j = np.concatenate([t.skips for t in trajectories]) if trajectories else np.zeros(0)
    below, above = obs < threshold, obs >= threshold
    return {
        "decisions_below": int(below.sum()), "decisions_above": int(above.sum()),
        "mean_skip_below": float(j[below].mean()) if below.any() else float("nan"),
        "mean_skip_above": float(j[above].mean()) if above.any() else float("nan"),
        "mean_return": float(np.mean([t.episode_return for t in trajectories])) if trajectories else float("nan"),
    }


# ------------------------------------------------------------------ rollouts

def rollout(policy: SkipPolicy, env_name: str, expert: Any, episodes: int = 5,
            seed: int = 0) -> list[Trajectory]:
    """``episodes`` deterministic episodes of the skip MDP with the expert always available."""
    import tte.envs
    from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper

    env = SkipMDPWrapper(tte.envs.make(env_name), expert=expert, mode="expert",
                         max_skip=policy.max_skip, beta=lambda t: 1.0, random_steps=0, seed=seed)
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        decisions, skips, path, ret = [], [], [np.asarray(obs)], 0.0
        done = False
        while not done:
            a, j = policy.predict(np.asarray(obs, dtype=np.float32)[None])
            decisions.append(np.asarray(obs))
            obs, r, term, trunc, info = env.step((a[0], int(j[0]) - 1))  # the env takes j - 1
            skips.append(int(j[0]))  # the chosen j (a skip may end early on termination)
            path.extend(info[SKIP_INFO_KEY].next_obs)
            ret += float(r)  # the plain sum of the skip's rewards
            done = term or trunc
        out.append(Trajectory(np.array(decisions), np.array(skips), np.array(path), ret))
    env.close()
    return out


# ------------------------------------------------------------------ figure

def to_json(t: Trajectory, axes: tuple[int, int], every: int = 4) -> dict[str, Any]:
    """A trajectory as drawn: decisions ``[a, b, j]`` on the two drawn axes and every
    ``every``-th point of its path, 3 decimals."""
    dec = np.column_stack([t.decisions[:, list(axes)], t.skips]) if len(t.skips) else np.zeros((0, 3))
    return {"decisions": np.round(dec, 3).tolist(), "path": np.round(t.path[::every][:, list(axes)], 3).tolist(),
            "return": t.episode_return}


def from_json(entry: dict[str, Any]) -> Trajectory:
    """A :func:`to_json` trajectory back, its two drawn axes as obs 0 and 1."""
    dec = np.asarray(entry["decisions"], dtype=np.float64).reshape(-1, 3)
    return Trajectory(dec[:, :2], dec[:, 2].astype(int),
                      np.asarray(entry["path"], dtype=np.float64).reshape(-1, 2),
                      float(entry["return"]))


def caption(agents: dict[str, dict[str, Any]], paper: tuple[int | None, float | None] = (None, None)
            ) -> str:
    """``Agents after 60k training steps (paper: 1M); 1 agent with the PPO expert ...
    (paper: 10 seeds per expert); ...``: the budget and the agents per expert, beside the
    paper's ``(seeds, steps)`` where given."""
    from tte.platform.report.style import expert_title, steps_label

    steps = sorted({int(a["steps"]) for a in agents.values() if str(a.get("steps", "")).isdigit()})
    per_expert: dict[str, int] = {}
    for a in agents.values():
        per_expert[a["expert"]] = per_expert.get(a["expert"], 0) + 1
    seeds = ", ".join(f"{n} agent{'s' if n != 1 else ''} with the {expert_title(e)}"
                      for e, n in per_expert.items())
    trained = (" / ".join(steps_label(s) for s in steps) or "?") + " training steps"
    paper_seeds, paper_steps = paper
    if paper_steps and steps != [int(paper_steps)]:
        trained += f" (paper: {steps_label(paper_steps)})"
    if paper_seeds and set(per_expert.values()) != {paper_seeds}:
        seeds += f" (paper: {paper_seeds} seeds per expert)"
    return (f"Agents after {trained}; {seeds}; rolled out with the expert always "
            "available, every decision coloured by the chosen skip length j.")


def plot_skip_maps(panels: dict[str, list[Trajectory]], out: Path, axes: tuple[int, int] = (0, 1),
                   split: float | None = 0.0, axis_names: tuple[str, str] = ("x", "y"),
                   note: str = "") -> Path:
    """One panel per expert side by side: paths in grey, decisions coloured by j over the
    skip lengths that occur; the split as a line; ``note`` as the caption."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import BoundaryNorm

    occurring = [int(j) for ts in panels.values() for t in ts for j in t.skips]
    lo, hi = (min(occurring), max(occurring)) if occurring else (1, 1)
    cmap = plt.get_cmap("viridis", hi - lo + 1)
    norm = BoundaryNorm(np.arange(lo - 0.5, hi + 1.5), hi - lo + 1)
    n = len(panels)
    fig, axs = plt.subplots(1, n, figsize=(5.2 * n, 4.6), squeeze=False, sharex=True, sharey=True)
    sc = None
    for ax, (title, trajs) in zip(axs[0], panels.items(), strict=True):
        for t in trajs:
            ax.plot(t.path[:, axes[0]], t.path[:, axes[1]], color="0.8", lw=0.7, zorder=1)
            sc = ax.scatter(t.decisions[:, axes[0]], t.decisions[:, axes[1]], c=t.skips, cmap=cmap,
                            norm=norm, s=12, zorder=2)
        if split is not None:
            ax.axvline(split, color="k", ls=":", lw=1)
            st = skip_stats(trajs, axes[0], split)
            ax.set_title(f"{title}\nmean j {st['mean_skip_below']:.2f} where {axis_names[0]} < "
                         f"{split:g}, {st['mean_skip_above']:.2f} where ≥", fontsize=9)
        else:
            ax.set_title(title, fontsize=9)
        ax.set_xlabel(axis_names[0])
        ax.set_ylabel(axis_names[1])
        ax.grid(alpha=0.3)
    if sc is not None:
        fig.colorbar(sc, ax=axs[0].tolist(), ticks=range(lo, hi + 1), label="chosen skip length j")
    if note:
        fig.text(0.01, -0.02, note, fontsize=8, va="top", wrap=True)
    path = out / "skip_map.png"
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def _panels_by_expert(trials: dict[str, tuple[dict[str, Any], list[Trajectory]]]
                      ) -> dict[str, list[Trajectory]]:
    """One panel per expert, the normal expert first: every agent trained with it pooled."""
    from tte.platform.report.style import expert_title

    out: dict[str, list[Trajectory]] = {}
    for info, trajs in sorted(trials.values(), key=lambda it: (it[0]["expert"] == "half",
                                                                it[0]["expert"])):
        out.setdefault(expert_title(info["expert"]), []).extend(trajs)
    return out


def redraw(json_path: str | Path, out_dir: str | Path | None = None) -> Path:
    """Draw ``skip_map.png`` again from a ``skip_map.json`` that holds the trajectories."""
    json_path = Path(json_path)
    stats = json.loads(json_path.read_text())
    trials = {title: (info, [from_json(e) for e in info["trajectories"]])
              for title, info in stats.items() if info.get("trajectories")}
    if not trials:
        raise PlotError(f"{json_path} holds no trajectories (written before they were kept): "
                        "run `tte skipmap` on the trained agents again")
    env = next(iter(trials.values()))[0]["env"]
    return plot_skip_maps(_panels_by_expert(trials), Path(out_dir or json_path.parent), axes=(0, 1),
                          axis_names=axes_for(env)[1],
                          note=caption(stats, paper_budget(json_path.parent.name)))


def skipmap(targets: Sequence[str], out_dir: str | Path | None = None, episodes: int = 5,
            env: str | None = None, expert: str | None = None, seed: int = 0,
            scale: str | None = None, keep_earlier: bool = False,
            only: Collection[str] | None = None) -> list[Path]:
    """Fig. 4 for a sweep name (its newest experiment at ``scale``: every trial that has an
    expert) or for trial/checkpoint dirs.  ``env`` / ``expert`` (names) override what the
    trial's ``params.json`` says.  ``keep_earlier``: the agents of an existing
    ``skip_map.json`` that this call does not replace stay in it and in the figure (those
    with trajectories: a sweep adds each trial as it finishes).  ``only``: the agents
    (trial names) to roll out, e.g. a seed pack's members that did not fail.  Returns the
    PNG and JSON written."""
    import tte.experts

    dirs, name = trial_dirs(targets, scale)
    trials: dict[str, tuple[dict[str, Any], list[Trajectory]]] = {}
    for d, explicit in dirs:
        checkpoints = find_checkpoints(d)
        params = trial_params(checkpoints[0])
        env_name = env or params.get("env")
        expert_name = expert or params.get("params", {}).get("expert")
        if not env_name or not expert_name or expert_name == "none":
            if explicit:
                raise PlotError(f"{d}: cannot tell the env and the expert; pass --env and --expert")
            print(f"[skipmap] {d.name}: no expert, skipped", flush=True)
            continue
        members = params.get("members") or []
        for title, member in agents(params, d.name):  # a seed pack: each member by its name
            if only is not None and title not in only:
                continue
            policy, ckpt = newest_policy(checkpoints, member)
            print(f"[skipmap] {title}: {episodes} episodes with expert {expert_name!r}",
                  flush=True)
            trajs = rollout(policy, env_name, tte.experts.make(expert_name), episodes, seed)
            drawn = axes_for(env_name)[0]
            own = members[member]["params"] if member is not None else params.get("params", {})
            info = {"checkpoint": in_repo(ckpt), "env": env_name, "expert": expert_name,
                    "steps": own.get("steps"), "seed": own.get("seed"),
                    **skip_stats(trajs, index=drawn[0]),
                    "trajectories": [to_json(t, drawn) for t in trajs]}
            trials[title] = (info, [from_json(e) for e in info["trajectories"]])
    if not trials:
        raise PlotError(f"no trial with an expert in {', '.join(targets)}")
    scales = {trial_params(find_checkpoints(d)[0]).get("params", {}).get("scale") for d, _ in dirs}
    trials_scale = scales.pop() if len(scales) == 1 else None
    out = Path(out_dir) if out_dir else results_dir(name or "skipmap", trials_scale)
    out.mkdir(parents=True, exist_ok=True)
    if keep_earlier:
        earlier = read_json(out / "skip_map.json")
        trials = {title: (info, [from_json(e) for e in info["trajectories"]])
                  for title, info in earlier.items()
                  if title not in trials and info.get("trajectories")} | trials
    stats = {title: info for title, (info, _) in trials.items()}
    env_name = next(iter(stats.values()))["env"]
    png = plot_skip_maps(_panels_by_expert(trials), out, axes=(0, 1),
                         axis_names=axes_for(env_name)[1],
                         note=caption(stats, paper_budget(name) if name else (None, None)))
    js = out / "skip_map.json"
    write_json(js, stats, indent=1)
    return [png, js]
