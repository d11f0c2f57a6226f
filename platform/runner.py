"""Run a sweep with Ray Tune: one trial per grid point, MLflow tracking, resumable.

Ray: a local instance with the dashboard on http://127.0.0.1:8265 unless
``RAY_ADDRESS`` is set (then this connects to that cluster).  Expensive experts
(``spec.service_experts``: the MPCs) are started once as shared services
(:mod:`tte.platform.services`) and reach trials as ``ServiceExpertFactory``; cheap ones
are built inside each trial (``tte.experts.ExpertFactory``).

Storage: ``runs/ray_results/<sweep>/<scale>-<YYYYmmdd-HHMMSS>/`` (``TTE_RUNS_DIR``
replaces ``runs/``; ``TTE_STORAGE_PATH`` replaces ``runs/ray_results``, e.g. an NFS path
mounted on every node of a cluster: resume lists it to find the newest experiment, so it
must be a filesystem path, not ``s3://``).  Each trial uses 1 CPU, checkpoints
every ``spec.checkpoint_every`` iterations and at the end, is retried up to
``spec.max_failures`` times from its last checkpoint, and stops at
``tte/real_env_steps >= spec.steps``.  ``resume=True`` continues the newest experiment
of that sweep and scale (Ctrl-C leaves one): finished trials stay finished, the others
continue from their last checkpoint, errored ones are resumed too. Each trial's archive
record (:mod:`tte.platform.archive`) is written as it finishes.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import sys
import time
from pathlib import Path
from typing import Any

import ray
from ray import tune
from ray.tune.result import AUTO_RESULT_KEYS

from tte.algorithms import methods
from tte.platform import tracking
from tte.sweeps.spec import SweepError, SweepSpec, TrialPoint

REPO_ROOT = Path(__file__).resolve().parent.parent
SPEC_FILE = "tte_sweep.pkl"  # the SweepSpec, for resume (cloudpickle: may hold objects)
SPEC_JSON = "tte_sweep.json"  # the same, readable
SERVICE_TIMEOUT_S = 2.0  # an expert call slower than this falls back to j = 1
PROGRESS_COLUMNS = {
    "tte/real_env_steps": "real steps",
    "tte/eval_return_mean": "eval return",
    "tte/train_return_mean": "train return",
    "tte/expert_fraction": "expert frac",
    "tte/mean_skip_length": "skip len",
    "time_total_s": "time (s)",
}
_TUNE_KEYS = frozenset(AUTO_RESULT_KEYS) | {
    "done", "time_this_iter_s", "timesteps_this_iter", "episodes_this_iter", "trial_id",
    "experiment_tag", "should_checkpoint", "perf"}


# ------------------------------------------------------------------------ locations

def storage_root() -> str:
    """Where Tune experiments live: ``$TTE_STORAGE_PATH`` or ``runs/ray_results``."""
    return os.environ.get("TTE_STORAGE_PATH") or str(tracking.runs_dir() / "ray_results")


def sweep_root(name: str) -> Path:
    return Path(storage_root()) / name


def experiments(name: str, scale: str | None = None) -> list[Path]:
    """The experiment directories of sweep ``name`` (and scale), most recently active
    first: the one whose Tune state was written last, so a resumed run comes before a run
    started in between. Directories without a state file come last, by name (start
    time)."""
    root = sweep_root(name)
    if not root.is_dir():
        return []
    dirs = [d for d in root.iterdir() if d.is_dir() and (d / SPEC_FILE).is_file()
            and (scale is None or d.name.rsplit("-", 2)[0] == scale)]
    return sorted(dirs, key=lambda d: (tracking.last_written(d), d.name), reverse=True)


def latest_experiment(name: str, scale: str | None = None) -> Path | None:
    """The most recently active experiment directory of sweep ``name`` (see
    :func:`experiments`), or None."""
    return next(iter(experiments(name, scale)), None)


# ------------------------------------------------------------------------ trainables

class TTETrainable(tune.Trainable):
    """One grid point: ``tte.algorithms.build_config(...)`` built and trained step by step.

    ``config["tte"]`` is the point (see :func:`point_config`).  Each ``step()`` is one
    ``algo.train()`` (``steps_per_iteration`` real env steps); checkpoints are the
    Algorithm's own (replay buffer included).
    """

    def setup(self, config: dict[str, Any]) -> None:
        import torch

        torch.set_num_threads(1)
        from tte.algorithms import build_config

        p = check_resolved(config["tte"])
        kwargs: dict[str, Any] = dict(
            seed=p["seed"], beta_horizon=p["steps"], beta_schedule=p["beta_schedule"],
            beta_kwargs=p["beta_kwargs"] or None, eval_interval=p["eval_interval"],
            eval_episodes=p["eval_episodes"], steps_per_iteration=p["steps_per_iteration"],
            **p["overrides"])
        if p["max_skip"] is not None:
            kwargs["max_skip"] = p["max_skip"]
        algo_config = build_config(p["method"], p["env"], expert=p["expert"], **kwargs)
        try:  # share the trial's storage: no stray ~/ray_results/<date> directories
            self.algo = algo_config.algo_class(config=algo_config, storage=self._storage)
        except TypeError:
            self.algo = algo_config.build_algo()
        self.total_steps = int(p["steps"])
        self.attempt = {"attempt": time.time(), "restored_at_steps": 0}  # see tracking.metric_curve

    def step(self) -> dict[str, Any]:
        result = self.algo.train()
        out = {k: v for k, v in result.items() if k not in _TUNE_KEYS}
        # which attempt this is (tracking.final_trajectory drops what abandoned ones logged)
        out["tte"] = {**result["tte"], **self.attempt}
        out["done"] = result["tte"]["real_env_steps"] >= self.total_steps
        return out

    def save_checkpoint(self, checkpoint_dir: str) -> None:
        self.algo.save_checkpoint(checkpoint_dir)

    def load_checkpoint(self, checkpoint: str) -> None:
        self.algo.load_checkpoint(checkpoint)
        self.attempt["restored_at_steps"] = int(self.algo.real_steps)

    def cleanup(self) -> None:
        self.algo.stop()


def check_resolved(trial_config: dict[str, Any]) -> dict[str, Any]:
    """``trial_config`` itself; raises if Tune left a placeholder where an object belongs
    (Tune swaps non-primitive grid values for ``("__ref_ph", hash)`` tuples, and a restored
    run whose ``param_space`` is not re-specified never swaps them back)."""
    for key, value in trial_config.items():
        if isinstance(value, tuple) and len(value) == 2 and str(value[0]).startswith("__") \
                and str(value[0]).endswith("_ph"):
            raise RuntimeError(f"trial config {key!r} is Tune's unresolved placeholder "
                               f"{value!r}: restore the Tuner with its param_space")
    return trial_config


class SyntheticTrainable(tune.Trainable):
    """A stand-in learner (``tte sweep --dry-run``): no RL, same ``tte/...`` result keys.

    Checks the plumbing (Ray, Tune, checkpoints, MLflow, plots) in seconds.  Its eval
    return follows a seeded logistic curve, faster for methods that use an expert.
    Options in ``overrides``: ``synthetic_sleep_s`` (per iteration) and
    ``synthetic_fail_at`` (an iteration) with ``synthetic_fail_marker`` (a file path: the
    trial fails once at that iteration, then the marker exists and it does not again).
    """

    def setup(self, config: dict[str, Any]) -> None:
        self.p = check_resolved(config["tte"])
        self.steps = 0
        self.episodes = 0
        self.eval_at = math.nan
        self.eval = (math.nan, math.nan, math.nan)
        self.restores = 0
        self.attempt = {"attempt": time.time(), "restored_at_steps": 0}

    def _curve(self, t: float) -> float:
        p = self.p
        speed = {"ours": 0.35, "ours_o": 0.5, "dagger": 0.3, "temporl": 0.6, "td3": 0.7}
        mid = speed.get(p["method"], 0.6) * p["steps"] * (1 + 0.1 * (p["seed"] % 3))
        return 500.0 / (1.0 + math.exp(-(t - mid) / (0.08 * p["steps"])))

    def step(self) -> dict[str, Any]:
        p, o = self.p, self.p["overrides"]
        if o.get("synthetic_sleep_s"):
            time.sleep(float(o["synthetic_sleep_s"]))
        fail_at, marker = o.get("synthetic_fail_at"), o.get("synthetic_fail_marker")
        if fail_at is not None and self.iteration + 1 == int(fail_at) and marker \
                and not Path(marker).exists():
            Path(marker).write_text(str(self.steps))
            raise RuntimeError(f"synthetic failure at iteration {fail_at}")
        before = self.steps
        self.steps = min(self.steps + p["steps_per_iteration"], p["steps"])
        self.episodes += 1
        interval = p["eval_interval"]
        if self.steps // interval > before // interval or self.steps >= p["steps"]:
            v = self._curve(self.steps)
            self.eval_at, self.eval = self.steps, (v, 0.9 * v, min(500.0, 1.1 * v))
        uses_expert = p["expert"] is not None
        frac = 0.6 * math.exp(-3 * self.steps / p["steps"]) if uses_expert else 0.0
        tte = {
            "real_env_steps": self.steps, "eval_return_mean": self.eval[0],
            "eval_return_min": self.eval[1], "eval_return_max": self.eval[2],
            "eval_at_steps": self.eval_at,
            "train_return_mean": min(500.0, self._curve(self.steps) + 300 * frac),
            "expert_fraction": frac, "mean_skip_length": 1 + 3 * frac,
            "beta": 1.0 if uses_expert else 0.0, "expert_fallbacks": 0,
            "critic_loss": 1.0 / (1 + self.steps), "actor_loss": -self.steps / p["steps"],
            "skip_loss": math.nan if not uses_expert else 0.5, "episodes": self.episodes,
            "restores": self.restores, **self.attempt,
        }
        return {"tte": tte, "done": self.steps >= p["steps"]}

    def save_checkpoint(self, checkpoint_dir: str) -> None:
        state = {"steps": self.steps, "episodes": self.episodes, "eval_at": self.eval_at,
                 "eval": list(self.eval), "restores": self.restores}
        Path(checkpoint_dir, "state.json").write_text(json.dumps(state))

    def load_checkpoint(self, checkpoint: str) -> None:
        s = json.loads(Path(checkpoint, "state.json").read_text())
        self.steps, self.episodes, self.eval_at = s["steps"], s["episodes"], s["eval_at"]
        self.eval, self.restores = tuple(s["eval"]), s["restores"] + 1
        self.attempt["restored_at_steps"] = self.steps


# ------------------------------------------------------------------------ grid -> Tune

def expert_for_trial(expert: Any, service_experts: set[str]) -> Any:
    """What a trial gets as ``expert=``: a service client factory, an ExpertFactory or as is."""
    if expert is None or not isinstance(expert, str):
        return expert
    if expert in service_experts:
        from tte.platform.services import ServiceExpertFactory

        return ServiceExpertFactory(expert, namespace="tte", timeout_s=SERVICE_TIMEOUT_S)
    from tte.experts import ExpertFactory

    return ExpertFactory(expert)


def point_config(point: TrialPoint, service_experts: set[str]) -> dict[str, Any]:
    """The ``config["tte"]`` of one trial (plain dict; env/expert may be objects)."""
    uses_service = isinstance(point.expert, str) and point.expert in service_experts
    return {
        "name": point.name, "params": point.params(),
        "services": [point.expert] if uses_service else [],
        "method": point.method, "env": point.env,
        "expert": expert_for_trial(point.expert, service_experts),
        "beta_schedule": point.beta_schedule, "beta_kwargs": dict(point.beta_kwargs),
        "seed": point.seed, "steps": point.steps, "eval_interval": point.eval_interval,
        "eval_episodes": point.eval_episodes, "steps_per_iteration": point.steps_per_iteration,
        "max_skip": point.max_skip, "overrides": dict(point.overrides),
    }


def param_space(spec: SweepSpec, order: list[str] | None = None) -> dict[str, Any]:
    """Tune's grid: one ``point_config`` per trial, in ``order`` (trial names) if given.

    A restore must pass the original order: Tune matches its placeholders for the objects
    (expert factories) to grid entries by position.
    """
    services = set(spec.service_expert_names())
    points = spec.points()
    if order is not None:
        by_name = {p.name: p for p in points}
        if sorted(by_name) != sorted(order):
            raise SweepError("the saved trial list does not match the saved sweep's grid")
        points = [by_name[name] for name in order]
    return {"tte": tune.grid_search([point_config(p, services) for p in points])}


def saved_trial_order(exp_dir: Path) -> list[str] | None:
    """The trial names in the order the experiment was started with (None: not saved)."""
    path = exp_dir / SPEC_JSON
    names = json.loads(path.read_text()).get("trial_names") if path.is_file() else None
    return list(names) if isinstance(names, list) else None


def _trial_name(trial: Any) -> str:
    return trial.config["tte"]["name"]


def _trial_dirname(trial: Any) -> str:
    return f"{trial.config['tte']['name']}_{trial.trial_id}"


def progress_reporter(spec: SweepSpec) -> tune.CLIReporter:
    """Tune's table with the useful ``tte/...`` columns."""
    return tune.CLIReporter(
        metric_columns=dict(PROGRESS_COLUMNS),
        parameter_columns={"tte/params/method": "method", "tte/params/expert": "expert",
                           "tte/params/seed": "seed"},
        max_report_frequency=30, sort_by_metric=False)


def parent_params(spec: SweepSpec) -> dict[str, str]:
    return {"sweep": spec.name, "scale": spec.scale, "steps": str(spec.steps),
            "seeds": str(len(spec.seed_list)), "trials": str(len(spec.points())),
            "methods": ",".join(spec.methods), "eval_interval": str(spec.eval_interval)}


def parent_tags(spec: SweepSpec) -> dict[str, str]:
    plot = {"panels": spec.plot.panels, "lines": spec.plot.lines, "labels": spec.plot.labels,
            "threshold": spec.threshold, "method_labels": methods.labels()}
    return {"tte.sweep": spec.name, "tte.scale": spec.scale, "tte.plot": json.dumps(plot),
            "description": spec.description or spec.describe()}


# ------------------------------------------------------------------------ Ray

def init_ray(dashboard: bool = True, num_cpus: int | None = None) -> bool:
    """Connect to ``RAY_ADDRESS`` or start a local Ray; True if this call started it."""
    if ray.is_initialized():
        return False
    address = os.environ.get("RAY_ADDRESS")
    if address:
        ctx = ray.init(address=address, log_to_driver=True)
        print(f"[tte] connected to Ray cluster at {address}", flush=True)
    else:
        # "local": always a new instance; None would join any `ray start` cluster found here
        kwargs: dict[str, Any] = {"address": "local", **({"num_cpus": num_cpus} if num_cpus else {})}
        if dashboard:  # no port given: Ray takes 8265 or, if taken (another sweep), the next free
            kwargs.update(include_dashboard=True, dashboard_host="127.0.0.1")
        else:
            kwargs["include_dashboard"] = False
        ctx = ray.init(**kwargs)
    url = getattr(ctx, "dashboard_url", None)
    if url:
        print(f"[tte] Ray dashboard: http://{url}", flush=True)
    return True


def start_services(spec: SweepSpec) -> list[str]:
    """Start the sweep's expensive experts as shared services; returns their names."""
    names = spec.service_expert_names()
    if not names:
        return []
    from tte.experts import ExpertFactory
    from tte.platform.services import start_service

    for name in names:
        t0 = time.perf_counter()
        start_service(name, ExpertFactory(name), num_replicas=spec.service_replicas,
                      namespace="tte", num_cpus=spec.service_num_cpus)
        print(f"[tte] expert service {name!r} up ({spec.service_replicas} replica(s), "
              f"{time.perf_counter() - t0:.1f}s)", flush=True)
    return names


# ------------------------------------------------------------------------ run

def _save_spec(spec: SweepSpec, exp_dir: Path) -> None:
    import cloudpickle

    exp_dir.mkdir(parents=True, exist_ok=True)
    (exp_dir / SPEC_FILE).write_bytes(cloudpickle.dumps(spec))
    summary = {"describe": spec.describe(), **parent_params(spec),
               "trial_names": [p.name for p in spec.points()]}
    (exp_dir / SPEC_JSON).write_text(json.dumps(summary, indent=1))


def set_saved_max_concurrent(exp_dir: Path, n: int) -> bool:
    """Make a restored run start up to ``n`` trials at once; False if it saved no state.

    A restored Tuner keeps the trials-at-once limit of its first start: Tune's trial
    generator saves it in ``basic-variant-state-*.json`` (a pickle) and restores it from the
    newest one, so this rewrites that value there.
    """
    from ray import cloudpickle
    from ray.tune.search.basic_variant import BasicVariantGenerator

    files = sorted(exp_dir.glob(BasicVariantGenerator.CKPT_FILE_TMPL.format("*")))
    if not files:
        return False
    state = cloudpickle.loads(files[-1].read_bytes())
    state["max_concurrent"] = n
    tmp = files[-1].with_name(f"tmp-{files[-1].name}")
    tmp.write_bytes(cloudpickle.dumps(state))
    tmp.replace(files[-1])
    return True


def load_saved_spec(exp_dir: Path) -> SweepSpec:
    return pickle.loads((exp_dir / SPEC_FILE).read_bytes())


class ArchiveFinishedCallback(tune.Callback):
    """Tune callback: write a trial's archive record (:mod:`tte.platform.archive`) as soon
    as it finishes, not only when the sweep ends, so that a hard kill or a lost machine
    later loses no finished trial. Reads the MLflow store, so it goes after
    :class:`tracking.MLflowTrackingCallback` (which logs each result before Tune calls
    ``on_trial_complete``). A failure is a warning: the sweep goes on."""

    def __init__(self, sweep: str, scale: str, experiment_dir: str | Path,
                 tracking_uri: str | None = None) -> None:
        self.sweep, self.scale = sweep, scale
        self.experiment_dir = str(experiment_dir)
        self.tracking_uri = tracking_uri

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        try:
            from tte.platform import archive

            written = archive.save_tracked(self.sweep, self.scale, self.experiment_dir,
                                           self.tracking_uri)
        except Exception as exc:  # noqa: BLE001 - archiving must never stop the sweep
            print(f"[tte] warning: {trial} finished but was not archived: {exc}",
                  file=sys.stderr, flush=True)
            return
        for path in written:
            print(f"[tte] finished trial archived: {path}", flush=True)


def run_sweep(spec: SweepSpec, resume: bool = False, trainable: type | None = None,
              dashboard: bool = True, max_concurrent: int | None = None, verbose: int = 1,
              tracking_uri: str | None = None, num_cpus: int | None = None,
              services: bool | None = None, resume_dir: Path | None = None,
              resume_hint: str | None = None) -> Path:
    """Run ``spec`` with Tune (or continue ``resume_dir``, by default its most recently
    active experiment).

    ``trainable`` defaults to :class:`TTETrainable`; ``services`` (default: only with
    it) starts the expert services.  A local Ray gets ``num_cpus`` logical CPUs (default:
    the machine's plus what the services reserve: a trial waiting on its expert does not
    compute, so services do not take trial slots).  Returns the experiment directory.
    Raises :class:`SweepError` if ``resume`` finds nothing to resume, and
    :class:`SweepInterrupted` (after printing ``resume_hint``, by default a generic ``make
    sweep ... RESUME=1``) if not every trial finished.
    """
    trainable = trainable or TTETrainable
    if services is None:
        services = trainable is TTETrainable
    if resume:
        exp_dir = resume_dir or latest_experiment(spec.name, spec.scale)
        if exp_dir is None:
            raise SweepError(f"nothing to resume for sweep {spec.name!r} at scale "
                             f"{spec.scale!r} under {sweep_root(spec.name)}")
        saved = load_saved_spec(exp_dir)
        if [p.name for p in saved.points(include_skipped=True)] \
                != [p.name for p in spec.points(include_skipped=True)] or saved.steps != spec.steps:
            print(f"[tte] resuming {exp_dir.name} with its own grid ({saved.describe()})",
                  flush=True)
        spec = saved
    else:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        exp_dir = sweep_root(spec.name) / f"{spec.scale}-{stamp}"
        while exp_dir.exists():  # two starts in one second
            time.sleep(1.0)
            exp_dir = sweep_root(spec.name) / f"{spec.scale}-{time.strftime('%Y%m%d-%H%M%S')}"
    if trainable is TTETrainable:  # a bad learner setting fails here, not in every trial
        from tte.algorithms.defaults import check_overrides

        try:
            check_overrides(spec.overrides)
        except ValueError as exc:
            raise SweepError(f"sweep {spec.name!r}: override {exc}") from None
    print(f"[tte] {spec.describe()}", flush=True)
    print(f"[tte] Tune experiment: {exp_dir}", flush=True)

    os.environ["RAY_AIR_NEW_OUTPUT"] = "0"  # the new output engine ignores CLIReporter
    restoring = resume and tune.Tuner.can_restore(str(exp_dir))
    service_cpus = 0
    if services:
        n_services = len(spec.service_expert_names()) * spec.service_replicas
        service_cpus = math.ceil(n_services * spec.service_num_cpus)
    if restoring and max_concurrent:
        if set_saved_max_concurrent(exp_dir, max_concurrent):
            print(f"[tte] at most {max_concurrent} trial(s) at once", flush=True)
        else:
            print(f"[tte] warning: no saved trial-generator state in {exp_dir}: the resumed "
                  "run keeps its first start's trials at once", flush=True)
    if num_cpus is None and restoring and max_concurrent and not os.environ.get("RAY_ADDRESS"):
        num_cpus = max_concurrent + service_cpus  # one CPU per trial on a local Ray
    elif num_cpus is None and services:
        num_cpus = (os.cpu_count() or 1) + service_cpus
    started = init_ray(dashboard=dashboard, num_cpus=num_cpus)
    if started and max_concurrent is None and not os.environ.get("RAY_ADDRESS"):
        max_concurrent = os.cpu_count() or 1  # the extra logical CPUs are the services'
    callback = None
    tracking_uri = tracking_uri or tracking.default_tracking_uri()
    archiver = ArchiveFinishedCallback(spec.name, spec.scale, exp_dir, tracking_uri)
    try:
        if services:
            start_services(spec)
        resources = tune.with_resources(trainable, {"cpu": 1})
        if restoring:
            # param_space again: trials created after the restore get their objects (the
            # expert factories) instead of Tune's placeholders
            tuner = tune.Tuner.restore(str(exp_dir), trainable=resources,
                                       param_space=param_space(spec, saved_trial_order(exp_dir)),
                                       resume_errored=True, restart_errored=False)
            callbacks = _restored_callbacks(tuner)
            callback = next((cb for cb in callbacks
                             if isinstance(cb, tracking.MLflowTrackingCallback)), None)
            if callback is not None:  # the store and parent run the run logs to
                archiver.tracking_uri = callback.tracking_uri or archiver.tracking_uri
                archiver.experiment_dir = callback.experiment_dir
            if not any(isinstance(cb, ArchiveFinishedCallback) for cb in callbacks):
                callbacks.append(archiver)  # a run saved by older code lacks it
        else:
            if not resume:
                _save_spec(spec, exp_dir)
            callback = tracking.MLflowTrackingCallback(
                experiment_name=spec.name, experiment_dir=str(exp_dir), run_name=exp_dir.name,
                parent_params=parent_params(spec), parent_tags=parent_tags(spec),
                tracking_uri=tracking_uri)
            tuner = tune.Tuner(
                resources,
                param_space=param_space(spec),
                tune_config=tune.TuneConfig(
                    num_samples=1, max_concurrent_trials=max_concurrent,
                    trial_name_creator=_trial_name, trial_dirname_creator=_trial_dirname),
                run_config=tune.RunConfig(
                    name=exp_dir.name, storage_path=str(exp_dir.parent),
                    stop={"tte/real_env_steps": spec.steps},
                    checkpoint_config=tune.CheckpointConfig(
                        checkpoint_frequency=spec.checkpoint_every, checkpoint_at_end=True,
                        num_to_keep=2),
                    failure_config=tune.FailureConfig(max_failures=spec.max_failures),
                    callbacks=[callback, archiver], progress_reporter=progress_reporter(spec),
                    verbose=verbose),
            )
        t0 = time.perf_counter()
        grid = tuner.fit()
        wall = time.perf_counter() - t0
        _report(spec, exp_dir, grid, wall, callback, resume_hint)
    finally:
        if started:
            ray.shutdown()
    return exp_dir


def _restored_callbacks(tuner: Any) -> list:
    """The callbacks list a restored Tuner will run with (what ``tuner.pkl`` saved); the
    list itself, so that appending to it adds a callback (a Ray Client tuner has no local
    state: a detached empty list)."""
    run_config = getattr(getattr(tuner, "_local_tuner", None), "_run_config", None)
    if run_config is None:
        print("[tte] warning: no local Tuner state: finished trials are archived when the "
              "sweep ends", flush=True)
        return []
    if run_config.callbacks is None:
        run_config.callbacks = []
    return run_config.callbacks


def _report(spec: SweepSpec, exp_dir: Path, grid: Any, wall_s: float, callback: Any,
            resume_hint: str | None = None) -> None:
    """Print a one-paragraph outcome; how to resume if not everything finished."""
    states: dict[str, int] = {}
    for r in grid:
        state = "ERROR" if r.error else ("TERMINATED" if _finished(r, spec) else "UNFINISHED")
        states[state] = states.get(state, 0) + 1
    line = ", ".join(f"{n} {s.lower()}" for s, n in sorted(states.items()))
    print(f"[tte] sweep {spec.name} [{spec.scale}]: {line} in {wall_s:.0f}s ({exp_dir})",
          flush=True)
    if states.get("TERMINATED", 0) != len(grid):
        if callback is not None:
            callback.mark_interrupted()
        hint = resume_hint or (f"make sweep EXP={spec.name} SCALE={spec.scale} RESUME=1 "
                               f"(or tte sweep {spec.name} --scale {spec.scale} --resume)")
        print(f"[tte] resume with: {hint}", file=sys.stderr, flush=True)
        raise SweepInterrupted(f"sweep {spec.name} did not finish: {line}", exp_dir)


def _finished(result: Any, spec: SweepSpec) -> bool:
    metrics = result.metrics or {}
    steps = (metrics.get("tte") or {}).get("real_env_steps", metrics.get("tte/real_env_steps"))
    return steps is not None and steps >= spec.steps


class SweepInterrupted(RuntimeError):
    """The sweep stopped before every trial finished (Ctrl-C or errored trials);
    ``exp_dir`` is its Tune experiment directory."""

    def __init__(self, message: str, exp_dir: Path | None = None) -> None:
        super().__init__(message)
        self.exp_dir = exp_dir
