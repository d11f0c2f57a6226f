"""The trial archive: finished trials survive a checkout without runs/ (a fresh clone)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

import tte.sweeps as sweeps
from tte.platform import archive, plots

from test_platform_plots import _log_sweep


def _trial(name: str, params: dict[str, str], steps_done: float, wall_s: float = 60.0):
    return plots.RunData(dict(params), ([500, 1000], [10.0, 20.5]), ([500, 1000], [1.0, 2.0]),
                         steps_done=steps_done, wall_s=wall_s, name=name, run="smoke-1")


def test_records_round_trip_and_only_finished_trials_are_kept(tmp_path):
    params = {"method": "td3", "seed": "0", "steps": "1000"}
    data = plots.SweepData("s", "p", "smoke-1", "smoke", [
        _trial("td3-s0", params, 1000.0),
        _trial("td3-s1", {**params, "seed": "1"}, 750.0),  # stopped short: not kept
        _trial("td3-s2", {**params, "seed": "2"}, 1003.0, wall_s=math.nan)])
    written = archive.save(data, root=tmp_path)
    assert sorted(p.name for p in written) == ["td3-s0-1000steps.json", "td3-s2-1000steps.json"]
    assert archive.save(data, root=tmp_path) == []  # unchanged: not rewritten
    back = archive.load("s", "smoke", root=tmp_path)
    assert [(r.name, r.params, r.eval, r.train, r.steps_done) for r in back] == [
        ("td3-s0", params, ([500, 1000], [10.0, 20.5]), ([500, 1000], [1.0, 2.0]), 1000.0),
        ("td3-s2", {**params, "seed": "2"}, ([500, 1000], [10.0, 20.5]),
         ([500, 1000], [1.0, 2.0]), 1003.0)]
    assert back[0].wall_s == 60.0 and math.isnan(back[1].wall_s) and back[0].archived
    assert archive.scales("s", root=tmp_path) == ["smoke"] and archive.scales("x", tmp_path) == []
    archive.save(plots.SweepData("t-dry-run", "p", "r", "smoke", data.runs[:1]), root=tmp_path)
    assert [r.name for r in archive.load_all("smoke", tmp_path)] == ["td3-s0", "td3-s2", "td3-s0"]
    assert [r.name for r in archive.load_all("smoke", tmp_path,
                                             among=lambda s: s.endswith("-dry-run"))] == ["td3-s0"]
    (tmp_path / "s" / "trials" / "smoke" / "bad-1000steps.json").write_text("{}")
    with pytest.raises(plots.PlotError, match="bad-1000steps.json is not a trial record"):
        archive.load("s", "smoke", root=tmp_path)


def test_a_grid_point_is_done_only_with_the_same_params_and_the_whole_budget():
    spec = sweeps.load("cartpole", "smoke")
    points = spec.points()
    first, second, third, fourth = points[:4]
    runs = [_trial(first.name, first.params(), float(first.steps)),
            _trial(second.name, {**second.params(), "steps": "500"}, 500.0),  # another budget
            _trial(third.name, third.params(), first.steps - 1.0),  # unfinished
            _trial(fourth.name, {**fourth.params(), "sweep": "other"}, float(first.steps))]
    # the fourth ran in another sweep with the same setting (like wind's and lunarlander's)
    assert archive.finished_names(points, runs) == (first.name, fourth.name)
    skipped = replace(spec, skip=(first.name,))
    assert [p.name for p in skipped.points()] == [p.name for p in points[1:]]
    assert len(skipped.points(include_skipped=True)) == len(points)
    assert "(1 finished earlier, not run again)" in skipped.describe()
    with pytest.raises(sweeps.SweepError, match="skip must be a tuple"):
        replace(spec, skip=[first.name])


def test_plot_draws_the_archive_alone_and_with_new_tracked_trials(tmp_path):
    old = f"sqlite:///{tmp_path / 'old.db'}"
    _log_sweep(old)  # 9 trials; TD3 seed 2 stopped short of its budget
    plots.plot_sweep("tiny", out_dir=tmp_path / "a", tracking_uri=old)  # archives 8
    root = archive.archive_root()
    assert len(list((root / "tiny" / "trials" / "smoke").glob(archive.RECORDS))) == 8

    # a fresh clone: no MLflow store at all
    plots.plot_sweep("tiny", out_dir=tmp_path / "b", tracking_uri=f"sqlite:///{tmp_path / 'no.db'}")
    md = (tmp_path / "b" / "summary.md").read_text()
    assert "No tracked run; 8 finished trials from the archive (`results/tiny/trials/smoke/`)" in md
    # the same figures as from the store, less the unfinished trial
    assert "| Ours (mpc) | 3 | 500.0 [500.0, 500.0] | 2,000 [2,000–3,000] (3/3) |" in md
    assert "| TD3 | 2 | 350.0 [200.0, 500.0] |" in md

    new = f"sqlite:///{tmp_path / 'new.db'}"
    _log_sweep(new, first_seed=3)  # seeds 3-5 tracked in this checkout, all finished
    plots.plot_sweep("tiny", out_dir=tmp_path / "c", tracking_uri=new)
    md = (tmp_path / "c" / "summary.md").read_text()
    assert "9 trial runs; 8 finished trials from the archive" in md
    assert "| Ours (mpc) | 6 |" in md and "| TD3 | 5 |" in md
    assert len(list((root / "tiny" / "trials" / "smoke").glob(archive.RECORDS))) == 8 + 9
    record = json.loads(Path(root / "tiny" / "trials" / "smoke"
                             / "ours-mpc-s3-3000steps.json").read_text())
    assert record["eval"] == [[1000, 100.0], [2000, 500.0], [3000, 500.0]]
    assert record["steps_done"] == 3000.0 and record["wall_s"] == 3000.0

    # a tracked trial wins over its record (it may have run further): not counted twice
    plots.plot_sweep("tiny", out_dir=tmp_path / "d", tracking_uri=new)
    assert "9 trial runs; 8 finished trials" in (tmp_path / "d" / "summary.md").read_text()


def test_nothing_tracked_nor_archived_is_still_a_clear_error(tmp_path):
    with pytest.raises(plots.PlotError, match="no MLflow store"):
        plots.plot_sweep("nothing", tracking_uri=f"sqlite:///{tmp_path / 'no.db'}")
