"""Fig. 4 tooling: skip statistics by region, and the map from a real checkpoint."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from tte.platform.report.data import PlotError
from tte.platform.report.skipmap import Trajectory, skip_stats, skipmap

from conftest import small_config


def test_skip_stats_split_by_region_hand_computed():
    t1 = Trajectory(np.array([[-1.0, 0], [-0.5, 0], [0.5, 0]]), np.array([1, 2, 4]), np.zeros((7, 2)), 3.0)
    t2 = Trajectory(np.array([[0.0, 0], [2.0, 0]]), np.array([3, 3]), np.zeros((6, 2)), 5.0)
    st = skip_stats([t1, t2], index=0, threshold=0.0)
    assert (st["decisions_below"], st["decisions_above"]) == (2, 3)
    assert st["mean_skip_below"] == pytest.approx(1.5)  # (1 + 2) / 2
    assert st["mean_skip_above"] == pytest.approx(10 / 3)  # (4 + 3 + 3) / 3; x = 0 counts as above
    assert st["mean_return"] == pytest.approx(4.0)


def trained_trial(tmp_path, method: str, name: str, expert: str):
    """A trial dir after one 300-step iteration of ``method`` on PointReach, as a sweep
    leaves it: ``checkpoint_000000`` and a ``params.json`` naming ``name`` and ``expert``."""
    algo = small_config(method, steps_per_iteration=300).build_algo()
    algo.train()
    algo.save_to_path(str(tmp_path / "trial" / "checkpoint_000000"))
    algo.stop()
    (tmp_path / "trial" / "params.json").write_text(json.dumps(
        {"tte": {"name": name, "env": "pointreach", "params": {"expert": expert}}}))
    return tmp_path / "trial"


def test_skipmap_from_a_checkpoint(ray_local, tmp_path, monkeypatch):
    trained_trial(tmp_path, "ours", "ours-point_reach-s0", "point_reach")
    png, js = skipmap([str(tmp_path / "trial")], out_dir=str(tmp_path / "out"), episodes=2)
    assert png.stat().st_size > 10_000
    stats = json.loads(js.read_text())["ours-point_reach-s0"]
    assert stats["decisions_below"] + stats["decisions_above"] > 0
    assert 1.0 <= np.nanmax([stats["mean_skip_below"], stats["mean_skip_above"]]) <= 3.0  # J = 3

    # By sweep name: the newest experiment's trials; one without an expert (TD3) is skipped.
    exp = tmp_path / "store" / "demo" / "paper-20260101-000000"
    shutil.copytree(tmp_path / "trial", exp / "ours-trial")
    shutil.copytree(tmp_path / "trial", exp / "td3-trial")
    (exp / "td3-trial" / "params.json").write_text(json.dumps(
        {"tte": {"name": "td3-s0", "env": "pointreach", "params": {"expert": "none"}}}))
    (exp / "tte_sweep.pkl").write_bytes(b"")
    monkeypatch.setenv("TTE_STORAGE_PATH", str(tmp_path / "store"))
    _, js = skipmap(["demo"], out_dir=str(tmp_path / "out2"), episodes=1, scale="paper")
    assert list(json.loads(js.read_text())) == ["ours-point_reach-s0"]


def test_skipmap_bad_target_is_a_clear_error(tmp_path):
    with pytest.raises(PlotError, match="neither a path nor a sweep"):
        skipmap(["no-such-sweep"], out_dir=str(tmp_path))
    with pytest.raises(PlotError, match="no RLlib checkpoint"):
        skipmap([str(tmp_path)], out_dir=str(tmp_path))


def test_evaluate_a_checkpoint(ray_local, tmp_path):
    """``tte evaluate``: the policy alone on N seeded episodes, the same numbers twice."""
    from tte.platform.cli import main

    algo = small_config("td3", steps_per_iteration=300).build_algo()
    algo.train()
    algo._evaluate()  # the training-time evaluation: 5 episodes from seed 10000, current weights
    in_training = algo._last_eval["eval_return_mean"]
    algo.save_to_path(str(tmp_path / "trial" / "checkpoint_000000"))
    algo.stop()
    (tmp_path / "trial" / "params.json").write_text(json.dumps({"tte": {"name": "td3-s0", "env": "pointreach"}}))
    main(["evaluate", str(tmp_path / "trial"), "--episodes", "5", "--out", str(tmp_path / "o5")])
    five = json.loads((tmp_path / "o5" / "evaluation.json").read_text())["td3-s0"]
    assert five["mean"] == pytest.approx(in_training, abs=1e-9)  # same episodes, same policy
    args = ["evaluate", str(tmp_path / "trial"), "--episodes", "3", "--out", str(tmp_path / "o")]
    assert main(args) == 0
    first = json.loads((tmp_path / "o" / "evaluation.json").read_text())["td3-s0"]
    assert first["episodes"] == 3 and len(first["returns"]) == 3
    assert first["min"] <= first["median"] <= first["max"] and 0 <= first["ran_to_time_limit"] <= 3
    # entries of trials not evaluated in this call stay if they ran on the same episodes, else
    # they go
    earlier = json.loads((tmp_path / "o" / "evaluation.json").read_text())
    earlier["old-s9"] = {**first, "mean": -1.0}
    earlier["old-s8"] = {**first, "first_seed": 7}
    (tmp_path / "o" / "evaluation.json").write_text(json.dumps(earlier))
    assert main(args) == 0
    again = json.loads((tmp_path / "o" / "evaluation.json").read_text())
    assert again["td3-s0"]["returns"] == first["returns"]
    assert sorted(again) == ["old-s9", "td3-s0"] and again["old-s9"]["mean"] == -1.0
    # a trial that has not reached its first checkpoint (a sweep in progress) is skipped
    (tmp_path / "young").mkdir()
    (tmp_path / "young" / "params.json").write_text(json.dumps({"tte": {"name": "td3-s1", "env": "pointreach"}}))
    both = ["evaluate", str(tmp_path / "trial"), str(tmp_path / "young"), "--episodes", "3",
            "--out", str(tmp_path / "b")]
    assert main(both) == 0
    assert list(json.loads((tmp_path / "b" / "evaluation.json").read_text())) == ["td3-s0"]
    assert main(["evaluate", str(tmp_path / "young"), "--out", str(tmp_path / "y")]) != 0


def test_evaluate_with_the_expert_on_the_same_episodes(ray_local, tmp_path):
    from tte.experts.table import evaluate as run_expert
    from tte.platform.cli import main

    trained_trial(tmp_path, "ours", "ours-s0", "point_reach")
    assert main(["evaluate", str(tmp_path / "trial"), "--episodes", "3", "--seed", "7",
                 "--with-experts", "--out", str(tmp_path / "o")]) == 0
    out = json.loads((tmp_path / "o" / "evaluation.json").read_text())
    assert list(out) == ["ours-s0", "expert point_reach on pointreach"]
    expert = out["expert point_reach on pointreach"]
    from tte.envs import env_id

    assert expert["returns"] == pytest.approx(run_expert("point_reach", env_id("pointreach"), [7, 8, 9], 1))
    assert expert["mean"] > out["ours-s0"]["mean"]  # the expert reaches; 300 steps of learning do not
    vs = out["ours-s0"]["vs_expert"]  # paired over the same 3 episodes
    diffs = [a - b for a, b in zip(out["ours-s0"]["returns"], expert["returns"], strict=True)]
    assert vs["episodes"] == 3 and vs["better"] == sum(d > 0 for d in diffs)
    assert vs["mean_difference"] == pytest.approx(sum(diffs) / 3)
    eps = 1e-9  # a resampled mean of equal differences may differ from them in the last bit
    assert min(diffs) - eps <= vs["ci95"][0] <= vs["mean_difference"] <= vs["ci95"][1] <= max(diffs) + eps


def test_a_trial_without_an_expert_is_compared_with_the_expert_on_its_env(ray_local, tmp_path):
    """TD3 has no expert of its own: it gets ``vs_expert`` against the one expert entry on
    its env (here an entry kept in evaluation.json, whose expert is not evaluated in this call),
    and none when two experts ran there."""
    from tte.platform.cli import main

    trained_trial(tmp_path, "td3", "td3-s0", "none")
    expert = {"env": "pointreach", "episodes": 3, "first_seed": 7, "returns": [-5.0, 0.0, 5.0]}
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "evaluation.json").write_text(json.dumps({"expert a on pointreach": expert}))
    args = ["evaluate", str(tmp_path / "trial"), "--episodes", "3", "--seed", "7", "--out", str(tmp_path / "o")]
    assert main(args) == 0
    out = json.loads((tmp_path / "o" / "evaluation.json").read_text())
    diffs = [a - b for a, b in zip(out["td3-s0"]["returns"], expert["returns"], strict=True)]
    assert out["td3-s0"]["vs_expert"]["mean_difference"] == pytest.approx(sum(diffs) / 3)
    assert out["td3-s0"]["vs_expert"]["better"] == sum(d > 0 for d in diffs)

    other = {**expert, "returns": [1.0, 2.0, 3.0]}
    (tmp_path / "o" / "evaluation.json").write_text(json.dumps(
        {"expert a on pointreach": expert, "expert b on pointreach": other}))
    assert main(args) == 0
    assert "vs_expert" not in json.loads((tmp_path / "o" / "evaluation.json").read_text())["td3-s0"]


def test_a_kept_entry_is_outdated_when_its_trial_has_a_newer_checkpoint(tmp_path):
    """A kept entry whose trial dir has since written a newer checkpoint is flagged; one whose
    dir is gone, one of the newest checkpoint and an expert's entry are not."""
    from tte.algorithms.checkpoint import MODULE_PATH
    from tte.platform.report.evaluate import outdated_entries

    for trial, names in {"a": ["checkpoint_000000", "checkpoint_000001"], "b": ["checkpoint_000003"]}.items():
        for name in names:
            (tmp_path / trial / name / MODULE_PATH).mkdir(parents=True)
    entries = {"a-s0": {"checkpoint": str(tmp_path / "a" / "checkpoint_000000")},
               "b-s0": {"checkpoint": str(tmp_path / "b" / "checkpoint_000003")},
               "gone-s0": {"checkpoint": str(tmp_path / "gone" / "checkpoint_000000")},
               "expert x on y": {"env": "y", "returns": [1.0]}}
    assert outdated_entries(entries) == {"a-s0": tmp_path / "a" / "checkpoint_000001"}


def _trajectory(xs, skips) -> Trajectory:
    dec = np.column_stack([xs, np.linspace(1, 0, len(xs)), np.zeros(len(xs))])
    return Trajectory(dec, np.asarray(skips), dec.copy(), 100.0)


def test_fig4_is_redrawn_from_its_json_with_one_panel_per_expert(tmp_path):
    """The normal expert's panel beside the half expert's, each pooling its agents; the
    colour scale spans the skip lengths that occur; the caption names budget and agents."""
    from tte.platform.report.skipmap import (
        _panels_by_expert,
        caption,
        from_json,
        redraw,
        to_json,
    )

    half = _trajectory([-0.5, -0.1, 0.2, 0.6], [1, 1, 3, 4])
    normal = _trajectory([-0.3, 0.3], [2, 2])
    back = from_json(to_json(half, (0, 1)))
    assert back.skips.tolist() == [1, 1, 3, 4] and back.decisions[:, 0].tolist() == [-0.5, -0.1, 0.2, 0.6]
    stats = {f"ours-{e}-s{s}": {"env": "lunarlander-nowind", "expert": e, "steps": "60000",
                                "trajectories": [to_json(t, (0, 1))]}
             for e, t, s in (("half", half, 0), ("ppo", normal, 0), ("half", half, 1))}
    trials = {k: (v, [from_json(e) for e in v["trajectories"]]) for k, v in stats.items()}
    panels = _panels_by_expert(trials)
    assert [len(p) for p in panels.values()] == [1, 2]  # ppo first, then both half agents
    assert list(panels) == ["PPO expert (trained without wind)", "half expert (random where x < 0)"]
    assert caption(stats).startswith("Agents after 60k training steps; 2 agents with the half "
                                     "expert (random where x < 0), 1 agent with the PPO expert")
    assert caption(stats, (10, 1e6)).startswith(
        "Agents after 60k training steps (paper: 1M); 2 agents with the half expert (random where "
        "x < 0), 1 agent with the PPO expert (trained without wind) (paper: 10 seeds per expert);")
    (tmp_path / "skip_map.json").write_text(json.dumps(stats))
    png = redraw(tmp_path / "skip_map.json")
    assert png == tmp_path / "skip_map.png" and png.read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "old.json").write_text(json.dumps({"a": {"env": "x", "expert": "half"}}))
    with pytest.raises(PlotError, match="no trajectories"):
        redraw(tmp_path / "old.json")


class FinishedTrial:
    """What ``ArchiveFinishedCallback`` reads of a Tune trial that finished: its directory."""

    def __init__(self, path):
        self.path = str(path)

    def __str__(self):
        return self.path.rsplit("/", 1)[-1]


def two_finished_trials(tmp_path, monkeypatch):
    """Two trained Ours trials (``ours-s0``, ``ours-s1``) on PointReach as finished Tune
    trials, the archive under ``tmp_path / "archive"`` and MLflow's archiving left out."""
    import tte.platform.report.load as load

    monkeypatch.setenv("TTE_ARCHIVE_DIR", str(tmp_path / "archive"))
    monkeypatch.setattr(load, "save_tracked", lambda *a, **k: [])
    first = trained_trial(tmp_path, "ours", "ours-s0", "point_reach")
    second = tmp_path / "second"
    shutil.copytree(first, second)
    (second / "params.json").write_text(json.dumps(
        {"tte": {"name": "ours-s1", "env": "pointreach", "params": {"expert": "point_reach"}}}))
    return FinishedTrial(first), FinishedTrial(second)


def test_a_finished_trial_is_evaluated_held_out_beside_the_archive(ray_local, tmp_path, monkeypatch, capsys):
    """``held_out_episodes``: as a trial finishes, its final policy and its expert run on the
    shared episodes into the archive's ``evaluation.json``; the expert runs once per sweep."""
    import tte.platform.report.evaluate as evaluation
    from tte.platform.run.runner import ArchiveFinishedCallback

    first, second = two_finished_trials(tmp_path, monkeypatch)
    cb = ArchiveFinishedCallback("demo", "paper", tmp_path, held_out_episodes=3)
    cb.on_trial_complete(0, [], first)
    path = tmp_path / "archive" / "demo" / "evaluation.json"
    out = json.loads(path.read_text())
    assert sorted(out) == ["expert point_reach on pointreach", "ours-s0"]
    assert out["ours-s0"]["episodes"] == 3 and out["ours-s0"]["first_seed"] == 10_000
    assert out["ours-s0"]["checkpoint"].endswith("checkpoint_000000")
    assert "vs_expert" in out["ours-s0"]
    expert = out["expert point_reach on pointreach"]

    calls = []
    run_expert = evaluation.evaluate_expert
    monkeypatch.setattr(evaluation, "evaluate_expert", lambda *a: calls.append(a) or run_expert(*a))
    cb.on_trial_complete(0, [], second)  # the expert's entry on these episodes is kept
    out = json.loads(path.read_text())
    assert calls == [] and sorted(out) == ["expert point_reach on pointreach", "ours-s0", "ours-s1"]
    assert out["expert point_reach on pointreach"] == expert
    assert out["ours-s1"]["vs_expert"]["episodes"] == 3

    # another scale writes beside its own archive; a trial that cannot be evaluated is a
    # warning that says how to run it again, and the sweep goes on
    smoke = ArchiveFinishedCallback("demo", "smoke", tmp_path, held_out_episodes=2)
    smoke.on_trial_complete(0, [], first)
    assert len(calls) == 1  # other episodes: the expert runs on them
    assert (tmp_path / "archive" / "demo" / "smoke" / "evaluation.json").is_file()
    (tmp_path / "empty").mkdir()
    smoke.on_trial_complete(0, [], FinishedTrial(tmp_path / "empty"))
    err = capsys.readouterr().err
    assert "held-out evaluation of empty failed" in err and "tte evaluate" in err
    # off by default: nothing evaluated
    before = path.read_text()
    ArchiveFinishedCallback("demo", "paper", tmp_path).on_trial_complete(0, [], second)
    assert path.read_text() == before


def test_a_finished_trial_is_added_to_the_sweeps_skip_map(ray_local, tmp_path, monkeypatch, capsys):
    """``skipmap_episodes``: each trial, as it finishes, joins the sweep's ``skip_map.json``
    (with its trajectories) and the figure is drawn again with every agent so far."""
    from tte.platform.run.runner import ArchiveFinishedCallback

    first, second = two_finished_trials(tmp_path, monkeypatch)
    cb = ArchiveFinishedCallback("demo", "paper", tmp_path, skipmap_episodes=1)
    cb.on_trial_complete(0, [], first)
    js = tmp_path / "archive" / "demo" / "skip_map.json"
    assert list(json.loads(js.read_text())) == ["ours-s0"]
    cb.on_trial_complete(0, [], second)
    stats = json.loads(js.read_text())
    assert sorted(stats) == ["ours-s0", "ours-s1"] and all(len(s["trajectories"]) == 1 for s in stats.values())
    assert (tmp_path / "archive" / "demo" / "skip_map.png").stat().st_size > 10_000
    assert not (tmp_path / "archive" / "demo" / "evaluation.json").exists()  # held-out is off
    (tmp_path / "empty").mkdir()
    cb.on_trial_complete(0, [], FinishedTrial(tmp_path / "empty"))
    assert "--keep-earlier" in capsys.readouterr().err
    assert sorted(json.loads(js.read_text())) == ["ours-s0", "ours-s1"]  # nothing lost
