"""MLflow tracking of sweeps: one parent run per sweep, one nested child run per trial.

Store: ``sqlite:///<repo>/runs/mlflow.db`` unless ``MLFLOW_TRACKING_URI`` is set.
Experiment = sweep name.  Every Tune result becomes ONE ``log_batch`` call on the
trial's child run, with metrics stepped on **real env steps** (``tte/real_env_steps``):
the ``tte/...`` keys of the learner (docs/interfaces.md), evaluation returns at the
step where the evaluation ran (``tte/eval_at_steps``), and the expert services' stats
(``service/<name>/...``) when a trial uses one.  Runs are found again by tag
(``tte.experiment_dir`` for the parent, ``tte.trial_id`` for a child), so a resumed
sweep reuses its runs and never re-logs params (MLflow params are immutable).

Compared with Ray's ``MLflowLoggerCallback`` (every config key as a param, every result
key as its own ``log_metric`` call, steps on ``timesteps_total`` or iterations), see
:func:`benchmark`.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ray.tune import Callback

REPO_ROOT = Path(__file__).resolve().parent.parent
STEP_KEY = "tte/real_env_steps"
EVAL_STEP_KEY = "tte/eval_at_steps"
EVAL_PREFIX = "tte/eval_"
EVALUATIONS_KEY = "tte/evaluations"  # list of every evaluation of one iteration
EXTRA_KEYS = ("time_total_s", "training_iteration")  # logged besides every tte/* key
TAG_ROLE, TAG_EXPERIMENT_DIR, TAG_TRIAL_ID = "tte.role", "tte.experiment_dir", "tte.trial_id"
TAG_ACTIVE_SINCE = "tte.active_since"  # ms since the epoch of the parent's last (re)start
PARENT_TAG = "mlflow.parentRunId"


def runs_dir() -> Path:
    """``$TTE_RUNS_DIR`` or ``<repo>/runs`` (git-ignored): MLflow DB, Ray results."""
    return Path(os.environ.get("TTE_RUNS_DIR") or REPO_ROOT / "runs").resolve()


def runs_artifacts_dir() -> Path:
    """Where ``mlflow ui`` keeps artifacts (``runs/mlartifacts``)."""
    return runs_dir() / "mlartifacts"


def default_tracking_uri() -> str:
    """``MLFLOW_TRACKING_URI`` or ``sqlite:///<runs>/mlflow.db`` (directory created)."""
    uri = os.environ.get("MLFLOW_TRACKING_URI")
    if uri:
        return uri
    db = runs_dir() / "mlflow.db"
    db.parent.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{db}"


def client(tracking_uri: str | None = None):
    """An ``MlflowClient`` on ``tracking_uri`` (default :func:`default_tracking_uri`)."""
    import logging

    from mlflow.tracking import MlflowClient

    for name in ("mlflow.store.db.utils", "alembic"):  # "Creating initial tables..." chatter
        logging.getLogger(name).setLevel(logging.WARNING)
    return MlflowClient(tracking_uri=tracking_uri or default_tracking_uri())


def store_exists(tracking_uri: str | None = None) -> bool:
    """False for a ``sqlite:///`` store whose file does not exist (nothing tracked yet)."""
    uri = tracking_uri or default_tracking_uri()
    if uri.startswith("sqlite:///"):
        return Path(uri[len("sqlite:///"):]).is_file()
    return True


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}} -> {"a/b": 1}`` (Tune's convention)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "/"))
        else:
            out[key] = v
    return out


def _finite(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        try:
            import numpy as np

            if not isinstance(v, np.number):
                return None
        except ImportError:  # pragma: no cover
            return None
    f = float(v)
    return f if math.isfinite(f) else None


def result_metrics(flat: Mapping[str, Any], last_eval_step: int | None,
                   extra_keys: Iterable[str] = EXTRA_KEYS
                   ) -> tuple[int | None, list[tuple[str, float, int]], int | None]:
    """Turn one flattened Tune result into ``(step, [(key, value, step)], eval_step)``.

    ``step`` is ``tte/real_env_steps`` (None: the result has none, nothing is logged).
    Every finite ``tte/*`` value is logged at ``step``, except the evaluation keys
    (``tte/eval_*``): those go at ``tte/eval_at_steps`` and only when that differs from
    ``last_eval_step`` (a new evaluation).  NaN/None values are skipped.
    """
    step_v = _finite(flat.get(STEP_KEY))
    if step_v is None:
        return None, [], last_eval_step
    step = int(step_v)
    out: list[tuple[str, float, int]] = []
    eval_step_v = _finite(flat.get(EVAL_STEP_KEY))
    eval_step = int(eval_step_v) if eval_step_v is not None else None
    new_eval = eval_step is not None and eval_step != last_eval_step
    for key, value in flat.items():
        if not key.startswith("tte/"):
            continue
        f = _finite(value)
        if f is None:
            continue
        if key.startswith(EVAL_PREFIX):
            if new_eval:
                out.append((key, f, eval_step))
        else:
            out.append((key, f, step))
    for key in extra_keys:
        f = _finite(flat.get(key))
        if f is not None:
            out.append((key, f, step))
    if new_eval and any(k.startswith(EVAL_PREFIX) for k, _, _ in out):
        last_eval_step = eval_step
    # every evaluation of the iteration (the learner reports all of them, e.g. step 0 too)
    for e in flat.get(EVALUATIONS_KEY) or []:
        at = _finite(e.get("eval_at_steps"))
        if at is None or any(k.startswith(EVAL_PREFIX) and s == int(at) for k, _, s in out):
            continue
        for name, value in e.items():
            f = _finite(value)
            if f is not None and name != "eval_at_steps":
                out.append((f"tte/{name}", f, int(at)))
        out.append((EVAL_STEP_KEY, float(at), int(at)))
    return step, out, last_eval_step


def default_trial_params(config: Mapping[str, Any]) -> dict[str, str]:
    """Params of a trial made by :mod:`tte.platform.runner` (``config["tte"]["params"]``)."""
    params = (config.get("tte") or {}).get("params") if isinstance(config, Mapping) else None
    return dict(params or {})


def default_trial_services(config: Mapping[str, Any]) -> list[str]:
    """Names of the expert services a trial uses (``config["tte"]["services"]``)."""
    return list((config.get("tte") or {}).get("services") or []) if isinstance(config, Mapping) else []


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
        service_metrics: ``name -> {metric: float}`` (default ``services.service_metrics``).
        service_every_s: at most one stats query per trial and service in this many seconds.
    """

    def __init__(self, experiment_name: str, experiment_dir: str, run_name: str | None = None,
                 parent_params: Mapping[str, Any] | None = None,
                 parent_tags: Mapping[str, str] | None = None, tracking_uri: str | None = None,
                 trial_params: Callable[[Mapping[str, Any]], dict[str, str]] = default_trial_params,
                 trial_services: Callable[[Mapping[str, Any]], list[str]] = default_trial_services,
                 service_metrics: Callable[[str], dict[str, float]] | None = None,
                 service_every_s: float = 30.0) -> None:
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
        self._reset()

    def _reset(self) -> None:
        self._client = None
        self.experiment_id: str | None = None
        self.parent_run_id: str | None = None
        self._runs: dict[str, str] = {}  # trial_id -> child run id
        self._last_eval: dict[str, int | None] = {}
        self._last_step: dict[str, float] = {}  # trial_id -> last real env steps logged
        self._service_at: dict[str, float] = {}
        self.batch_calls = 0

    def __getstate__(self) -> dict[str, Any]:  # Tune pickles callbacks into tuner.pkl
        state = self.__dict__.copy()
        state["_client"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._reset()  # defaults for what a callback pickled by older code lacks
        self.__dict__.update(state)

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
        self.experiment_id = exp.experiment_id if exp else c.create_experiment(self.experiment_name)
        self.parent_run_id = self._find_parent() or self._create_parent()
        self.mlflow.set_tag(self.parent_run_id, TAG_ACTIVE_SINCE, str(int(time.time() * 1000)))

    def _find_parent(self) -> str | None:
        runs = self.mlflow.search_runs(
            [self.experiment_id], max_results=1,
            filter_string=f"tags.`{TAG_ROLE}` = 'parent' and "
                          f"tags.`{TAG_EXPERIMENT_DIR}` = '{_quote(self.experiment_dir)}'")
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
            filter_string=f"tags.`{TAG_TRIAL_ID}` = '{_quote(tid)}' and "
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

            tags = {PARENT_TAG: self.parent_run_id, TAG_TRIAL_ID: tid, TAG_ROLE: "trial",
                    "tte.trial_name": str(trial)}
            run = self.mlflow.create_run(self.experiment_id, run_name=str(trial), tags=tags)
            run_id = run.info.run_id
            params = self.trial_params(trial.config)
            if params:
                self.mlflow.log_batch(run_id, params=[Param(k, str(v)) for k, v in params.items()])
            self._last_eval[tid] = None
        self._runs[tid] = run_id
        return run_id

    # ------------------------------------------------------------------ Tune hooks
    def on_trial_start(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self.child_run_id(trial)

    def on_trial_result(self, iteration: int, trials: list, trial: Any, result: dict,
                        **info: Any) -> None:
        self.log_result(trial, result)

    def log_result(self, trial: Any, result: Mapping[str, Any]) -> int:
        """Log one result in one ``log_batch``; returns the number of metrics logged."""
        from mlflow.entities import Metric

        run_id = self.child_run_id(trial)
        tid = str(trial.trial_id)
        flat = flatten(result)
        step_now = _finite(flat.get(STEP_KEY))
        if step_now is not None and step_now <= self._last_step.get(tid, -math.inf):
            # restarted from a checkpoint (or from scratch): its evaluations are new again,
            # even one at the step of the last evaluation logged before
            self._last_eval[tid] = None
        step, items, self._last_eval[tid] = result_metrics(flat, self._last_eval.get(tid))
        if step is not None:
            self._last_step[tid] = step
        if step is None:
            return 0
        items += [(k, v, step) for k, v in self._services(trial).items()]
        if not items:
            return 0
        ts = int(time.time() * 1000)
        self.mlflow.log_batch(run_id, metrics=[Metric(k, v, ts, s) for k, v, s in items])
        self.batch_calls += 1
        return len(items)

    def _services(self, trial: Any) -> dict[str, float]:
        out: dict[str, float] = {}
        now = time.monotonic()
        for name in self.trial_services(trial.config):
            key = f"{trial.trial_id}/{name}"  # each child gets them, at most every N s
            if now - self._service_at.get(key, -math.inf) < self.service_every_s:
                continue
            self._service_at[key] = now
            try:
                fn = self.service_metrics
                if fn is None:
                    from tte.platform.services import service_metrics as fn
                out.update({k: float(v) for k, v in fn(name).items()
                            if _finite(v) is not None})
            except Exception:  # stats are a bonus: never fail a sweep over them
                pass
        return out

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._end(trial, "FINISHED")

    def on_trial_error(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        self._end(trial, "FAILED")

    def _end(self, trial: Any, status: str) -> None:
        self.mlflow.set_terminated(self.child_run_id(trial), status=status)

    def on_experiment_end(self, trials: list, **info: Any) -> None:
        done = all(t.status in ("TERMINATED", "ERROR") for t in trials)
        failed = any(t.status == "ERROR" for t in trials)
        if done and self.parent_run_id:
            self.mlflow.set_terminated(self.parent_run_id, "FAILED" if failed else "FINISHED")

    def mark_interrupted(self) -> None:
        """Mark the parent KILLED (a resume sets it RUNNING again)."""
        if self.parent_run_id:
            self.mlflow.set_terminated(self.parent_run_id, status="KILLED")


def _quote(s: str) -> str:
    return s.replace("'", "\\'")


# ---------------------------------------------------------------------- reading back

def parent_runs(experiment_name: str, tracking_uri: str | None = None,
                scale: str | None = None) -> list[Any]:
    """Parent runs of a sweep, most recently active first: a resumed run counts from its
    resume, so it comes before a run started (and left) in between. ``scale`` filters on
    the param."""
    c = client(tracking_uri)
    exp = c.get_experiment_by_name(experiment_name)
    if exp is None:
        return []
    flt = f"tags.`{TAG_ROLE}` = 'parent'"
    if scale:
        flt += f" and params.scale = '{_quote(scale)}'"
    runs = c.search_runs([exp.experiment_id], filter_string=flt,
                         order_by=["attributes.start_time DESC"], max_results=1000)
    return sorted(runs, key=last_active, reverse=True)


def last_active(parent: Any) -> float:
    """When a parent run was last active (s since the epoch): the latest of its start, its
    end, its last resume, and the last write of its Tune experiment state (a run in
    progress writes it every few seconds)."""
    since = parent.data.tags.get(TAG_ACTIVE_SINCE, "")
    ms = [parent.info.start_time or 0, parent.info.end_time or 0,
          int(since) if since.isdigit() else 0]
    exp_dir = parent.data.tags.get(TAG_EXPERIMENT_DIR)
    return max(max(ms) / 1000, last_written(Path(exp_dir)) if exp_dir else 0.0)


def last_written(experiment_dir: Path) -> float:
    """mtime (s) of the newest Tune ``experiment_state-*.json`` of a run; 0 if none."""
    return max((f.stat().st_mtime for f in experiment_dir.glob("experiment_state-*.json")),
               default=0.0)


def child_runs(parent_run_id: str, experiment_id: str, tracking_uri: str | None = None) -> list:
    """Trial runs nested under ``parent_run_id``."""
    c = client(tracking_uri)
    return list(c.search_runs([experiment_id], filter_string=f"tags.`{PARENT_TAG}` = "
                              f"'{parent_run_id}'", max_results=50_000))


_FETCH = object()  # metric_curve: read the trial's attempts from the store


def metric_curve(run_id: str, key: str, tracking_uri: str | None = None,
                 mlflow_client: Any = None, trial_attempts: Any = _FETCH
                 ) -> tuple[list[int], list[float]]:
    """``(steps, values)`` of one metric along the trial's final trajectory, sorted by step.

    A trial continued from a checkpoint re-reports the steps after it: what the abandoned
    attempt logged after that checkpoint is dropped (see :func:`final_trajectory`), so the
    curve is that of the run that produced the final agent.  ``trial_attempts``: the
    run's :func:`attempts`, when the caller already has them (several curves of one run).
    """
    c = mlflow_client or client(tracking_uri)
    if trial_attempts is _FETCH:
        trial_attempts = attempts(run_id, mlflow_client=c)
    points = [(m.timestamp, m.step, m.value) for m in c.get_metric_history(run_id, key)]
    return final_trajectory(points, trial_attempts)


def attempts(run_id: str, tracking_uri: str | None = None,
             mlflow_client: Any = None) -> list[tuple[int, int]] | None:
    """``(first timestamp, restored-at real steps)`` of each attempt of a trial, from the
    trainable's ``tte/attempt`` id and ``tte/restored_at_steps``; None if not logged."""
    c = mlflow_client or client(tracking_uri)
    ids = c.get_metric_history(run_id, "tte/attempt")
    if not ids:
        return None
    restored = {(m.timestamp, m.step): int(m.value)
                for m in c.get_metric_history(run_id, "tte/restored_at_steps")}
    first: dict[float, tuple[int, int]] = {}
    for m in sorted(ids, key=lambda m: m.timestamp):
        if m.value not in first:
            first[m.value] = (m.timestamp, restored.get((m.timestamp, m.step), 0))
    return sorted(first.values())


def final_trajectory(points: Sequence[tuple[int, int, float]],
                     attempts: Sequence[tuple[int, int]] | None = None
                     ) -> tuple[list[int], list[float]]:
    """``(steps, values)`` from ``(timestamp, step, value)`` points of one metric.

    With ``attempts`` (``(start timestamp, restored-at step)`` each), a point is dropped if
    a later attempt restarted from a checkpoint before its step.  Without (runs logged
    before attempts were), a point at or below an earlier point's step starts a new attempt.
    Either way a step logged twice keeps its later value.
    """
    ordered = sorted(points, key=lambda p: (p[0], p[1]))
    if attempts is not None:
        ordered = [p for p in ordered
                   if not any(start > p[0] and restored < p[1] for start, restored in attempts)]
    kept: list[tuple[int, float]] = []
    for _, step, value in ordered:
        while kept and kept[-1][0] >= step:
            kept.pop()
        kept.append((step, value))
    return [s for s, _ in kept], [v for _, v in kept]


# ---------------------------------------------------------------------- benchmark

class _FakeTrial:
    def __init__(self, i: int, config: dict) -> None:
        self.trial_id, self.config, self._name = f"bench_{i:05d}", config, f"trial_{i}"

    def __str__(self) -> str:
        return self._name


def synthetic_result(i: int, n_extra: int = 280) -> dict[str, Any]:
    """A result shaped like an RLlib one: ``n_extra`` nested numeric keys plus ``tte``."""
    steps = (i + 1) * 1000
    rllib = {f"learners/default_policy/m{k:03d}": float(k + i) for k in range(n_extra // 2)}
    rllib.update({f"env_runners/m{k:03d}": float(k * i) for k in range(n_extra - n_extra // 2)})
    res: dict[str, Any] = {
        "training_iteration": i + 1, "time_total_s": float(i),
        "tte": {"real_env_steps": steps, "eval_return_mean": float(i), "eval_return_min": 0.0,
                "eval_return_max": float(2 * i), "eval_at_steps": steps - steps % 5000,
                "train_return_mean": 1.0 * i, "expert_fraction": 0.5, "mean_skip_length": 2.0,
                "beta": 1.0, "expert_fallbacks": 0, "critic_loss": 0.1, "actor_loss": -1.0,
                "skip_loss": 0.2, "episodes": i},
    }
    for k, v in rllib.items():
        a, b = k.split("/", 1)
        res.setdefault(a, {})[b] = v
    return res


def synthetic_config(n_params: int = 300) -> dict[str, Any]:
    """A trial config shaped like an RLlib AlgorithmConfig dict (``n_params`` keys)."""
    cfg: dict[str, Any] = {f"p{k:03d}": k * 0.5 for k in range(n_params - 1)}
    cfg["tte"] = {"params": {"method": "ours", "expert": "mpc", "env": "cartpole",
                             "beta_schedule": "paper", "seed": "0", "scale": "smoke",
                             "steps": "100000"}}
    return cfg


def benchmark(n_results: int = 20, n_trials: int = 2, workdir: str | Path | None = None,
              n_metrics: int = 280, n_params: int = 300) -> dict[str, Any]:
    """Time this callback against Ray's ``MLflowLoggerCallback`` on fresh SQLite stores.

    Feeds ``n_trials × n_results`` RLlib-shaped results (``n_metrics`` metrics, configs of
    ``n_params`` keys) to both; returns seconds per result, store calls per result and
    the steps each used.
    """
    import tempfile

    from ray.air.integrations.mlflow import MLflowLoggerCallback

    tmp = Path(workdir or tempfile.mkdtemp(prefix="tte-mlflow-bench-"))
    out: dict[str, Any] = {"n_results": n_results, "n_trials": n_trials,
                           "n_metrics": n_metrics, "n_params": n_params}
    results = [synthetic_result(i, n_metrics) for i in range(n_results)]
    for label in ("tte", "stock"):
        uri = f"sqlite:///{tmp / f'{label}.db'}"
        trials = [_FakeTrial(t, synthetic_config(n_params)) for t in range(n_trials)]
        if label == "tte":
            cb: Any = MLflowTrackingCallback("bench", str(tmp / "exp"), tracking_uri=uri,
                                             trial_services=lambda c: [])
        else:
            cb = MLflowLoggerCallback(tracking_uri=uri, experiment_name="bench")
        cb.setup()
        calls = _count_store_calls(uri)
        t_start = time.perf_counter()
        for t in trials:
            cb.on_trial_start(0, trials, t)
        calls["log"] = 0
        t_setup = time.perf_counter()
        for i, r in enumerate(results):
            for t in trials:
                cb.on_trial_result(i, trials, t, r)
        t_results = time.perf_counter()
        n_calls = calls["log"]
        for t in trials:
            cb.on_trial_complete(0, trials, t)
        n = n_results * n_trials
        c = client(uri)
        exp = c.get_experiment_by_name("bench")
        run = [r for r in c.search_runs([exp.experiment_id])
               if r.data.tags.get(TAG_ROLE) != "parent"][0]
        steps = [m.step for m in c.get_metric_history(run.info.run_id, "tte/eval_return_mean")]
        out[label] = {
            "trial_start_s": (t_setup - t_start) / n_trials,
            "per_result_s": (t_results - t_setup) / n,
            "store_calls_per_result": n_calls / n,
            "eval_steps": steps[:4],
        }
        _uncount_store_calls()
    out["speedup"] = out["stock"]["per_result_s"] / out["tte"]["per_result_s"]
    return out


_PATCHED: list[tuple[Any, str, Any]] = []


def _count_store_calls(uri: str) -> dict[str, int]:
    """Count calls of the SQLite store's metric/batch writers (for :func:`benchmark`)."""
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    counter = {"log": 0}
    for name in ("log_metric", "log_batch", "log_param"):
        orig = getattr(SqlAlchemyStore, name)

        def wrapped(self, *a, _orig=orig, **kw):
            counter["log"] += 1
            return _orig(self, *a, **kw)

        _PATCHED.append((SqlAlchemyStore, name, orig))
        setattr(SqlAlchemyStore, name, wrapped)
    return counter


def _uncount_store_calls() -> None:
    while _PATCHED:
        cls, name, orig = _PATCHED.pop()
        setattr(cls, name, orig)
