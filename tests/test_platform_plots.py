"""Plot/table maths (exact) and figures + summary.md from a tiny synthetic MLflow store."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from tte.platform.locations import REPO_ROOT, RESULTS_DIR, results_dir
from tte.platform.report.data import PlotError, RunData, SweepData
from tte.platform.report.figures import plot_beta_schedules, steps_label
from tte.platform.report.group import include_trials, line_label, ran_beta_schedule
from tte.platform.report.load import load_sweep
from tte.platform.report.metrics import (
    align,
    auc_normalised,
    band,
    censored_median,
    common_grid,
    median_min_max,
    paired_difference_ci,
    ratio_lower_bound,
    ratio_of_medians,
    steps_to_threshold,
)
from tte.platform.report.plot import plot_sweep
from tte.platform.report.summary import LineStats, Speedup, speedup

# ------------------------------------------------------------------ maths

def test_steps_label_is_short():
    """Step ticks read 25k, not 25000 (five-digit ticks ran into each other at 2e5 steps)."""
    assert [steps_label(x) for x in (0, 500, 25_000, 125_000, 1_000_000, 1_500_000, -50_000)] == \
        ["0", "500", "25k", "125k", "1M", "1.5M", "-50k"]



def test_common_grid_and_align_interpolate_without_extrapolating():
    a = ([0, 10, 20], [0.0, 10.0, 40.0])
    b = ([5, 15], [1.0, 3.0])
    grid = common_grid([a, b])
    assert grid.tolist() == [0, 5, 10, 15, 20]
    m = align([a, b], grid)
    assert m[0].tolist() == [0.0, 5.0, 10.0, 25.0, 40.0]
    assert np.isnan(m[1, 0]) and np.isnan(m[1, 4])
    assert m[1, 1:4].tolist() == [1.0, 2.0, 3.0]


def test_band_median_min_max_over_seeds():
    m = np.array([[1.0, 4.0, np.nan], [3.0, 2.0, np.nan], [2.0, np.nan, np.nan]])
    med, lo, hi = band(m)
    assert med[:2].tolist() == [2.0, 3.0] and lo[:2].tolist() == [1.0, 2.0]
    assert hi[:2].tolist() == [3.0, 4.0]
    assert np.isnan(med[2]) and np.isnan(lo[2]) and np.isnan(hi[2])


def test_steps_to_threshold_first_crossing():
    steps, vals = [1000, 2000, 3000, 4000], [100.0, 500.0, 450.0, 500.0]
    assert steps_to_threshold(steps, vals, 500) == 2000.0
    assert steps_to_threshold(steps, vals, 499.9) == 2000.0
    assert steps_to_threshold(steps, vals, 501) is None
    assert steps_to_threshold([], [], 1) is None


def test_censored_median_is_honest_about_not_reached():
    assert censored_median([1000, 3000, None]) == 3000.0
    assert censored_median([1000, None, None]) is None  # most seeds never got there
    assert censored_median([1000, 2000, None, None]) is None  # median = (2000 + inf) / 2
    assert censored_median([4000, 2000]) == 3000.0
    assert censored_median([]) is None


def test_auc_normalised_exact():
    # trapezoid: (0+100)/2*1000 + (100+300)/2*1000 = 250000 over 2000 steps = 125; / 500
    assert auc_normalised([0, 1000, 2000], [0.0, 100.0, 300.0], 500.0) == pytest.approx(0.25)
    assert auc_normalised([0, 1000], [500.0, 500.0], 500.0) == 1.0
    assert auc_normalised([700], [100.0], 200.0) == 0.5
    assert math.isnan(auc_normalised([], [], 1.0))


def test_median_min_max_and_ratio():
    assert median_min_max([3.0, 1.0, math.nan, 2.0]) == (2.0, 1.0, 3.0)
    assert all(math.isnan(x) for x in median_min_max([]))
    assert ratio_of_medians([4.0, 6.0, 8.0], [1.0, 2.0, 3.0]) == 3.0
    assert ratio_of_medians([1.0], [0.0]) == math.inf


def test_paired_difference_ci_exact_cases():
    # every pair differs by 3: the CI collapses onto 3
    assert paired_difference_ci([5, 7, 9], [2, 4, 6]) == (3.0, 3.0, 3.0)
    # differences (0, 2): resampled means are 0, 1, 2 with probability 1/4, 1/2, 1/4, so the
    # 2.5 % and 97.5 % percentiles are 0 and 2
    assert paired_difference_ci([1, 3], [1, 1], n_boot=4000) == (1.0, 0.0, 2.0)
    with pytest.raises(ValueError, match="equally long"):
        paired_difference_ci([1, 2], [1])


def test_ratio_lower_bound_when_the_base_has_not_reached():
    # TD3 not reached by 230k (1 seed); Ours at 40k: the speed-up exceeds 230k / 40k
    assert ratio_lower_bound([None], [230_000.0], [40_000.0]) == 5.75
    # seeds: reached at 90k, not by 300k, not by 250k -> median(90k, 300k, 250k) = 250k
    assert ratio_lower_bound([90_000.0, None, None], [300_000, 300_000, 250_000],
                             [50_000.0]) == 5.0
    assert ratio_lower_bound([None], [1.0], [None]) is None  # the method has no median
    assert Speedup(5.75, True).cell() == "> 5.75×" and Speedup(1.5, False).cell() == "1.50×"


def _line(label: str, *curves: list[float], interval: float = 1000) -> LineStats:
    runs = [RunData({"method": "x", "seed": str(i), "steps": "3000"},
                    ([1000 * k for k in range(len(c))], c), ([], [])) for i, c in enumerate(curves)]
    return LineStats("cartpole", label, runs, 500.0, interval)


def test_speedup_is_the_ratio_of_sustained_medians_or_a_bound():
    base = _line("base", [0, 500, 500, 500, 500], [0, 0, 500, 500, 500], [0, 0, 0, 500, 500, 500])
    fast = _line("fast", [500, 500, 500, 0], [0, 500, 500, 500], [500, 500, 500])
    assert base.sustained == [1000.0, 2000.0, 3000.0] and fast.sustained == [0.0, 1000.0, 0.0]
    assert speedup(base, fast) is None  # the fast line's median is 0 steps: no ratio
    slow = _line("slow", [0, 0, 500, 500, 500], [0, 0, 0, 0, 500, 500, 500], [0, 0, 0, 0, 0])
    assert speedup(base, slow) == Speedup(2000.0 / 4000.0, False)
    never = _line("never", [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 500, 500])  # 500 only twice
    assert never.first == [None, None, 2000.0] and never.sustained == [None] * 3
    assert speedup(never, slow) == Speedup(3000.0 / 4000.0, True)  # never's last steps


# ------------------------------------------------------------------ figures from a store


def _log_sweep(uri: str, name: str = "tiny", first_seed: int = 0, curves: dict | None = None) -> None:
    from mlflow.entities import Metric, Param

    from tte.platform.track import store

    c = store.client(uri)
    exp = c.create_experiment(name)
    parent = c.create_run(exp, run_name="smoke-1", tags={
        "tte.role": "parent", "tte.experiment_dir": "/x",
        "tte.plot": json.dumps({"panels": ["env", "expert"], "lines": ["method"],
                                "labels": {"ours/mpc_mismatched": "Ours_M"}, "threshold": 500,
                                "method_labels": {"ours": "Ours", "td3": "TD3"}})})
    c.log_batch(parent.info.run_id, params=[Param("scale", "smoke")])
    curves = curves or {  # (method, expert): per seed eval values at 1000, 2000, 3000
        ("ours", "mpc"): [[100, 500, 500], [200, 400, 500], [300, 500, 500]],
        ("ours", "mpc_mismatched"): [[50, 300, 500], [60, 500, 500], [70, 200, 300]],
        ("td3", "none"): [[0, 100, 500], [10, 50, 200], [20, 60, 300]],
    }
    for (method, expert), seeds in curves.items():
        for seed, values in enumerate(seeds, start=first_seed):
            run = c.create_run(exp, run_name=f"{method}-{expert}-s{seed}",
                               tags={"mlflow.parentRunId": parent.info.run_id})
            params = {"method": method, "expert": expert, "env": "cartpole", "seed": str(seed),
                      "beta_schedule": "default", "steps": "3000", "scale": "smoke"}
            metrics = [Metric("tte/eval_return_mean", float(v), 0, 1000 * (i + 1))
                       for i, v in enumerate(values)]
            metrics += [Metric("tte/train_return_mean", float(v) + 1, 0, 1000 * (i + 1))
                        for i, v in enumerate(values)]
            unfinished = method == "td3" and seed == 2  # stopped 500 steps short of its 3000
            for i in range(len(values)):  # wall time: 1000 s per 1000 steps, seed 2 twice as slow
                done = 1000.0 * (i + 1) - (500 if unfinished and i == len(values) - 1 else 0)
                metrics += [Metric("tte/real_env_steps", done, 0, 1000 * (i + 1)),
                            Metric("time_total_s", 1000.0 * (i + 1) * (2 if seed == 2 else 1), 0,
                                   1000 * (i + 1))]
            c.log_batch(run.info.run_id, metrics=metrics,
                        params=[Param(k, v) for k, v in params.items()])


def test_plot_and_summary_from_a_tiny_store(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_sweep(uri)
    experts = tmp_path / "experts.json"
    experts.write_text(json.dumps({"results": {"mpc": {"cartpole": {"mean": 498.5}},
                                               "mpc_mismatched": {"cartpole": {"mean": 120.0}}}}))
    out = tmp_path / "out"
    paths = plot_sweep("tiny", out_dir=out, tracking_uri=uri, experts_json=experts)
    names = sorted(p.name for p in paths)
    assert names == ["curves.csv", "eval_return.png", "summary.md", "train_eval.png"]
    for p in paths:
        assert p.stat().st_size > 1000
    with (out / "curves.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 9 * 2 * 3  # 9 trials x (eval, train) x 3 points
    ours_m_s2 = [(r["step"], r["value"]) for r in rows if r["expert"] == "mpc_mismatched"
                 and r["seed"] == "2" and r["curve"] == "eval"]
    assert ours_m_s2 == [("1000", "70"), ("2000", "200"), ("3000", "300")]
    assert (out / "eval_return.png").read_bytes()[:4] == b"\x89PNG"
    md = (out / "summary.md").read_text()
    # Ours (mpc): finals 500, 500, 500 (3 seeds: the range, no interval); 500 reached at
    # 2000, 3000, 2000, but a crossing at one of the last two evaluations is not sustained
    assert ("| Ours (mpc) | 3 | 500.0 (range 500.0 to 500.0) | 500.0 (range 500.0 to 500.0) | "
            "not reached (0/3) | 2,000 (range 2,000–3,000; 3/3) |") in md
    # Ours_M: finals 500, 500, 300; first crossings at 3000, 2000, never -> median 3000
    assert ("| Ours_M | 3 | 433.3 (range 300.0 to 500.0) | 500.0 (range 300.0 to 500.0) | "
            "not reached (0/3) | 3,000 (range 2,000–3,000; 2/3) |") in md
    # TD3: reached only by seed 0 -> not reached; seed 2 stopped short of its budget
    assert "| TD3 | 3 | 333.3 (range 200.0 to 500.0) | 300.0 (range 200.0 to 500.0) | " \
        "not reached (0/3); 1 unfinished | not reached (1/3) |" in md
    # P(Ours final > TD3 final): 3 x 3 pairs, 500 beats 500 / 200 / 300 -> (0.5 + 1 + 1) / 3
    assert "| – | 0.83 (no interval) | – | – |" in md
    # steps run 3000; wall time median 3000 s = 0.83 h, steps/s median of (1, 1, 0.5) = 1.0
    assert "| 3,000 | 0.83 (1.0) |" in md
    assert md.split("Unfinished:")[0].count("unfinished") == 1  # only TD3 seed 2
    assert "498.5 (mpc)" in md and "120.0 (mpc_mismatched)" in md
    # Ours (mpc) AUC per seed: ((v1+v2)/2 + (v2+v3)/2) * 1000 / 2000 / 500 = 0.8, 0.75, 0.9
    assert "| 0.800 |" in md  # their median


def test_a_method_that_needs_the_expert_at_deployment_is_flagged_in_tables_and_legends(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_sweep(uri, curves={("residual", "mpc"): [[100, 200, 300]] * 3,
                            ("td3", "none"): [[0, 100, 200]] * 3})
    out = tmp_path / "out"
    plot_sweep("tiny", out_dir=out, tracking_uri=uri)
    md = (out / "summary.md").read_text()
    assert "| residual (uses expert at deployment) | 3 |" in md  # the parent names no label
    assert "| TD3 | 3 |" in md and 'except on lines flagged "uses expert at deployment"' in md


def test_load_sweep_of_one_tune_experiment(tmp_path):
    """What `tte sweep` archives at its end: the run it ran, not a newer one beside it."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_sweep(uri)
    assert len(load_sweep("tiny", tracking_uri=uri, experiment_dir="/x").runs) == 9
    with pytest.raises(PlotError, match="no tracked runs"):
        load_sweep("tiny", tracking_uri=uri, experiment_dir="/elsewhere")


def test_plot_at_another_threshold(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_sweep(uri)
    plot_sweep("tiny", out_dir=tmp_path / "t", tracking_uri=uri, threshold=300)
    md = (tmp_path / "t" / "summary.md").read_text()
    # TD3 reaches 300 at 3000 (seeds 0 and 2), never on seed 1 -> median 3000 over (3000, ∞, 3000)
    assert "not reached (0/3); 1 unfinished | 3,000 (range 3,000–3,000; 2/3) |" in md
    assert "steps to 300, sustained" in md


def test_plot_finished_only_leaves_out_unfinished_trials(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_sweep(uri)
    plot_sweep("tiny", out_dir=tmp_path / "f", tracking_uri=uri, finished_only=True)
    md = (tmp_path / "f" / "summary.md").read_text()
    # TD3 seed 2 (stopped 500 steps short) is left out: seeds 0, 1 with finals 500, 200
    assert "| TD3 | 2 | 350.0 (range 200.0 to 500.0) |" in md and "unfinished |" not in md


def test_plot_without_experts_json_notes_it(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_sweep(uri)
    plot_sweep("tiny", out_dir=tmp_path / "o", tracking_uri=uri,
                     experts_json=tmp_path / "missing.json")
    assert "experts.json not found" in (tmp_path / "o" / "summary.md").read_text()
    with pytest.raises(PlotError, match="no tracked runs of sweep 'other'"):
        plot_sweep("other", tracking_uri=uri)


def _run(method: str, beta: str, seed: int, steps: str = "3000", expert: str = "mpc"):
    params = {"method": method, "expert": expert, "env": "cartpole", "seed": str(seed),
              "beta_schedule": beta, "steps": steps}
    return RunData(params, ([1000.0], [float(seed)]), ([1000.0], [0.0]))


def test_line_labels_name_the_trial_whatever_the_lines_are_drawn_by():
    labels, method_labels = {"ours/mpc_mismatched": "Ours_M"}, {"ours": "Ours", "td3": "TD3"}
    ours_m, ours = _run("ours", "default", 0, expert="mpc_mismatched"), _run("ours", "default", 0)
    td3 = _run("td3", "default", 0, expert="none")
    for keys in (["method"], ["method", "expert"], ["method", "expert", "beta_schedule"]):
        assert line_label(ours_m, keys, labels, method_labels) == "Ours_M"
        assert line_label(td3, keys, labels, method_labels) == "TD3"
    assert line_label(ours, ["method"], labels, method_labels) == "Ours"
    assert line_label(ours, ["method", "expert"], labels, method_labels) == "Ours (mpc)"
    assert line_label(ours_m, ["beta_schedule"], {}, method_labels) == "Ours"
    ours.params["sample_chunk"] = "8"  # a bare number says which setting it is
    assert line_label(ours, ["method", "sample_chunk"], {}, method_labels) == "Ours (sample_chunk=8)"
    ibrl = RunData(params={"method": "ibrl", "expert": "mpc", "degrade_sigma": "0.5"},
                   eval=([], []), train=([], []))
    assert line_label(ibrl, ["method", "degrade_sigma"], {}, {"ibrl": "IBRL"}) == "IBRL (σ=0.5)"


def test_include_trials_adds_the_matching_cell_with_its_schedule_written_out():
    beta = SweepData("beta", "p", "run-b", "paper", [
        _run("ours", "linear", 0), _run("ours", "paper", 1), _run("ours", "default", 4)])
    other = SweepData("cartpole", "q", "run-c", "paper", [
        _run("ours", "default", 0),            # Ours runs the paper schedule: added
        _run("ours", "default", 1),            # paper seed 1 is already there: not twice
        _run("ours", "default", 2, steps="500"),  # another budget: not comparable
        _run("ours", "default", 3, expert="mpc_mismatched"),  # another cell
        _run("td3", "default", 0, expert="none"),  # another method
        _run("ours_o", "default", 0),          # another method (constant β)
    ])
    assert len(include_trials(beta, other)) == 1
    assert [(r.get("beta_schedule"), r.get("seed")) for r in beta.runs] == [
        ("linear", "0"), ("paper", "1"), ("paper", "4"), ("paper", "0")]  # defaults written out
    for r in other.runs:
        r.params["eval_episodes"] = "20"  # another evaluation: not the same setting
    assert not include_trials(SweepData("b", "p", "r", "paper", [_run("ours", "linear", 0)]),
                              other)
    assert other.runs[0].get("beta_schedule") == "default"  # the other sweep is not changed
    assert ran_beta_schedule(_run("ours_o", "default", 0)) == "constant"
    assert ran_beta_schedule(_run("td3", "default", 0)) == "none"


def test_plot_includes_another_sweeps_trials(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_sweep(uri, "tiny")
    _log_sweep(uri, "other", first_seed=3)  # the same cells, seeds 3-5
    _log_sweep(uri, "again")  # the same cells and seeds: nothing new
    plot_sweep("tiny", out_dir=tmp_path / "i", tracking_uri=uri, include=["other", "again"])
    md = (tmp_path / "i" / "summary.md").read_text()
    assert "9 trial(s) from sweep 'other' included (9 from its run smoke-1)" in md
    assert "0 trial(s) from sweep 'again' included\n" in md
    assert "| Ours (mpc) | 6 |" in md
    # a fresh clone: the other sweep's finished trials come from its archive
    plot_sweep("tiny", out_dir=tmp_path / "f", tracking_uri=f"sqlite:///{tmp_path / 'no.db'}",
               include=["other"])
    md = (tmp_path / "f" / "summary.md").read_text()
    assert "9 trial(s) from sweep 'other' included (9 from its archive)" in md
    # a sweep with nothing tracked at this scale: a note, and the plots are still drawn
    plot_sweep("tiny", out_dir=tmp_path / "m", tracking_uri=uri, include=["missing"])
    assert "--include missing: no tracked or archived trial of it at scale 'smoke'" in \
        (tmp_path / "m" / "summary.md").read_text()


def test_beta_schedules_figure_only_for_a_sweep_that_compares_them(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    runs = [_run("ours", "linear", 0), _run("ours", "default", 0), _run("td3", "default", 0)]
    data = SweepData("beta", "p", "run-b", "smoke", runs, lines=["beta_schedule"])
    notes: list[str] = []
    path = plot_beta_schedules(data, tmp_path, notes)
    assert path == tmp_path / "beta_schedules.png" and path.read_bytes()[:4] == b"\x89PNG"
    assert notes == []  # the beta sweep's own parameters were found
    data.name = "not-a-sweep"
    assert plot_beta_schedules(data, tmp_path, notes) is not None
    assert "no built-in sweep 'not-a-sweep'" in notes[0]
    one = SweepData("x", "p", "r", "smoke", runs[:1], lines=["beta_schedule"])
    assert plot_beta_schedules(one, tmp_path, notes) is None  # one schedule: nothing
    by_method = SweepData("x", "p", "r", "smoke", runs, lines=["method"])
    assert plot_beta_schedules(by_method, tmp_path, notes) is None


def test_only_the_paper_scale_writes_the_reported_results():
    """A smoke run's plots go beside the committed ones, never over them."""
    assert results_dir("cartpole", "paper") == RESULTS_DIR / "cartpole"
    assert results_dir("cartpole", None) == RESULTS_DIR / "cartpole"
    assert results_dir("cartpole", "smoke") == RESULTS_DIR / "cartpole" / "smoke"
    ignored = (REPO_ROOT / ".gitignore").read_text().split()
    assert "/results/*/smoke/" in ignored and "/results/*/trials/smoke/" in ignored


def test_the_summary_says_when_beta_ran_over_another_horizon_than_the_budget():
    from tte.platform.report.tables import horizon_notes

    cut = RunData({"steps": "300000", "beta_horizon": "1000000"}, ([], []), ([], []))
    same = RunData({"steps": "1000", "beta_horizon": "1000"}, ([], []), ([], []))
    (note,) = horizon_notes([cut, same, cut])
    assert "300,000 steps" in note and "1,000,000" in note and "first 50,000 steps" in note
    assert horizon_notes([same]) == []


def _trial(method: str, seed: int, **params: str) -> RunData:
    return RunData({"method": method, "env": "cartpole", "expert": "mpc", "seed": str(seed),
                    "steps": "1000", "beta_schedule": "default", **params}, ([], []), ([], []))


NEW = {"actor_critic": "skip", "beta_horizon": "1000", "beta_floor": "0.05",
       "terminal_subskips": "True", "sample_chunk": "1"}


def test_trials_of_other_learner_options_or_overrides_never_share_a_median():
    from tte.platform.report.group import lines_of

    old = [_trial("ours", s) for s in range(2)]  # archived before the options were recorded
    new = [_trial("ours", s, **NEW) for s in range(3)]
    separate = [_trial("ours", s, **(NEW | {"actor_critic": "separate"})) for s in range(2)]
    lines = lines_of(old + new + separate, ["method"], {}, {"ours": "Ours"})
    assert {k: len(v) for k, v in lines.items()} == {
        "Ours [earlier learner]": 2, "Ours [actor_critic=skip]": 3,
        "Ours [actor_critic=separate]": 2}
    assert list(lines_of(new, ["method"], {}, {"ours": "Ours"})) == ["Ours"]  # one setting
    assert list(lines_of(old + new, ["method"], {}, {"ours": "Ours"})) == [
        "Ours", "Ours [earlier learner]"]  # the current learner's line first
    # a method whose trials all ran the earlier learner says so beside the current learner's
    labels = {"ours": "Ours", "ours_o": "Ours_O"}
    ours_o = [_trial("ours_o", s) for s in range(2)]
    assert list(lines_of(new + ours_o, ["method"], {}, labels)) == ["Ours", "Ours_O [earlier learner]"]
    assert list(lines_of(old + ours_o, ["method"], {}, labels)) == ["Ours", "Ours_O"]  # all earlier
    # an overridden learner setting splits a line too; the trials without it are "default"
    penalised = [_trial("ours", s, **NEW, **{"override.actor_preact_penalty": "0.001"}) for s in range(2)]
    assert {k: len(v) for k, v in lines_of(new + penalised, ["method"], {}, labels).items()} == {
        "Ours [actor_preact_penalty=default]": 3, "Ours [actor_preact_penalty=0.001]": 2}
    assert list(lines_of(penalised, ["method"], {}, labels)) == ["Ours"]  # one setting


def test_the_ablation_includes_the_other_sweeps_trials_that_differ_only_in_its_line_key():
    from tte.platform.report.group import include_trials

    ablation = SweepData("ablation", "p", "r", "paper", lines=["method", "actor_critic"], runs=[
        _trial("ours", s, **(NEW | {"actor_critic": "separate"}), **{"override.actor_critic": "separate"})
        for s in range(2)])
    cartpole = SweepData("cartpole", "p", "r", "paper", runs=[
        *(_trial("ours", s, **NEW) for s in range(3)), _trial("td3", 0, **NEW),
        _trial("ours", 0, **(NEW | {"beta_horizon": "5000"}))])  # another setting: not added
    assert len(include_trials(ablation, cartpole)) == 3
    assert sorted(r.get("actor_critic") for r in ablation.runs) == ["separate"] * 2 + ["skip"] * 3
