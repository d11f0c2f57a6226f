"""MLflow tracking: result -> metrics maths, one parent + nested child per trial under Tune,
one log_batch per result, reuse of runs on resume, and the benchmark against Ray's stock
MLflowLoggerCallback."""

from __future__ import annotations

import importlib.util
import math
import os
import time
from pathlib import Path

import pytest

from tte.platform.track import read
from tte.platform.track.callback import MLflowTrackingCallback
from tte.platform.track.results import flatten, result_metrics
from tte.platform.track.store import client

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """One SQLite store for the module (creating one takes seconds)."""
    path = tmp_path_factory.mktemp("mlflow") / "mlflow.db"
    return f"sqlite:///{path}"


def test_flatten():
    assert flatten({"a": {"b": 1, "c": {"d": 2}}, "e": 3}) == {"a/b": 1, "a/c/d": 2, "e": 3}


def test_result_metrics_steps_on_real_env_steps():
    flat = {"tte/real_env_steps": 1200, "tte/eval_return_mean": 40.0, "tte/eval_at_steps": 1000,
            "tte/eval_return_min": 30.0, "tte/train_return_mean": math.nan,
            "tte/expert_fraction": 0.25, "tte/critic_loss": None, "training_iteration": 3,
            "env_runners/episode_return_mean": 7.0, "tte/flag": True}
    step, items, last = result_metrics(flat, last_eval_step=None)
    assert step == 1200 and last == 1000
    got = {k: (v, s) for k, v, s in items}
    assert got == {"tte/eval_return_mean": (40.0, 1000), "tte/eval_return_min": (30.0, 1000),
                   "tte/eval_at_steps": (1000.0, 1000), "tte/expert_fraction": (0.25, 1200),
                   "tte/real_env_steps": (1200.0, 1200), "training_iteration": (3.0, 1200)}
    # the same evaluation reported again is not logged again
    step, items, last = result_metrics({**flat, "tte/real_env_steps": 1400}, last_eval_step=1000)
    assert step == 1400 and last == 1000
    assert not [k for k, _, _ in items if k.startswith("tte/eval_")]
    # before the first evaluation (NaN) and without a step nothing goes wrong
    _, items, last = result_metrics({"tte/real_env_steps": 10, "tte/eval_at_steps": math.nan,
                                     "tte/eval_return_mean": math.nan}, None)
    assert last is None and [k for k, _, _ in items] == ["tte/real_env_steps"]
    assert result_metrics({"training_iteration": 1}, None) == (None, [], None)


def test_result_metrics_logs_every_evaluation_of_the_iteration():
    evals = [{"eval_return_mean": 9.0, "eval_return_min": 8.0, "eval_return_max": 10.0, "eval_at_steps": 0},
             {"eval_return_mean": 40.0, "eval_return_min": 30.0, "eval_return_max": 50.0, "eval_at_steps": 500}]
    flat = {"tte/real_env_steps": 500, "tte/eval_return_mean": 40.0, "tte/eval_return_min": 30.0,
            "tte/eval_return_max": 50.0, "tte/eval_at_steps": 500, "tte/evaluations": evals}
    _, items, last = result_metrics(flat, last_eval_step=None)
    means = sorted((s, v) for k, v, s in items if k == "tte/eval_return_mean")
    assert means == [(0, 9.0), (500, 40.0)] and last == 500  # step 0 too, none twice
    assert sorted(s for k, _, s in items if k == "tte/eval_at_steps") == [0, 500]


class _Trial:
    def __init__(self, tid, params, services=()):
        self.trial_id = tid
        self.config = {"tte": {"params": params, "services": list(services)}}
        self.status = "RUNNING"

    def __str__(self):
        return f"trial-{self.trial_id}"


def _result(steps, eval_at):
    return {"tte": {"real_env_steps": steps, "eval_return_mean": steps / 10,
                    "eval_at_steps": eval_at, "expert_fraction": 0.5, "beta": 1.0},
            "training_iteration": steps // 100}


def test_one_log_batch_per_result_and_services(store, monkeypatch):
    from mlflow.tracking import MlflowClient

    calls = {"log_batch": 0, "log_metric": 0}
    batches: dict[str, int] = {}
    orig_batch, orig_metric = MlflowClient.log_batch, MlflowClient.log_metric

    def batch(self, run_id, *a, **k):
        calls["log_batch"] += 1
        batches[run_id] = batches.get(run_id, 0) + 1
        return orig_batch(self, run_id, *a, **k)

    def metric(self, *a, **k):
        calls["log_metric"] += 1
        return orig_metric(self, *a, **k)

    cb = MLflowTrackingCallback("unit", "/exp/unit-1", tracking_uri=store,
                                service_metrics=lambda name: {f"service/{name}/calls": 7.0,
                                                              f"service/{name}/bad": math.nan},
                                service_every_s=0.0)
    cb.setup()
    trial = _Trial("t1", {"method": "ours", "seed": "0"}, services=["mpc"])
    cb.on_trial_start(0, [trial], trial)
    monkeypatch.setattr(MlflowClient, "log_batch", batch)
    monkeypatch.setattr(MlflowClient, "log_metric", metric)
    for i, (steps, eval_at) in enumerate([(100, math.nan), (200, 200), (300, 200)]):
        cb.on_trial_result(i, [trial], trial, _result(steps, eval_at))
    run_id = cb.child_run_id(trial)
    # one batch per result on the trial's run, one on the parent per new evaluation
    assert calls == {"log_batch": 4, "log_metric": 0}
    assert batches == {run_id: 3, cb.parent_run_id: 1}
    c = client(store)
    assert [(m.step, m.value) for m in c.get_metric_history(run_id, "tte/eval_return_mean")] \
        == [(200, 20.0)]
    assert [m.step for m in c.get_metric_history(run_id, "tte/beta")] == [100, 200, 300]
    assert [m.value for m in c.get_metric_history(run_id, "service/mpc/calls")] == [7.0] * 3
    assert c.get_metric_history(run_id, "service/mpc/bad") == []


def test_expert_hosting_names_how_a_trial_reaches_its_expert():
    from tte.platform.provenance import expert_hosting

    assert expert_hosting("mpc", ["mpc"]) == "service"
    assert expert_hosting("mpc", []) == "in_process"
    assert expert_hosting("mpc", ["mpc_mismatched"]) == "in_process"
    assert expert_hosting("none", []) is None and expert_hosting(None, ["mpc"]) is None


def test_each_trials_run_is_tagged_with_how_it_reaches_its_expert(store):
    from tte.platform import provenance

    cb = MLflowTrackingCallback("hosting", "/exp/hosting-1", tracking_uri=store)
    cb.setup()
    trials = [_Trial("a", {"method": "ours", "expert": "mpc"}, services=["mpc"]),
              _Trial("b", {"method": "ours", "expert": "mpc"}),
              _Trial("c", {"method": "td3", "expert": "none"})]
    c = client(store)
    tags = []
    for trial in trials:
        cb.on_trial_start(0, trials, trial)
        tags.append(c.get_run(cb.child_run_id(trial)).data.tags.get(provenance.TAG_HOSTING))
    assert tags == ["service", "in_process", None]


def test_resume_reuses_runs_and_never_relogs_params(store):
    trial = _Trial("t9", {"method": "td3", "seed": "1"})
    first = MLflowTrackingCallback("reuse", "/exp/reuse-1", tracking_uri=store)
    first.setup()
    first.on_trial_start(0, [trial], trial)
    first.on_trial_result(0, [trial], trial, _result(100, 100))
    first.mark_interrupted()
    # a resumed driver: a fresh callback (unpickled), and the trial's params "changed"
    second = MLflowTrackingCallback("reuse", "/exp/reuse-1", tracking_uri=store)
    second.setup()
    trial.config["tte"]["params"]["seed"] = "2"
    second.on_trial_start(0, [trial], trial)  # would raise if it re-logged seed=2
    second.on_trial_result(1, [trial], trial, _result(200, 100))  # same eval: not again
    second.on_trial_complete(1, [trial], trial)
    trial.status = "TERMINATED"
    second.on_experiment_end([trial])
    assert second.parent_run_id == first.parent_run_id
    assert second.child_run_id(trial) == first.child_run_id(trial)
    parents = read.parent_runs("reuse", store)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    (child,) = read.child_runs(parents[0].info.run_id, parents[0].info.experiment_id, store)
    assert child.data.params["seed"] == "1" and child.info.status == "FINISHED"
    c = client(store)
    assert [m.step for m in c.get_metric_history(child.info.run_id,
                                                 "tte/eval_return_mean")] == [100]
    # another experiment directory is another parent run
    other = MLflowTrackingCallback("reuse", "/exp/reuse-2", tracking_uri=store)
    other.setup()
    assert other.parent_run_id != first.parent_run_id
    assert [p.info.run_id for p in read.parent_runs("reuse", store)] \
        == [other.parent_run_id, first.parent_run_id]
    # resuming the older run makes it the newest: `tte plot` then draws the run in progress
    time.sleep(0.01)
    MLflowTrackingCallback("reuse", "/exp/reuse-1", tracking_uri=store).setup()
    assert [p.info.run_id for p in read.parent_runs("reuse", store)] \
        == [first.parent_run_id, other.parent_run_id]


def test_a_trial_restarted_from_scratch_logs_its_evaluations_again(store):
    """Its first attempt evaluated at 500 and was stopped before its first checkpoint: the
    second attempt's evaluation at 500 is logged, though the store's last one was at 500."""
    trial = _Trial("t3", {"method": "ours", "seed": "0"})
    first = MLflowTrackingCallback("scratch", "/exp/scratch", tracking_uri=store)
    first.setup()
    for steps, eval_at in ((250, None), (500, 500), (750, 500)):
        first.on_trial_result(0, [trial], trial, _result(steps, eval_at))
    first.mark_interrupted()
    second = MLflowTrackingCallback("scratch", "/exp/scratch", tracking_uri=store)
    second.setup()
    for steps, eval_at in ((250, None), (500, 500)):
        second.on_trial_result(0, [trial], trial, _result(steps, eval_at))
    history = client(store).get_metric_history(second.child_run_id(trial),
                                                        "tte/eval_return_mean")
    assert [m.step for m in history] == [500, 500]  # once per attempt
    assert read.metric_curve(second.child_run_id(trial), "tte/eval_return_mean", store) \
        == ([500], [50.0])


def test_a_run_in_progress_is_the_newest_parent(store, tmp_path):
    """A run whose Tune state is still being written comes before one started after it."""
    running, later = tmp_path / "paper-1", tmp_path / "smoke-2"
    for d in (running, later):
        d.mkdir()
        MLflowTrackingCallback("active", str(d), tracking_uri=store).setup()
        time.sleep(0.01)  # distinct start times (ms)
    assert read.parent_runs("active", store)[0].data.tags["tte.experiment_dir"] == str(later)
    state = running / "experiment_state-x.json"
    state.write_text("{}")
    soon = time.time() + 60
    os.utime(state, (soon, soon))
    assert read.parent_runs("active", store)[0].data.tags["tte.experiment_dir"] == str(running)


def test_a_failed_trials_error_is_read_before_tune_syncs_it_to_storage(tmp_path, ray_local):
    """``on_trial_error`` can run before Tune has synced the trial's error files to storage
    (``get_pickled_error`` then finds nothing): ``trial_error`` reads Tune's staging copy.
    The storage copies are removed in the callback to make that case certain."""
    from ray import tune

    from tte.algorithms.faults import one_line
    from tte.platform.track.callback import trial_error

    seen: dict = {}

    def fails(config):  # defined here: Ray ships it by value (workers cannot import tests)
        raise ValueError("the trial's own fault")

    class Probe(tune.Callback):
        def on_trial_error(self, iteration, trials, trial, **info):
            meta = trial.run_metadata
            for name in (meta.pickled_error_filename, meta.error_filename):
                (Path(trial.path) / name).unlink(missing_ok=True)
            seen["storage"] = trial.get_pickled_error() or trial.get_error()
            seen["error"] = trial_error(trial)

    tune.Tuner(fails, run_config=tune.RunConfig(name="fails", storage_path=str(tmp_path),
                                                 callbacks=[Probe()], verbose=0)).fit()
    assert seen["storage"] is None
    assert one_line(seen["error"]) == "ValueError: the trial's own fault"


@pytest.mark.slow
def test_tune_sweep_makes_parent_and_nested_children(tmp_path, ray_local, monkeypatch):
    """A 3-trial synthetic sweep through the real runner: 1 parent + 3 children, params, steps."""
    import tte.sweeps as sweeps
    from tte.platform.report import archive
    from tte.platform.run.trainables import SyntheticTrainable

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("TTE_RUNS_DIR", str(tmp_path / "runs"))
    spec = sweeps.custom("tracked", env="lunarlander-nowind", expert=["heuristic", "ppo"],
                         methods=["ours", "td3"], seeds=1, steps=1000, eval_interval=500,
                         steps_per_iteration=250, checkpoint_every=2)
    sweeps.run(spec, trainable=SyntheticTrainable, dashboard=False, tracking_uri=uri)
    parents = read.parent_runs("tracked", uri)
    assert len(parents) == 1
    parent = parents[0]
    assert parent.info.status == "FINISHED" and parent.data.params["trials"] == "3"
    children = read.child_runs(parent.info.run_id, parent.info.experiment_id, uri)
    assert len(children) == 3
    got = sorted((c.data.params["method"], c.data.params["expert"]) for c in children)
    assert got == [("ours", "heuristic"), ("ours", "ppo"), ("td3", "none")]
    for c in children:
        p = c.data.params
        assert (p["env"], p["seed"], p["steps"], p["scale"]) == ("lunarlander-nowind", "0",
                                                                 "1000", "custom")
        assert p["beta_schedule"] == "default"
        assert c.data.tags["mlflow.parentRunId"] == parent.info.run_id
        steps, values = read.metric_curve(c.info.run_id, "tte/real_env_steps", uri)
        assert steps == [250, 500, 750, 1000] and values == [250.0, 500.0, 750.0, 1000.0]
        eval_steps, _ = read.metric_curve(c.info.run_id, "tte/eval_return_mean", uri)
        assert eval_steps == [500, 1000]
    assert os.environ.get("RAY_AIR_NEW_OUTPUT") == "0"  # CLIReporter in use
    # each trial archived as it finished (run_sweep itself archives nothing at its end)
    records = sorted(p.name for p in archive.trials_dir("tracked", "custom").glob("*.json"))
    assert len(records) == 4 and "sweep.json" in records
    archived = archive.load("tracked", "custom")
    assert sorted(r.name for r in archived) == sorted(c.info.run_name for c in children)
    # each record says which code ran it, on which CPU, and when
    from tte.platform import provenance

    for r in archived:
        assert r.provenance["commit"] == provenance.commit() != "unknown"
        assert r.provenance["cpu"] == provenance.cpu() and r.provenance["started"].startswith("20")
        # ... and how it reached its expert: these experts are built inside the trial
        hosting = None if r.get("expert") == "none" else "in_process"
        assert r.provenance.get("expert_hosting") == hosting


@pytest.mark.slow
def test_benchmark_against_stock_callback(tmp_path):
    path = REPO / "benchmarks" / "bench_tracking.py"
    spec = importlib.util.spec_from_file_location("bench_tracking", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = bench.benchmark(n_results=3, n_trials=1, workdir=tmp_path, n_metrics=40,
                             n_params=30)
    # one batch on the trial's run per result, and one on the parent run for the one result
    # that carries a new evaluation (the per-method curves)
    assert out["tte"]["store_calls_per_result"] == pytest.approx((3 + 1) / 3)
    assert out["stock"]["store_calls_per_result"] >= 40  # one call per metric
    assert out["tte"]["eval_steps"] == [0]  # stepped on eval_at_steps (real env steps)
    assert out["stock"]["eval_steps"] == [1, 2, 3]  # stepped on iterations
    assert out["speedup"] > 1.0


def test_final_trajectory_drops_what_an_abandoned_attempt_logged():
    """Attempt 1 (from t = 1) logs steps 10..41 and is stopped; attempt 2 (from t = 5)
    resumes from its checkpoint at step 20 and logs 31, 40, 50 (near, not equal steps:
    evaluations may land a few steps late)."""
    first = [(1, 10, 1.0), (2, 20, 2.0), (3, 30, 3.0), (4, 41, 4.0)]
    second = [(5, 31, 30.0), (6, 40, 40.0), (7, 50, 50.0)]
    both = [(1, 0), (5, 20)]
    assert read.final_trajectory(second + first, both) == ([10, 20, 31, 40, 50],
                                                               [1.0, 2.0, 30.0, 40.0, 50.0])
    # without attempt info only exact re-reports are caught (attempt 1's 30 survives)
    assert read.final_trajectory(second + first)[0] == [10, 20, 30, 31, 40, 50]
    # a restart from scratch (restored at 0) replaces everything
    assert read.final_trajectory(first + second, [(1, 0), (5, 0)]) == ([31, 40, 50],
                                                                           [30.0, 40.0, 50.0])
    # a step reported twice keeps the later value; one attempt is returned as is
    assert read.final_trajectory([(1, 5, 1.0), (2, 5, 2.0)]) == ([5], [2.0])
    assert read.final_trajectory(first, [(1, 0)]) == ([10, 20, 30, 41], [1.0, 2.0, 3.0, 4.0])
