"""The Tune callback that logs a sweep to MLflow: one ``log_batch`` per result.

One parent run per sweep (found again by ``tte.experiment_dir``), one nested child run per
trial (``tte.trial_id``), params logged once when a run is created (MLflow params are
immutable), so a resumed sweep reuses its runs.  A trial's metrics are those of
:func:`tte.platform.track.results.result_metrics`, plus the expert services' stats
(``service/<name>/...``) when the trial uses one and a ``service_metrics`` function is given.

With ``checkpointed_only`` (what ``tte sweep`` uses) a trial's results are held back until
Tune has checkpointed them (or the trial finished): a trial restored from its checkpoint
re-reports the steps after it, and what the abandoned attempt reported there is dropped
unlogged, so the run's history holds each real-step point once and in order.  A failed
trial's run is marked FAILED with its one-line error as the tag ``tte.error``.

A seed pack's trial (``config["tte"]["members"]``) is tracked as its members, one child run
each (:mod:`tte.platform.track.members`): each with the single-seed trial's name and params
(plus ``seeds_per_trial``), its own dict of ``result["tte_pack"]`` as its metrics, its own
held results; a member that fails is marked FAILED with its error once its failing result
is logged, while the others go on.

Compared with Ray's ``MLflowLoggerCallback`` (every config key as a param, every result
key as its own ``log_metric`` call, steps on ``timesteps_total`` or iterations), see
``benchmarks/bench_tracking.py``.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ray.tune import Callback

from tte.algorithms.faults import one_line
from tte.platform import provenance
from tte.platform.track import aggregate, members
from tte.platform.track.results import finite, flatten, result_metrics
from tte.platform.track.store import (
    ATTEMPT_KEY,
    EVAL_STEP_KEY,
    PARENT_TAG,
    RESTORED_KEY,
    STEP_KEY,
    TAG_ACTIVE_SINCE,
    TAG_ERROR,
    TAG_EXPERIMENT_DIR,
    TAG_ROLE,
    TAG_TRIAL_ID,
    client,
    default_tracking_uri,
    quote,
)


def default_trial_params(config: Mapping[str, Any]) -> dict[str, str]:
    """Params of a trial made by :mod:`tte.platform.run.grid` (``config["tte"]["params"]``)."""
    params = (config.get("tte") or {}).get("params") if isinstance(config, Mapping) else None
    return dict(params or {})


def default_trial_services(config: Mapping[str, Any]) -> list[str]:
    """Names of the expert services a trial uses (``config["tte"]["services"]``)."""
    return list((config.get("tte") or {}).get("services") or []) if isinstance(config, Mapping) else []


def trial_error(trial: Any) -> BaseException | str | None:
    """The last error of a failed Tune ``Trial``: the exception Tune pickled, else the text
    it wrote, else None.

    Tune's ``Trial.handle_error`` writes both into the driver's staging copy of the trial
    directory (``trial.local_path``) before it calls ``on_trial_error``, and syncs that copy
    to storage (``trial.path``) later; ``get_pickled_error`` and ``get_error`` read storage
    only, so under load they can find nothing yet.  The staging copy is read first.
    """
    # checked against Ray 2.61: Trial.handle_error, pickled_error_file, error_file
    from ray import cloudpickle

    with contextlib.suppress(OSError, AttributeError):
        if (pickled := trial.pickled_error_file) and Path(pickled).is_file():
            return cloudpickle.loads(Path(pickled).read_bytes())
        if (text := trial.error_file) and Path(text).is_file():
            return Path(text).read_text()
    return trial.get_pickled_error() or trial.get_error()


class MLflowTrackingCallback(Callback):
    """Tune callback: parent run per sweep, nested child per trial, one ``log_batch`` per result.

    Args:
        experiment_name: MLflow experiment (the sweep name).
        experiment_dir: the Tune experiment directory; identifies the parent run on resume.
        run_name: the parent run's name.
        parent_params / parent_tags: logged on the parent when it is created.
        tracking_uri: default :func:`default_tracking_uri` (resolved in ``setup``).
        trial_params: ``config -> {param: str}`` for a child run.
        trial_services: ``config -> [service names]`` whose stats go into the child's batch.
        service_metrics: ``name -> {metric: float}`` of a service (the runner passes
            ``tte.platform.run.services.service_metrics``; None: no service stats).
        service_every_s: at most one stats query per trial and service in this many seconds.
        checkpointed_only: log a trial's results only once Tune checkpointed them (or the
            trial finished); results after the last checkpoint of an attempt that failed or
            was stopped are dropped (its restored attempt reports them again).
    """

    def __init__(self, experiment_name: str, experiment_dir: str, run_name: str | None = None,
                 parent_params: Mapping[str, Any] | None = None,
                 parent_tags: Mapping[str, str] | None = None, tracking_uri: str | None = None,
                 trial_params: Callable[[Mapping[str, Any]], dict[str, str]] = default_trial_params,
                 trial_services: Callable[[Mapping[str, Any]], list[str]] = default_trial_services,
                 service_metrics: Callable[[str], dict[str, float]] | None = None,
                 service_every_s: float = 30.0, checkpointed_only: bool = False) -> None:
        self.experiment_name = experiment_name
        self.experiment_dir = str(experiment_dir)
        self.run_name = run_name or Path(experiment_dir).name
        self.parent_params = {k: str(v) for k, v in (parent_params or {}).items()}
        self.parent_tags = {k: str(v) for k, v in (parent_tags or {}).items()}
        self.tracking_uri = tracking_uri
        self.trial_params = trial_params
        self.trial_services = trial_services
        self.service_metrics = service_metrics
        self.service_every_s = service_every_s
        self._client = None
        self.experiment_id: str | None = None
        self.parent_run_id: str | None = None
        self._runs: dict[str, str] = {}  # trial_id -> child run id
        self._last_eval: dict[str, int | None] = {}
        self._last_step: dict[str, float] = {}  # trial_id -> last real env steps logged
        self._service_at: dict[str, float] = {}
        self.checkpointed_only = checkpointed_only
        self._pending: dict[str, list[tuple[dict, dict]]] = {}  # trial id -> held results
        self._behind: dict[str, tuple[Any, float]] = {}  # trial id -> (attempt, store's step)
        self._ended: set[str] = set()  # pack members that failed while the pack went on
        self._errors: dict[str, str] = {}  # pack member -> its last reported error
        self._aggregate = aggregate.MethodAggregate.from_tags(self.parent_tags)
        self.batch_calls = 0

    def __getstate__(self) -> dict[str, Any]:  # Tune pickles callbacks into tuner.pkl
        state = self.__dict__.copy()
        state["_client"] = None
        state["_pending"] = {}  # a restored trial reports them again
        state["_behind"] = {}
        return state

    # ------------------------------------------------------------------ runs
    @property
    def mlflow(self):
        if self._client is None:
            self.tracking_uri = self.tracking_uri or default_tracking_uri()
            self._client = client(self.tracking_uri)
        return self._client

    def setup(self, **info: Any) -> None:
        c = self.mlflow
        exp = c.get_experiment_by_name(self.experiment_name)
        self.experiment_id = exp.experiment_id if exp else c.create_experiment(
            self.experiment_name, aggregate.artifact_location(self.tracking_uri, self.experiment_name))
        self.parent_run_id = self._find_parent() or self._create_parent()
        self.mlflow.set_tag(self.parent_run_id, TAG_ACTIVE_SINCE, str(int(time.time() * 1000)))
        self._aggregate = aggregate.start(c, self.tracking_uri, self.experiment_id, self.experiment_name,
                                          self.parent_run_id, self.parent_tags)

    def _find_parent(self) -> str | None:
        runs = self.mlflow.search_runs(
            [self.experiment_id], max_results=1,
            filter_string=f"tags.`{TAG_ROLE}` = 'parent' and "
                          f"tags.`{TAG_EXPERIMENT_DIR}` = '{quote(self.experiment_dir)}'")
        if not runs:
            return None
        run = runs[0]
        if run.info.status != "RUNNING":
            self.mlflow.update_run(run.info.run_id, status="RUNNING")
        return run.info.run_id

    def _create_parent(self) -> str:
        from mlflow.entities import Param, RunTag

        tags = {**self.parent_tags, TAG_ROLE: "parent", TAG_EXPERIMENT_DIR: self.experiment_dir}
        run = self.mlflow.create_run(self.experiment_id, run_name=self.run_name, tags=tags)
        self.mlflow.log_batch(run.info.run_id,
                              params=[Param(k, v) for k, v in self.parent_params.items()],
                              tags=[RunTag("mlflow.note.content", self.parent_tags.get(
                                  "description", ""))])
        return run.info.run_id

    def child_run_id(self, trial: Any) -> str:
        """The child run of ``trial`` (created with its params on first sight)."""
        tid = str(trial.trial_id)
        if tid in self._runs:
            return self._runs[tid]
        runs = self.mlflow.search_runs(
            [self.experiment_id], max_results=1,
            filter_string=f"tags.`{TAG_TRIAL_ID}` = '{quote(tid)}' and "
                          f"tags.`{PARENT_TAG}` = '{self.parent_run_id}'")
        if runs:  # resumed: reuse the run, params stay as first logged
            run_id = runs[0].info.run_id
            if runs[0].info.status != "RUNNING":
                self.mlflow.update_run(run_id, status="RUNNING")
            last = runs[0].data.metrics.get(EVAL_STEP_KEY)
            self._last_eval[tid] = int(last) if last is not None else None
            if (steps := runs[0].data.metrics.get(STEP_KEY)) is not None:
                self._last_step[tid] = steps
        else:
            from mlflow.entities import Param

            params = self.trial_params(trial.config)
            tags = {PARENT_TAG: self.parent_run_id, TAG_TRIAL_ID: tid, TAG_ROLE: "trial",
                    "tte.trial_name": str(trial), **provenance.tags()}
            hosting = provenance.expert_hosting(params.get("expert"), self.trial_services(trial.config))
            if hosting:
                tags[provenance.TAG_HOSTING] = hosting
            run = self.mlflow.create_run(self.experiment_id, run_name=str(trial), tags=tags)
            run_id = run.info.run_id
            if params:
                self.mlflow.log_batch(run_id, params=[Param(k, str(v)) for k, v in params.items()])
            self._last_eval[tid] = None
        self._runs[tid] = run_id
        return run_id

    # ------------------------------------------------------------------ Tune hooks
    def _tracked(self, trial: Any) -> list[Any]:
        """What is tracked of ``trial``: itself, or a pack's members whose run goes on."""
        ended = getattr(self, "_ended", set())
        return [t for t in members.tracked_trials(trial) if str(t.trial_id) not in ended]

    def on_trial_start(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        for tracked in self._tracked(trial):
            self.child_run_id(tracked)

    def on_trial_result(self, iteration: int, trials: list, trial: Any, result: dict,
                        **info: Any) -> None:
        for tracked in self._tracked(trial):
            mine = members.member_result(result, tracked)
            if mine is None:
                continue
            flat = flatten(mine)
            if (error := members.failed(flat)) is not None:  # for on_trial_error if unlogged
                self._errors = {**getattr(self, "_errors", {}), str(tracked.trial_id): error}
            if getattr(self, "checkpointed_only", False):
                self._held(tracked).append((flat, self._services(tracked)))
            else:
                self._log(tracked, flat, self._services(tracked))

    def on_checkpoint(self, iteration: int, trials: list, trial: Any, checkpoint: Any,
                      **info: Any) -> None:
        # Tune saves after processing the result it checkpoints and trains on only after
        # the save: every result held now is in this checkpoint
        for tracked in self._tracked(trial):
            self._flush(tracked)

    def on_trial_recover(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        for tracked in self._tracked(trial):
            self._held(tracked).clear()  # retried from its checkpoint: reported again

    def _held(self, trial: Any) -> list[tuple[dict, dict]]:
        return self._pending.setdefault(str(trial.trial_id), [])

    def _flush(self, trial: Any) -> None:
        """Log the held results of ``trial``, in order.

        A driver killed right after a checkpoint that was logged can leave Tune's saved
        state a checkpoint behind: the restored attempt then re-reports steps the store
        holds.  Those are not logged again (the same seed gives the same points); the
        attempt's later results say they continue the store's history (their
        ``tte/restored_at_steps`` raised to its last step), so
        :func:`tte.platform.track.read.final_trajectory` keeps what it holds before them.
        """
        held, tid = self._held(trial), str(trial.trial_id)
        self.child_run_id(trial)  # a resumed driver: the store's last step of the trial
        behind = self._behind
        while held:
            flat, services = held.pop(0)
            step, last = finite(flat.get(STEP_KEY)), self._last_step.get(tid)
            attempt = flat.get(ATTEMPT_KEY)
            if step is not None and last is not None and step <= last:
                if (error := members.failed(flat)) is not None:  # failed where it stood
                    self._end_failed(trial, error)
                    break
                behind[tid] = (attempt, last)  # re-reports a point the store holds
                continue
            if tid in behind and behind[tid][0] == attempt:
                restored = finite(flat.get(RESTORED_KEY)) or 0.0
                flat = {**flat, RESTORED_KEY: max(restored, float(behind[tid][1]))}
            self._log(trial, flat, services)

    def log_result(self, trial: Any, result: Mapping[str, Any]) -> int:
        """Log one result in one ``log_batch``; returns the number of metrics logged."""
        return self._log(trial, flatten(result), self._services(trial))

    def _log(self, trial: Any, flat: dict[str, Any], services: dict[str, float]) -> int:
        """Log one flattened result; a pack member's result that says it failed ends its run
        (FAILED, its error as ``tte.error``) after logging its last values."""
        tid = str(trial.trial_id)
        if tid in getattr(self, "_ended", set()):
            return 0
        error = members.failed(flat)
        step, last = finite(flat.get(STEP_KEY)), self._last_step.get(tid)
        if error is not None and step is not None and last is not None and step <= last:
            logged = 0  # failed where its last logged result stood: nothing new to log
        else:
            logged = self._log_metrics(trial, flat, services)
        if error is not None:
            self._end_failed(trial, error)
        return logged

    def _log_metrics(self, trial: Any, flat: dict[str, Any], services: dict[str, float]) -> int:
        from mlflow.entities import Metric

        run_id = self.child_run_id(trial)
        tid = str(trial.trial_id)
        step_now = finite(flat.get(STEP_KEY))
        if step_now is not None and step_now <= self._last_step.get(tid, -math.inf):
            # restarted from a checkpoint (or from scratch): its evaluations are new again,
            # even one at the step of the last evaluation logged before
            self._last_eval[tid] = None
        step, items, self._last_eval[tid] = result_metrics(flat, self._last_eval.get(tid))
        if step is not None:
            self._last_step[tid] = step
        if step is None:
            return 0
        items += [(k, v, step) for k, v in services.items()]
        if not items:
            return 0
        ts = int(time.time() * 1000)
        self.mlflow.log_batch(run_id, metrics=[Metric(k, v, ts, s) for k, v, s in items])
        self.batch_calls += 1
        self._log_comparison(trial, items, ts)
        return len(items)

    def _log_comparison(self, trial: Any, items: list[tuple[str, float, int]], ts: int) -> None:
        """The parent run's per-line median, min and max at the steps this result evaluated."""
        from mlflow.entities import Metric

        evals = [(s, v) for k, v, s in items if k == aggregate.EVAL_KEY]
        parent = self._aggregate.add(str(trial.trial_id), self.trial_params(trial.config), evals)
        if parent and self.parent_run_id:
            self.mlflow.log_batch(self.parent_run_id,
                                  metrics=[Metric(k, v, ts, s) for k, v, s in parent])

    def _services(self, trial: Any) -> dict[str, float]:
        out: dict[str, float] = {}
        now = time.monotonic()
        if self.service_metrics is None:
            return out
        for name in self.trial_services(trial.config):
            key = f"{trial.trial_id}/{name}"  # each child gets them, at most every N s
            if now - self._service_at.get(key, -math.inf) < self.service_every_s:
                continue
            self._service_at[key] = now
            try:
                out.update({k: float(v) for k, v in self.service_metrics(name).items()
                            if finite(v) is not None})
            except Exception:  # stats are a bonus: never fail a sweep over them
                pass
        return out

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        for tracked in self._tracked(trial):
            self._flush(tracked)
        for tracked in self._tracked(trial):  # a member that failed in the flush has ended
            self._end(tracked, "FINISHED")

    def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        try:
            error = one_line(trial_error(trial))
        except Exception:  # noqa: BLE001 - the status matters, the text is a bonus
            error = None
        for tracked in self._tracked(trial):
            self._held(tracked).clear()  # after its last checkpoint: a resume reports them again
            mine = getattr(self, "_errors", {}).get(str(tracked.trial_id)) or error
            if mine:
                self.mlflow.set_tag(self.child_run_id(tracked), TAG_ERROR, mine[:5000])
            self._end(tracked, "FAILED")

    def _end_failed(self, trial: Any, error: str) -> None:
        """End a pack member's run as FAILED with ``error``; the pack goes on without it."""
        self.mlflow.set_tag(self.child_run_id(trial), TAG_ERROR, error[:5000])
        self._end(trial, "FAILED")
        self._ended = getattr(self, "_ended", set()) | {str(trial.trial_id)}

    def _end(self, trial: Any, status: str) -> None:
        self.mlflow.set_terminated(self.child_run_id(trial), status=status)

    def on_experiment_end(self, trials: list, **info: Any) -> None:
        done = all(t.status in ("TERMINATED", "ERROR") for t in trials)
        failed = any(t.status == "ERROR" for t in trials) or bool(getattr(self, "_ended", ()))
        if done and self.parent_run_id:
            self.mlflow.set_terminated(self.parent_run_id, "FAILED" if failed else "FINISHED")

    def mark_interrupted(self) -> None:
        """Mark the parent KILLED (a resume sets it RUNNING again)."""
        if self.parent_run_id:
            self.mlflow.set_terminated(self.parent_run_id, status="KILLED")
