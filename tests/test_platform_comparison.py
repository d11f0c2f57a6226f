"""The sweep's parent run as the comparison: per-line median, min and max evaluation return
on the real-step axis, updated as trials report, kept across a resume; the experiment's
description and view; the figures as the parent's artifacts."""

from __future__ import annotations

import json
import math

import pytest

from tte.platform.track import aggregate
from tte.platform.track.callback import MLflowTrackingCallback
from tte.platform.track.store import client

PLOT = {"lines": ["method"], "labels": {"ours/mpc_mismatched": "Ours_M"},
        "method_labels": {"ours": "Ours", "td3": "TD3"}}
TAGS = {"tte.plot": json.dumps(PLOT)}


class _Trial:
    def __init__(self, tid, params):
        self.trial_id = tid
        self.config = {"tte": {"params": params, "services": []}}
        self.status = "RUNNING"

    def __str__(self):
        return f"trial-{self.trial_id}"


def _params(method: str, seed: int, expert: str = "mpc") -> dict[str, str]:
    return {"method": method, "expert": expert, "seed": str(seed), "eval_interval": "1000"}


def _result(steps: int, value: float) -> dict:
    return {"tte": {"real_env_steps": steps, "eval_return_mean": value, "eval_at_steps": steps}}


def test_metric_keys_are_names_mlflow_accepts():
    assert aggregate.metric_key("median", "Ours") == "eval_return_median/Ours"
    assert aggregate.metric_key("min", "Ours (mpc) [options not recorded]") == \
        "eval_return_seed_min/Ours mpc options not recorded"
    assert aggregate.metric_key("max", "a/b") == "eval_return_seed_max/a b"


def test_the_aggregate_is_per_line_on_the_evaluation_grid():
    agg = aggregate.MethodAggregate(PLOT)
    assert agg.add("a", _params("ours", 0), [(1000, 10.0)]) == [
        ("eval_return_median/Ours", 10.0, 1000), ("eval_return_seed_min/Ours", 10.0, 1000),
        ("eval_return_seed_max/Ours", 10.0, 1000)]
    # a second seed evaluated a step late (1003) joins the same grid point: updated values
    out = dict(((k, s), v) for k, v, s in agg.add("b", _params("ours", 1), [(1003, 30.0)]))
    assert out == {("eval_return_median/Ours", 1000): 20.0,
                   ("eval_return_seed_min/Ours", 1000): 10.0,
                   ("eval_return_seed_max/Ours", 1000): 30.0}
    # the mismatched expert's Ours is its own line, as in the figures
    assert agg.add("c", _params("ours", 0, "mpc_mismatched"), [(1000, 5.0)])[0][0] == \
        "eval_return_median/Ours_M"
    assert agg.add("d", _params("td3", 0, "none"), []) == []


def test_the_parent_run_carries_the_comparison_and_keeps_it_across_a_resume(tmp_path):
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    first = MLflowTrackingCallback("cmp", "/exp/cmp-1", parent_tags=TAGS, tracking_uri=store)
    first.setup()
    trials = [_Trial(f"t{s}", _params("ours", s)) for s in range(2)] + [_Trial("t9", _params("td3", 0, "none"))]
    for i, (trial, value) in enumerate(zip(trials, (100.0, 300.0, 50.0), strict=True)):
        first.on_trial_start(0, trials, trial)
        first.on_trial_result(i, trials, trial, _result(1000, value))
    c = client(store)
    parent = first.parent_run_id
    history = [(m.step, m.value) for m in c.get_metric_history(parent, "eval_return_median/Ours")]
    assert history == [(1000, 100.0), (1000, 200.0)]  # updated as the second seed reported
    assert c.get_run(parent).data.metrics["eval_return_seed_max/Ours"] == 300.0
    assert c.get_run(parent).data.metrics["eval_return_median/TD3"] == 50.0
    # a resumed driver knows the trials' evaluations so far: seed 0's next point is pooled
    # with seed 1's, not alone
    second = MLflowTrackingCallback("cmp", "/exp/cmp-1", parent_tags=TAGS, tracking_uri=store)
    second.setup()
    second.on_trial_result(3, trials, trials[1], _result(2000, 500.0))
    second.on_trial_result(4, trials, trials[0], _result(2000, 100.0))
    assert c.get_run(parent).data.metrics["eval_return_median/Ours"] == 300.0
    exp = c.get_experiment(first.experiment_id)
    assert "eval_return_median/<method>" in exp.tags["mlflow.note.content"]
    assert "Group by" in exp.tags["mlflow.note.content"]
    assert exp.tags["mlflow.experimentKind"] == "custom_model_development"
    assert exp.artifact_location.endswith("/mlartifacts/cmp")


def test_tte_plot_attaches_the_figures_and_summary_to_the_parent_run(tmp_path, monkeypatch):
    from tte.platform.report.plot import plot_sweep

    monkeypatch.setenv("TTE_RUNS_DIR", str(tmp_path / "runs"))
    monkeypatch.setenv("TTE_ARCHIVE_DIR", str(tmp_path / "archive"))
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tags = {"tte.plot": json.dumps({**PLOT, "panels": ["env"], "threshold": 100})}
    cb = MLflowTrackingCallback("art", "/exp/art-1", parent_tags=tags, tracking_uri=store,
                                parent_params={"scale": "smoke"})
    cb.setup()
    trial = _Trial("t0", {**_params("ours", 0), "env": "cartpole", "steps": "2000"})
    cb.on_trial_start(0, [trial], trial)
    for i, steps in enumerate((1000, 2000)):
        cb.on_trial_result(i, [trial], trial, _result(steps, steps / 10))
    plot_sweep("art", out_dir=tmp_path / "out", tracking_uri=store,
               experts_json=tmp_path / "none.json")
    names = sorted(a.path for a in client(store).list_artifacts(cb.parent_run_id, "report"))
    assert names == ["report/curves.csv", "report/eval_return.png", "report/summary.md",
                     "report/train_eval.png"]


@pytest.mark.parametrize("label", ["Ours", "TD3"])
def test_min_and_max_bound_the_median(label):
    agg = aggregate.MethodAggregate(PLOT)
    method = "ours" if label == "Ours" else "td3"
    for seed, value in enumerate((3.0, -1.0, 7.0, math.pi)):
        got = dict((k.split("/")[0], v) for k, v, _ in agg.add(str(seed), _params(method, seed), [(0, value)]))
    assert got["eval_return_seed_min"] <= got["eval_return_median"] <= got["eval_return_seed_max"]
    assert (got["eval_return_seed_min"], got["eval_return_seed_max"]) == (-1.0, 7.0)
