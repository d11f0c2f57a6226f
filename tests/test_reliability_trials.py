"""A faulty trial in a sweep: one line naming the fault, ERROR in Tune, FAILED in MLflow
(with the line as ``tte.error``), never archived, not retried in the same run (a retry from
the checkpoint would repeat it), and run again by a later ``--resume``."""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest
from ray import cloudpickle

import tte.sweeps as sweeps
from tte.platform.report import archive
from tte.platform.report.data import RunData, SweepData
from tte.platform.run.runner import SweepInterrupted
from tte.platform.run.trainables import FAULT_FILE
from tte.platform.run.tune_compat import TUNE_CONTROLLER_LOGGER
from tte.platform.track import read
from tte.platform.track.store import client

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # trials unpickle this module's env


class NaNPendulum(gym.Wrapper):
    """Pendulum-v1 whose observation is NaN at every ``every``-th step of its life."""

    def __init__(self, every: int) -> None:
        super().__init__(gym.make("Pendulum-v1"))
        self.every, self.steps = every, 0

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.steps += 1
        return (np.full_like(obs, np.nan) if self.steps % self.every == 0 else obs), r, term, \
            trunc, info


@dataclass(frozen=True)
class NaNPendulumFactory:
    """Builds :class:`NaNPendulum`; writes the building process's id to ``log``."""

    every: int
    log: str
    name: str = "nan-pendulum"

    def __call__(self, env_config=None) -> gym.Env:
        with open(self.log, "a") as f:
            f.write(f"{os.getpid()}\n")
        return NaNPendulum(self.every)


def _pids(path) -> set[str]:
    """The trial processes that built the env (the driver builds it too, to check it)."""
    return set(path.read_text().split()) - {str(os.getpid())}


def test_a_faulty_trial_fails_everywhere_is_not_retried_and_resumes_later(
        tmp_path, ray_local, monkeypatch, capfd, caplog):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("TTE_RUNS_DIR", str(tmp_path / "runs"))
    log = tmp_path / "builds.txt"
    spec = sweeps.custom("faulty", env=NaNPendulumFactory(every=300, log=str(log)),
                         methods=["td3"], seeds=1, steps=1000, steps_per_iteration=250,
                         eval_interval=1000, eval_episodes=1, checkpoint_every=1, max_failures=2)
    with pytest.raises(SweepInterrupted) as stopped:
        sweeps.run(spec, dashboard=False, tracking_uri=uri)
    def line(step: int) -> str:
        return (f"env Pendulum-v1 returned a non-finite observation [nan nan nan] at real env "
                f"step {step} (step 100 of its episode); set drop_nonfinite_episodes=true to "
                "drop such episodes instead")

    err = capfd.readouterr().err
    assert f"[tte] trial td3-nan-pendulum-s0 failed: {line(300)}\n" in err
    assert len(_pids(log)) == 1  # the two retries failed at once, building nothing
    failures = [r for r in caplog.records if r.name == TUNE_CONTROLLER_LOGGER
                and r.getMessage().startswith("Trial task failed")]
    assert len(failures) == 3  # Tune logs each as the fault's one line, no traceback
    assert all(r.getMessage().endswith(line(300)) and not r.exc_info for r in failures)

    from ray.tune import ExperimentAnalysis

    (trial,) = ExperimentAnalysis(str(stopped.value.exp_dir)).trials
    assert trial.status == "ERROR" and trial.run_metadata.num_failures == 3
    (run,) = read.child_runs(read.parent_runs("faulty", uri)[0].info.run_id,
                             read.parent_runs("faulty", uri)[0].info.experiment_id, uri)
    assert run.info.status == "FAILED" and run.data.tags["tte.error"] == line(300)
    history = client(uri).get_metric_history(run.info.run_id, "tte/real_env_steps")
    assert [m.step for m in history] == [250]  # the checkpointed point, once
    assert not list(archive.trials_dir("faulty", "custom").glob("*.json"))  # never archived
    assert list(stopped.value.exp_dir.glob(f"*/{FAULT_FILE}"))

    # a resume (after a fix, say) runs it again from its checkpoint at 250: its new env's
    # 300th step is real step 550
    with pytest.raises(SweepInterrupted):
        sweeps.run(spec, resume=True, dashboard=False, tracking_uri=uri)
    assert len(_pids(log)) == 2
    assert f"failed: {line(550)}\n" in capfd.readouterr().err


def test_a_failed_run_is_never_archived_even_at_its_budget(tmp_path):
    def run(status: str) -> RunData:
        return RunData({"sweep": "x", "method": "td3", "steps": "100", "seed": status},
                       ([100], [1.0]), ([100], [1.0]), steps_done=100.0, name=f"td3-{status}",
                       status=status)

    data = SweepData("x", "p", "p", "smoke", [run("FAILED"), run("FINISHED"), run("RUNNING")])
    written = archive.save(data, root=tmp_path)
    assert sorted(p.name.split("-")[1] for p in written) == ["FINISHED", "RUNNING"]
    assert math.isnan(RunData({}, ([], []), ([], [])).steps_done)  # the untracked default
