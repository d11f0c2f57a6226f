"""The trial archive: finished trials survive a checkout without runs/ (a fresh clone)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

import tte.sweeps as sweeps
from tte.platform.report import archive
from tte.platform.report.data import PlotError, RunData, SweepData
from tte.platform.report.plot import plot_sweep

from test_platform_plots import _log_sweep


def _trial(name: str, params: dict[str, str], steps_done: float, wall_s: float = 60.0):
    return RunData(dict(params), ([500, 1000], [10.0, 20.5]), ([500, 1000], [1.0, 2.0]),
                         steps_done=steps_done, wall_s=wall_s, name=name, parent_run="smoke-1")


def _records(sweep: str, scale: str = "smoke", root=None) -> list[str]:
    return sorted(p.name for p in archive.trials_dir(sweep, scale, root).glob("*.json")
                  if p.name != archive.PLOT_FILE)


def test_records_round_trip_and_only_finished_trials_are_kept(tmp_path):
    params = {"method": "td3", "seed": "0", "steps": "1000"}
    data = SweepData("s", "p", "smoke-1", "smoke", [
        _trial("td3-s0", params, 1000.0),
        _trial("td3-s1", {**params, "seed": "1"}, 750.0),  # stopped short: not kept
        _trial("td3-s2", {**params, "seed": "2"}, 1003.0, wall_s=math.nan),
        _trial("td3-s0", {**params, "override.tau": "0.01"}, 1000.0)])  # same name, other setting
    written = archive.save(data, root=tmp_path)
    assert len(written) == 3 and len(_records("s", root=tmp_path)) == 3  # none overwritten
    assert all(p.name.startswith(("td3-s0-1000steps-", "td3-s2-1000steps-")) for p in written)
    assert archive.save(data, root=tmp_path) == []  # unchanged: not rewritten
    back = {(r.name, r.get("seed"), r.get("override.tau")): r for r in archive.load("s", "smoke", tmp_path)}
    assert sorted(back) == [("td3-s0", "0", "0.01"), ("td3-s0", "0", "none"), ("td3-s2", "2", "none")]
    first = back[("td3-s0", "0", "none")]
    assert (first.params, first.eval, first.train, first.steps_done, first.wall_s) == (
        params, ([500, 1000], [10.0, 20.5]), ([500, 1000], [1.0, 2.0]), 1000.0, 60.0)
    assert math.isnan(back[("td3-s2", "2", "none")].wall_s) and first.origin == "archive"
    assert archive.plot_spec("s", "smoke", tmp_path)["lines"] == ["method", "beta_schedule"]
    assert archive.scales("s", root=tmp_path) == ["smoke"] and archive.scales("x", tmp_path) == []
    archive.save(SweepData("t-dry-run", "p", "r", "smoke", data.runs[:1]), root=tmp_path)
    assert len(archive.load_all("smoke", tmp_path)) == 4
    assert [r.name for r in archive.load_all("smoke", tmp_path,
                                             among=lambda s: s.endswith("-dry-run"))] == ["td3-s0"]
    (archive.trials_dir("s", "smoke", tmp_path) / "bad.json").write_text("{}")
    with pytest.raises(PlotError, match="bad.json is not a trial record"):
        archive.load("s", "smoke", root=tmp_path)


def test_an_observation_noise_trials_noisy_evaluations_are_archived_and_tabled(tmp_path):
    from tte.platform.report import degrade_report

    params = {"method": "ours", "seed": "0", "steps": "1000", "expert": "mpc",
              "degrade_kind": "obs_noise", "degrade_sigma": "0.3"}
    noisy = replace(_trial("ours-s0", params, 1000.0), eval_noisy=([500, 1000], [5.0, 7.5]))
    clean = _trial("ours-s1", {**params, "seed": "1", "degrade_kind": "none",
                               "degrade_sigma": "0"}, 1000.0)
    archive.save(SweepData("s", "p", "smoke-1", "smoke", [noisy, clean]), root=tmp_path)
    back = {r.name: r for r in archive.load("s", "smoke", tmp_path)}
    assert back["ours-s0"].eval_noisy == ([500, 1000], [5.0, 7.5])
    assert back["ours-s1"].eval_noisy == ([], [])  # a clean trial's record has no such curve
    assert "eval_noisy" not in archive.to_record(clean)
    report = degrade_report.Report(list(back.values()), {("obs_noise", 0.3, 0): 10.0,
                                                         ("none", 0.0, 1): 10.0})
    rows = degrade_report.scores_table(report)
    assert any(r.startswith("| obs_noise 0.3 |") and "| 20.5 | 7.5 | – |" in r for r in rows), rows
    assert any(r.startswith("| clean |") and "| 20.5 | – | – |" in r for r in rows), rows


def test_ibrls_hybrid_evaluations_are_archived_and_tabled(tmp_path):
    from tte.platform.report import degrade_report

    params = {"method": "ibrl", "seed": "0", "steps": "1000", "expert": "mpc",
              "degrade_kind": "none", "degrade_sigma": "0"}
    ibrl = replace(_trial("ibrl-s0", params, 1000.0), eval_hybrid=([500, 1000], [30.0, 40.0]))
    ours = _trial("ours-s0", {**params, "method": "ours"}, 1000.0)
    archive.save(SweepData("s", "p", "smoke-1", "smoke", [ibrl, ours]), root=tmp_path)
    back = {r.name: r for r in archive.load("s", "smoke", tmp_path)}
    assert back["ibrl-s0"].eval_hybrid == ([500, 1000], [30.0, 40.0])
    assert back["ours-s0"].eval_hybrid == ([], []) and "eval_hybrid" not in archive.to_record(ours)
    report = degrade_report.Report(list(back.values()), {("none", 0.0, 0): 10.0})
    rows = degrade_report.scores_table(report)
    assert any("| IBRL |" in r and "| 20.5 | – | 40.0 |" in r for r in rows), rows  # its last
    assert any("| Ours |" in r and "| 20.5 | – | – |" in r for r in rows), rows


def test_a_grid_point_is_done_only_with_the_same_setting_and_the_whole_budget():
    spec = sweeps.load("cartpole", "smoke")
    points = spec.points()
    first, second, third, fourth = points[:4]
    runs = [_trial(first.name, first.params(), float(first.steps)),
            _trial(second.name, {**second.params(), "steps": "500"}, 500.0),  # another budget
            _trial(third.name, third.params(), first.steps - 1.0),  # unfinished
            _trial(fourth.name, {**fourth.params(), "sweep": "other"}, float(first.steps))]
    # the fourth ran in another sweep with the same setting (like wind's and lunarlander's)
    assert list(archive.finished_elsewhere(points, runs)) == [first.name, fourth.name]
    skipped = replace(spec, skip=(first.name,))
    assert [p.name for p in skipped.points()] == [p.name for p in points[1:]]
    assert len(skipped.points(include_skipped=True)) == len(points)
    assert "(1 finished earlier, not run again)" in skipped.describe()
    with pytest.raises(sweeps.SweepError, match="skip must be a tuple"):
        replace(spec, skip=[first.name])


def test_a_sweep_skips_and_adopts_what_another_sweep_finished_never_a_dry_runs(capsys):
    from tte.platform.cli import _skip_archived

    wind = sweeps.load("wind", "smoke")
    ll = sweeps.load("lunarlander", "smoke")
    windy = next(p for p in ll.points() if p.env == "lunarlander-wind")
    done = _trial(windy.name, windy.params(), float(windy.steps))
    archive.save(SweepData("lunarlander", "p", "smoke-1", "smoke", [done]))
    archive.save(SweepData("wind-dry-run", "p", "smoke-1", "smoke", [
        _trial(p.name, {**p.params(), "sweep": "wind-dry-run"}, float(p.steps))
        for p in wind.points()]))
    assert _skip_archived(wind) == (windy.name,)  # the dry run's records do not count
    assert "(sweep lunarlander)" in capsys.readouterr().out
    adopted = archive.load("wind", "smoke")  # copied, still naming the sweep that ran it
    assert [(r.name, r.get("sweep")) for r in adopted] == [(windy.name, "lunarlander")]
    dry = replace(wind, name="wind-dry-run")
    assert len(_skip_archived(dry)) == len(wind.points())  # and a dry run counts only its own


def test_plot_draws_the_archive_alone_and_with_new_tracked_trials(tmp_path):
    old = f"sqlite:///{tmp_path / 'old.db'}"
    _log_sweep(old)  # 9 trials; TD3 seed 2 stopped short of its budget
    plot_sweep("tiny", out_dir=tmp_path / "a", tracking_uri=old)  # archives 8
    assert len(_records("tiny")) == 8

    # a fresh clone: no MLflow store at all
    plot_sweep("tiny", out_dir=tmp_path / "b", tracking_uri=f"sqlite:///{tmp_path / 'no.db'}")
    md = (tmp_path / "b" / "summary.md").read_text()
    assert "No tracked run; 8 finished trials from the archive (`results/tiny/trials/smoke/`)" in md
    # the same figures as from the store (its labels too), less the unfinished trial
    assert ("| Ours (mpc) | 3 | 500.0 (range 500.0 to 500.0) | 500.0 (range 500.0 to 500.0) | "
            "not reached (0/3) | 2,000 (range 2,000–3,000; 3/3) |") in md  # IQM, median, sustained, first
    assert "| TD3 | 2 | 350.0 (range 200.0 to 500.0) |" in md

    new = f"sqlite:///{tmp_path / 'new.db'}"
    _log_sweep(new, first_seed=3)  # seeds 3-5 tracked in this checkout, all finished
    plot_sweep("tiny", out_dir=tmp_path / "c", tracking_uri=new)
    md = (tmp_path / "c" / "summary.md").read_text()
    assert "9 trial runs; 8 finished trials from the archive" in md
    assert "| Ours (mpc) | 6 |" in md and "| TD3 | 5 |" in md
    assert len(_records("tiny")) == 8 + 9
    record = next(r for r in archive.load("tiny", "smoke") if r.name == "ours-mpc-s3")
    assert record.eval == ([1000, 2000, 3000], [100.0, 500.0, 500.0])
    assert record.steps_done == 3000.0 and record.wall_s == 3000.0
    # a tracked trial that has run as far as its record replaces it: not counted twice
    plot_sweep("tiny", out_dir=tmp_path / "d", tracking_uri=new)
    assert "9 trial runs; 8 finished trials" in (tmp_path / "d" / "summary.md").read_text()


def test_a_rerun_in_progress_gives_way_to_the_finished_record():
    finished = _trial("td3-s0", {"seed": "0", "steps": "1000"}, 1000.0)
    archived = replace(finished, origin="archive")
    again = replace(finished, steps_done=400.0, eval=([500], [3.0]))  # the same trial, re-run
    data = SweepData("s", "p", "r", "smoke", [again])
    assert archive.merge(data, [archived]) == 1
    assert [(r.origin, r.steps_done) for r in data.runs] == [("archive", 1000.0)]
    further = SweepData("s", "p", "r", "smoke", [replace(finished, steps_done=1004.0)])
    assert archive.merge(further, [archived]) == 0 and further.runs[0].origin == "tracked"


def test_nothing_tracked_nor_archived_is_still_a_clear_error(tmp_path):
    with pytest.raises(PlotError, match="no MLflow store"):
        plot_sweep("nothing", tracking_uri=f"sqlite:///{tmp_path / 'no.db'}")
    bad = archive.trials_dir("broken", "smoke")
    bad.mkdir(parents=True)
    (bad / archive.PLOT_FILE).write_text("{")
    with pytest.raises(PlotError, match="is not JSON"):
        archive.plot_spec("broken", "smoke")
