"""After a resume, a trial's MLflow history holds each real-step point once and in order:
the sweep logs a trial's results only up to its last checkpoint (all of them once it
finishes), so what an abandoned attempt reported after that checkpoint never reaches the
store.  Killed at a known step: a trial that crashes, and the sweep stopped by Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import tte.sweeps as sweeps
from tte.platform.run.trainables import SyntheticTrainable
from tte.platform.track import read
from tte.platform.track.callback import MLflowTrackingCallback
from tte.platform.track.store import client

REPO = Path(__file__).resolve().parents[1]


def _history(uri: str, run_id: str, key: str) -> list[int]:
    """The raw stored steps of ``key`` in the order MLflow returns them (by time)."""
    points = client(uri).get_metric_history(run_id, key)
    return [m.step for m in sorted(points, key=lambda m: (m.timestamp, m.step))]


def _only_child(uri: str, sweep: str):
    (parent,) = read.parent_runs(sweep, uri)
    (child,) = read.child_runs(parent.info.run_id, parent.info.experiment_id, uri)
    return child


class _Trial:
    def __init__(self, tid: str) -> None:
        self.trial_id, self.config = tid, {"tte": {"params": {"seed": "0"}}}

    def __str__(self) -> str:
        return f"trial-{self.trial_id}"


def _result(steps: int, restored_at: int) -> dict:
    return {"tte": {"real_env_steps": steps, "eval_return_mean": steps / 10.0,
                    "eval_at_steps": steps, "attempt": float(restored_at),
                    "restored_at_steps": restored_at}}


def test_results_reach_the_store_only_once_checkpointed(tmp_path):
    """The callback's hooks in Tune's order: results, a checkpoint, more results, a crash
    (a retry from the checkpoint reports them again), the end."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    cb = MLflowTrackingCallback("held", "/exp/held", tracking_uri=uri, checkpointed_only=True)
    cb.setup()
    trial = _Trial("t1")
    cb.on_trial_start(0, [trial], trial)
    run_id = cb.child_run_id(trial)
    for steps in (250, 500):
        cb.on_trial_result(0, [trial], trial, _result(steps, 0))
    assert _history(uri, run_id, "tte/real_env_steps") == []  # not yet checkpointed
    cb.on_checkpoint(0, [trial], trial, checkpoint=None)
    cb.on_trial_result(0, [trial], trial, _result(750, 0))
    cb.on_trial_recover(0, [trial], trial)  # crashed at ~800: retried from 500
    for steps in (750, 1000):
        cb.on_trial_result(0, [trial], trial, _result(steps, 500))
    cb.on_trial_complete(0, [trial], trial)
    assert _history(uri, run_id, "tte/real_env_steps") == [250, 500, 750, 1000]
    assert _history(uri, run_id, "tte/eval_return_mean") == [250, 500, 750, 1000]
    values = [m.value for m in client(uri).get_metric_history(run_id, "tte/restored_at_steps")]
    assert sorted(values) == [0, 0, 500, 500]  # 750 and 1000 are the second attempt's


@pytest.mark.slow
def test_a_trial_that_crashes_after_a_checkpoint_leaves_one_monotonic_history(
        tmp_path, ray_local, monkeypatch):
    """Checkpoints every 2 iterations of 250 steps; the trial crashes in iteration 4, after
    it reported 750: Tune retries it from its checkpoint at 500."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("TTE_RUNS_DIR", str(tmp_path / "runs"))
    marker = tmp_path / "crashed"
    spec = sweeps.custom("crash", env="lunarlander-nowind", methods=["td3"], seeds=1,
                         steps=1000, eval_interval=250, steps_per_iteration=250,
                         checkpoint_every=2, overrides={"synthetic_fail_at": 4,
                                                        "synthetic_fail_marker": str(marker)})
    sweeps.run(spec, trainable=SyntheticTrainable, dashboard=False, tracking_uri=uri)
    assert marker.read_text() == "750"  # it did crash after reporting 750
    child = _only_child(uri, "crash")
    assert child.info.status == "FINISHED"
    for key in ("tte/real_env_steps", "tte/eval_return_mean", "training_iteration"):
        assert _history(uri, child.info.run_id, key) == [250, 500, 750, 1000], key
    (_, first), (_, second) = read.attempts(child.info.run_id, uri)
    assert (first, second) == (0, 500)


def _last_step_seen(exp_root: Path) -> int:
    """The driver's last result of the sweep's one trial (its saved experiment state)."""
    from ray.tune import ExperimentAnalysis

    (exp_dir,) = [d for d in exp_root.iterdir() if d.is_dir()]
    (trial,) = ExperimentAnalysis(str(exp_dir)).trials
    return int(trial.last_result["tte"]["real_env_steps"])


@pytest.mark.slow
def test_a_sweep_stopped_by_ctrl_c_after_a_checkpoint_resumes_with_one_monotonic_history(
        tmp_path):
    """The issue's case: Ctrl-C at 1250-1750 real steps (the last checkpoint at 1000), then
    ``--resume`` from that checkpoint: MLflow holds 250, 500, ..., 2000, once and in order."""
    path = tmp_path / "stopped.yaml"
    path.write_text(textwrap.dedent("""\
        name: stopped
        grid: {method: [td3], env: [lunarlander-nowind]}
        seeds: 1
        scales:
          smoke:
            steps: 2000
            eval_interval: 500
            steps_per_iteration: 250
            checkpoint_every: 4
            overrides: {synthetic_sleep_s: 0.5}
        """))
    env = {**os.environ, "TTE_RUNS_DIR": str(tmp_path / "runs"),
           "MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path / 'runs' / 'mlflow.db'}"}
    cmd = [sys.executable, "-m", "tte.platform.cli", "sweep", str(path), "--dry-run",
           "--no-dashboard"]
    exp_root = tmp_path / "runs" / "ray_results" / "stopped-dry-run"
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:  # the checkpoint at 1000 (iteration 4), then 1.6 iterations of 0.5 s
        deadline = time.time() + 180
        while time.time() < deadline and not list(exp_root.glob("*/*/checkpoint_000000")):
            assert proc.poll() is None, proc.stdout.read()
            time.sleep(0.1)
        time.sleep(0.8)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, out
    assert 1250 <= _last_step_seen(exp_root) < 2000  # results after its checkpoint at 1000
    res = subprocess.run(cmd + ["--resume"], cwd=REPO, env=env, capture_output=True, text=True,
                         timeout=240)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    uri = env["MLFLOW_TRACKING_URI"]
    child = _only_child(uri, "stopped-dry-run")
    assert _history(uri, child.info.run_id, "tte/real_env_steps") == list(range(250, 2001, 250))
    assert _history(uri, child.info.run_id, "tte/eval_return_mean") == list(range(500, 2001, 500))
    (_, first), (_, second) = read.attempts(child.info.run_id, uri)
    assert (first, second) == (0, 1000)
