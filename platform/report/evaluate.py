"""Evaluate trained agents without the expert on more episodes than during training.

    tte evaluate cartpole --episodes 20        # every trial of the newest cartpole run
    tte evaluate runs/ray_results/cartpole/paper-.../ours-mpc-cartpole-s0_...

The low-level policy alone (deterministic, no expert, no skips), as the training-time
evaluation runs it, on episodes seeded ``seed, seed + 1, ...``: mean, median, min and max
return, how many episodes ran to the time limit (truncated, not terminated) and why the
others ended (the env's ``info["termination"]`` where it has one).  With
``--with-experts`` each trial's expert also runs alone on the same episodes (the fair
comparison for "beats the expert"), and each agent gets a paired comparison with it
(``vs_expert``: episodes won, mean difference, bootstrap CI); a trial that used no expert
(TD3, TempoRL) is compared with the one expert that ran on its env's episodes, in this
evaluation or in a kept entry of an earlier one.  Writes
``results/<sweep>/evaluation.json``, keeping the entries of trials not evaluated in this call
that ran on the same episodes (e.g. an entry whose checkpoint is gone), and warning of a
kept entry whose trial has since written a newer checkpoint.  An earlier entry of the same
trial name from another sweep run (a seed run again with other learner options) is kept as
``"<name> @ <run>"``; the report joins each entry to the trial of its own run.

The agents are read from their checkpoints without RLlib
(:func:`tte.algorithms.checkpoint.load_policy`); a seed pack's trial gives one entry per
member, under the member's own trial name, as if it had trained alone.  A method that needs
the expert at deployment (``needs_expert_at_deployment``: residual RL) is evaluated with its
expert, as it is deployed, and its entry says so (``uses_expert_at_deployment``).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tte.algorithms.policy import SkipPolicy
from tte.platform.locations import from_repo, in_repo, results_dir
from tte.platform.report.data import PlotError
from tte.platform.report.evidence import RUN_MARK, run_of
from tte.platform.report.json_files import read_json, write_json
from tte.platform.report.metrics import paired_difference_ci
from tte.platform.report.trials import (
    agents,
    find_checkpoints,
    newest_policy,
    trial_dirs,
    trial_params,
)


def evaluate_policy(policy: SkipPolicy, env_name: str, episodes: int, seed: int,
                    deployed: Any = None) -> dict[str, Any]:
    """Returns, time-limit count and termination causes of the low-level policy ``policy.pi``
    alone on seeded episodes (or of ``deployed``, the policy with its expert, where given)."""
    import tte.envs
    from tte.algorithms.evaluation import evaluate_episodes
    from tte.algorithms.skip_env import unit_action_env

    env = unit_action_env(tte.envs.make(env_name))
    res = evaluate_episodes(deployed or policy.act, env, episodes, seed)
    env.close()
    return {**_stats(res.returns, seed), "ran_to_time_limit": res.ran_to_time_limit,
            "terminations": res.terminations}


def with_its_expert(policy: SkipPolicy, params: dict[str, Any], env_name: str) -> Any:
    """The deployed policy of a trial whose method needs the expert at deployment (residual
    RL: ``clip(expert(s) + scale · π(s))`` with the clean expert, its scale from the trial's
    overrides), else None."""
    from tte.algorithms import methods
    from tte.algorithms.defaults import TABLE2
    from tte.algorithms.degradation import Degradation, clean_expert
    from tte.algorithms.residual import ResidualPolicy
    from tte.algorithms.unit_expert import UnitExpert

    row = methods.METHODS.get(params.get("method"))
    if row is None or not row.needs_expert_at_deployment:
        return None
    import tte.envs
    from tte.experts import make, names

    spec = params.get("params", {})
    expert = spec.get("expert", params.get("expert"))
    if spec.get("degrade_kind") == "mismatch":  # trained with a mismatched MPC, deployed clean
        expert = clean_expert(expert, Degradation("mismatch", float(spec["degrade_sigma"])))
    if expert not in names():
        raise PlotError(f"trial {params.get('name')!r} needs its expert {expert!r} at deployment, "
                        "which is not registered")
    box = tte.envs.make(env_name).action_space
    scale = float((params.get("overrides") or {}).get("residual_scale", TABLE2.residual_scale))
    return ResidualPolicy(policy.pi, UnitExpert(make(expert), box.low, box.high), scale)


def evaluate_expert(expert: str, env_name: str, episodes: int, seed: int) -> dict[str, Any]:
    """Returns of the registered ``expert`` alone on the same seeded episodes."""
    from tte.envs import env_id
    from tte.experts.table import evaluate as run_expert

    return _stats(run_expert(expert, env_id(env_name), list(range(seed, seed + episodes)), 1), seed)


def _stats(returns: Sequence[float], first_seed: int) -> dict[str, Any]:
    r = np.asarray(returns, dtype=np.float64)
    return {"episodes": len(r), "first_seed": first_seed, "mean": float(r.mean()),
            "median": float(np.median(r)), "min": float(r.min()), "max": float(r.max()),
            "returns": r.tolist()}


def _print(title: str, res: dict[str, Any]) -> None:
    tail = (f"  {res['ran_to_time_limit']}/{res['episodes']} to the time limit "
            f"{res['terminations'] or ''}" if "ran_to_time_limit" in res else "")
    print(f"[evaluate] {title:<36} mean {res['mean']:8.1f}  median {res['median']:8.1f}  "
          f"[{res['min']:.1f}, {res['max']:.1f}]{tail}", flush=True)


def versus(agent: Sequence[float], expert: Sequence[float]) -> dict[str, Any]:
    """The agent against its expert on the same episodes: on how many it did better, and
    the mean paired difference with a 95% bootstrap CI over episodes (10,000 resamples)."""
    mean, lo, hi = paired_difference_ci(agent, expert, n_boot=10_000, seed=0)
    better = int((np.asarray(agent) > np.asarray(expert)).sum())
    return {"better": better, "episodes": len(agent), "mean_difference": mean, "ci95": [lo, hi],
            "bootstrap": "paired percentile, 10000 resamples of the episodes, seed 0"}


def _print_versus(agent: str, expert: str, v: dict[str, Any]) -> None:
    lo, hi = v["ci95"]
    print(f"[evaluate] {agent} vs {expert}: better on {v['better']}/{v['episodes']}, "
          f"mean difference {v['mean_difference']:+.1f}, 95% CI [{lo:+.1f}, {hi:+.1f}] "
          "(paired bootstrap over episodes)", flush=True)


def evaluate(targets: Sequence[str], episodes: int = 20, seed: int = 10_000, scale: str | None = None,
             env: str | None = None, out_dir: str | Path | None = None,
             with_experts: bool = False, reuse_experts: bool = False,
             only: Collection[str] | None = None) -> Path:
    """Every trial of ``targets`` (sweep names or trial/checkpoint dirs), and with
    ``with_experts`` every expert they used (key ``expert <name> on <env>``); returns the JSON.
    ``reuse_experts``: an expert whose entry the JSON already holds on the same episodes is
    not run again (an expert is a fixed controller: its returns on given episodes do not
    change; used when each trial of a sweep is evaluated as it finishes).  ``only``: the
    agents (trial names) to evaluate, e.g. a seed pack's members that did not fail."""
    dirs, name = trial_dirs(targets, scale)
    out: dict[str, Any] = {}
    experts: list[tuple[str, str]] = []
    expert_of: dict[str, str] = {}  # agent title -> its expert's title
    scale_of: dict[Path, str | None] = {}  # trial dir -> its sweep scale (params.json)
    for d, _ in dirs:
        try:
            checkpoints = find_checkpoints(d)
        except PlotError:
            if len(dirs) == 1:
                raise
            print(f"[evaluate] {d.name}: no checkpoint yet, skipped", flush=True)
            continue
        params = trial_params(checkpoints[0])
        scale_of[d] = params.get("params", {}).get("scale")
        env_name = env or params.get("env")
        if not env_name:
            raise PlotError(f"{d}: cannot tell the env; pass --env")
        expert = params.get("params", {}).get("expert", params.get("expert"))
        for title, member in agents(params, d.name):  # a seed pack: each member by its name
            if only is not None and title not in only:
                continue
            policy, ckpt = newest_policy(checkpoints, member)
            deployed = with_its_expert(policy, params, env_name)
            res = evaluate_policy(policy, env_name, episodes, seed, deployed)
            _print(title, res)
            out[title] = {"checkpoint": in_repo(ckpt), "env": env_name, **res}
            if deployed is not None:
                out[title]["uses_expert_at_deployment"] = True
            if isinstance(expert, str) and expert != "none":
                expert_of[title] = f"expert {expert} on {env_name}"
                if (expert, env_name) not in experts:
                    experts.append((expert, env_name))
    if not out:
        if only is not None:
            raise PlotError(f"none of {', '.join(only) or 'no agents'} is in {', '.join(map(str, targets))}")
        raise PlotError(f"no trial of {', '.join(map(str, targets))} has a checkpoint yet")
    from tte.experts import names as registered

    scales = set(scale_of.values())
    trials_scale = scales.pop() if len(scales) == 1 else None
    out_path = Path(out_dir) if out_dir else results_dir(name or "evaluate", trials_scale)
    path = out_path / "evaluation.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    on_file = earlier_entries(path, out, episodes, seed) if reuse_experts else {}
    for expert, env_name in experts if with_experts else []:
        if expert not in registered():  # an object of a custom sweep: nothing to rebuild it from
            print(f"[evaluate] expert {expert!r} is not registered: not evaluated", flush=True)
            continue
        title = f"expert {expert} on {env_name}"
        if title in on_file:
            print(f"[evaluate] {title}: its entry on the same episodes is kept", flush=True)
            continue
        res = evaluate_expert(expert, env_name, episodes, seed)
        _print(title, res)
        out[title] = {"env": env_name, **res}
    kept = earlier_entries(path, out, episodes, seed)
    entries = {**kept, **out}
    for agent in [t for t in out if not t.startswith("expert ")]:
        expert_title = expert_of.get(agent) or expert_on_env(entries, out[agent]["env"])
        if expert_title in entries:
            out[agent]["vs_expert"] = versus(out[agent]["returns"], entries[expert_title]["returns"])
            _print_versus(agent, expert_title, out[agent]["vs_expert"])
    if kept:
        print(f"[evaluate] kept {len(kept)} earlier entries of {path} on the same episodes: "
              f"{', '.join(kept)}", flush=True)
    for title, newest in outdated_entries(kept).items():
        print(f"[evaluate] warning: kept entry {title} is of {Path(kept[title]['checkpoint']).name}, "
              f"but its trial now has {newest.name}; to replace it: tte evaluate {newest.parent} "
              f"--episodes {episodes} --seed {seed} --out {path.parent}", flush=True)
    write_json(path, {**kept, **out})
    return path


def expert_on_env(entries: dict[str, Any], env_name: str) -> str | None:
    """The title of the one expert entry on ``env_name`` (this evaluation's or a kept one),
    for a trial that used no expert (TD3, TempoRL); ``None`` if there is none or several."""
    on_env = [t for t, v in entries.items()
              if t.startswith("expert ") and isinstance(v, dict) and v.get("env") == env_name]
    return on_env[0] if len(on_env) == 1 else None


def outdated_entries(entries: dict[str, Any]) -> dict[str, Path]:
    """The entries whose trial dir now holds a newer checkpoint than the one they evaluated
    (title -> that newest checkpoint).  Only the same trial dir is looked at: an entry whose
    dir is gone (or, for a relative path, is not under the current directory) and a trial
    run again in a new experiment dir are not caught."""
    outdated = {}
    for title, entry in entries.items():
        if "checkpoint" not in entry:
            continue  # an expert's entry
        ckpt = from_repo(entry["checkpoint"])
        try:
            newest = find_checkpoints(ckpt.parent)[0]
        except PlotError:
            continue
        if newest.name > ckpt.name:
            outdated[title] = newest
    return outdated


def earlier_entries(path: Path, now: dict[str, Any], episodes: int, seed: int) -> dict[str, Any]:
    """The entries of an existing ``evaluation.json`` that ``now`` does not replace and that
    ran on the same episodes (``episodes`` from seed ``seed``)."""
    old = read_json(path)
    kept = {}
    for k, v in old.items():
        if not (isinstance(v, dict) and v.get("episodes") == episodes and v.get("first_seed") == seed):
            continue
        if k not in now:
            kept[k] = v
        elif "checkpoint" in v and run_of(v["checkpoint"]) != run_of(now[k].get("checkpoint", "")):
            # the same trial name in another sweep run (e.g. a seed run again with other
            # learner options): both stay, the earlier under its run's name
            kept[f"{k}{RUN_MARK}{run_of(v['checkpoint'])}"] = v
    return kept
