"""Run a sweep with Ray Tune: one trial per grid point, MLflow tracking, resumable.

Ray: a local instance with the dashboard on http://127.0.0.1:8265 unless
``RAY_ADDRESS`` is set (then this connects to that cluster).  Expensive experts
(``spec.service_experts``: the MPCs) are started once as shared services
(:mod:`tte.platform.run.services`) and reach trials as ``ServiceExpertFactory``; cheap
ones are built inside each trial (``tte.experts.ExpertFactory``).

Storage: ``runs/ray_results/<sweep>/<scale>-<YYYYmmdd-HHMMSS>/`` (``TTE_RUNS_DIR``
replaces ``runs/``; ``TTE_STORAGE_PATH`` replaces ``runs/ray_results``, e.g. an NFS path
mounted on every node of a cluster: resume lists it to find the newest experiment, so it
must be a filesystem path, not ``s3://``).  Each trial uses 1 CPU, checkpoints
every ``spec.checkpoint_every`` iterations and at the end, is retried up to
``spec.max_failures`` times from its last checkpoint, and stops at
``tte/real_env_steps >= spec.steps``.  ``resume=True`` continues an experiment of that
sweep and scale (:func:`tte.platform.run.resume.experiment_to_resume`; Ctrl-C leaves
one): finished trials stay finished, the others continue from their last checkpoint,
errored ones are resumed too. Each trial's archive record
(:mod:`tte.platform.report.archive`) is written as it finishes.  With seed packs
(``spec.seeds_per_trial > 1``, :mod:`tte.sweeps.packs`) a Tune trial trains several seeds
and each member is tracked, archived and counted in the outcome as its own trial.

A trial's MLflow run holds its points up to its last checkpoint (all of them once it
finishes), so a trial resumed from a checkpoint never leaves there what the abandoned
attempt logged after it.  A trial that fails prints one line naming the fault.
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import ray
from ray import tune

from tte.algorithms import methods
from tte.algorithms.defaults import TABLE2, check_overrides
from tte.algorithms.faults import one_line
from tte.algorithms.settings import check_env, check_preact_penalty
from tte.platform.locations import archive_root, results_dir, sweep_root
from tte.platform.run import tune_compat
from tte.platform.run.grid import (
    param_space,
    parent_params,
    parent_tags,
    progress_reporter,
    trial_dirname,
    trial_name,
)
from tte.platform.run.ray_init import init_ray, start_services
from tte.platform.run.resume import (
    experiment_to_resume,
    load_saved_spec,
    save_spec,
    saved_trial_order,
)
from tte.platform.run.services import service_metrics
from tte.platform.run.trainables import FAULT_FILE, TTETrainable
from tte.platform.track.callback import MLflowTrackingCallback
from tte.platform.track.store import MEMBER_FAILED, MEMBERS_KEY, PACK_KEY, default_tracking_uri
from tte.sweeps import packs
from tte.sweeps.spec import SweepError, SweepSpec


class ArchiveFinishedCallback(tune.Callback):
    """Tune callback: write a trial's archive record (:mod:`tte.platform.report.archive`) as
    soon as it finishes, not only when the sweep ends, so that a hard kill or a lost machine
    later loses no finished trial. Reads the MLflow store, so it goes after
    :class:`~tte.platform.track.callback.MLflowTrackingCallback` (which logs each result before Tune calls
    ``on_trial_complete``). A failure is a warning: the sweep goes on.

    With ``held_out_episodes`` > 0 the finished trial's final policy (each member of a seed
    pack) is then evaluated on that many shared episodes, its expert on the same ones
    (:func:`tte.platform.report.evaluate.evaluate`), into ``evaluation.json`` beside the
    archive, so that the held-out comparison does not depend on checkpoints, which stay in
    the git-ignored ``runs/``.  With ``skipmap_episodes`` > 0 it is also rolled out with its
    expert for Fig. 4 (:func:`tte.platform.report.skipmap.skipmap`), added to the sweep's
    ``skip_map.json`` and figure."""

    def __init__(self, sweep: str, scale: str, experiment_dir: str | Path,
                 tracking_uri: str | None = None, held_out_episodes: int = 0,
                 skipmap_episodes: int = 0) -> None:
        self.sweep, self.scale = sweep, scale
        self.experiment_dir = str(experiment_dir)
        self.tracking_uri = tracking_uri
        self.held_out_episodes = held_out_episodes
        self.skipmap_episodes = skipmap_episodes

    def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
        try:
            from tte.platform.report.load import save_tracked

            written = save_tracked(self.sweep, self.scale, self.experiment_dir,
                                           self.tracking_uri)
        except Exception as exc:  # noqa: BLE001 - archiving must never stop the sweep
            print(f"[tte] warning: {trial} finished but was not archived: {exc}",
                  file=sys.stderr, flush=True)
        else:
            for path in written:
                print(f"[tte] finished trial archived: {path}", flush=True)
        if getattr(self, "held_out_episodes", 0):  # a callback restored from an older run: 0
            self.evaluate_held_out(trial)
        if getattr(self, "skipmap_episodes", 0):
            self.add_to_skipmap(trial)

    @staticmethod
    def finished_agents(trial: Any) -> list[str] | None:
        """The trial names of a seed pack's members that did not fail (None: a single-seed
        trial, whose one agent finished since Tune completed it)."""
        members = (getattr(trial, "config", None) or {}).get("tte", {}).get(MEMBERS_KEY)
        if not members:
            return None
        status = {int(m.get("seed", -1)): m.get("status")
                  for m in (getattr(trial, "last_result", None) or {}).get(PACK_KEY, [])}
        return [m["name"] for m in members if status.get(int(m["seed"])) != MEMBER_FAILED]

    @property
    def out_dir(self) -> Path:
        """The sweep's :func:`~tte.platform.locations.results_dir` under the archive's root."""
        return results_dir(self.sweep, self.scale, root=archive_root())

    def add_to_skipmap(self, trial: Any) -> list[Path]:
        """Fig. 4's rollouts of ``trial`` added to the sweep's skip map; a warning on failure."""
        from tte.platform.report.skipmap import skipmap

        print(f"[tte] skip map of {trial}: {self.skipmap_episodes} episodes with its expert", flush=True)
        try:
            return skipmap([str(trial.path)], out_dir=self.out_dir, episodes=self.skipmap_episodes,
                           keep_earlier=True, only=self.finished_agents(trial))
        except Exception as exc:  # noqa: BLE001 - the trial is archived; the sweep goes on
            print(f"[tte] warning: skip map of {trial} failed: {exc}; add it with: "
                  f"tte skipmap {trial.path} --episodes {self.skipmap_episodes} --out {self.out_dir} "
                  "--keep-earlier",
                  file=sys.stderr, flush=True)
            return []

    def evaluate_held_out(self, trial: Any) -> Path | None:
        """The held-out evaluation of ``trial`` (its final checkpoint); a warning on failure."""
        from tte.platform.report.evaluate import evaluate

        print(f"[tte] held-out evaluation of {trial}: {self.held_out_episodes} episodes, "
              "its expert on the same episodes", flush=True)
        try:
            return evaluate([str(trial.path)], episodes=self.held_out_episodes,
                            out_dir=self.out_dir, with_experts=True, reuse_experts=True,
                            only=self.finished_agents(trial))
        except Exception as exc:  # noqa: BLE001 - the trial is archived; the sweep goes on
            print(f"[tte] warning: held-out evaluation of {trial} failed: {exc}; run it again "
                  f"with: tte evaluate {trial.path} --episodes {self.held_out_episodes} "
                  f"--with-experts --out {self.out_dir}", file=sys.stderr, flush=True)
            return None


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
    # what each finished trial gets (the sweep's YAML now, also for a run resumed from an
    # older spec); nothing for the dry run's synthetic checkpoints
    at_trial_end = {k: getattr(spec, k, 0) if trainable is TTETrainable else 0
                    for k in ("held_out_episodes", "skipmap_episodes")}
    if resume:
        exp_dir = resume_dir or experiment_to_resume(spec, required=True)
        saved = load_saved_spec(exp_dir)
        if [p.name for p in saved.points(include_skipped=True)] \
                != [p.name for p in spec.points(include_skipped=True)] or saved.steps != spec.steps \
                or packs.pack_size(saved) != packs.pack_size(spec):
            print(f"[tte] resuming {exp_dir.name} with its own grid ({packs.describe(saved)})",
                  flush=True)
        if saved.service_expert_names() and not spec.service_expert_names():
            print(f"[tte] resuming {exp_dir.name} with the hosting it started with: "
                  f"{', '.join(saved.service_expert_names())} as shared services", flush=True)
        spec = saved
    else:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        exp_dir = sweep_root(spec.name) / f"{spec.scale}-{stamp}"
        while exp_dir.exists():  # two starts in one second
            time.sleep(1.0)
            exp_dir = sweep_root(spec.name) / f"{spec.scale}-{time.strftime('%Y%m%d-%H%M%S')}"
    if trainable is TTETrainable:  # a bad setting or env fails here, not in every trial
        check_inputs(spec)
    print(f"[tte] {packs.describe(spec)}", flush=True)
    print(f"[tte] Tune experiment: {exp_dir}", flush=True)

    os.environ["RAY_AIR_NEW_OUTPUT"] = "0"  # the new output engine ignores CLIReporter
    restoring = resume and tune.Tuner.can_restore(str(exp_dir))
    service_cpus = 0
    if services:
        n_services = len(spec.service_expert_names()) * spec.service_replicas
        service_cpus = math.ceil(n_services * spec.service_num_cpus)
    if restoring and max_concurrent:
        if tune_compat.set_saved_max_concurrent(exp_dir, max_concurrent):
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
    tracking_uri = tracking_uri or default_tracking_uri()
    try:
        gpus = getattr(spec, "gpus_per_trial", 0)
        if started and gpus > ray.cluster_resources().get("GPU", 0):  # else Tune waits forever
            raise SweepError(f"--gpus-per-trial {gpus:g}: this machine's Ray has "
                             f"{ray.cluster_resources().get('GPU', 0):g} GPU(s)")
        if services:
            start_services(spec)
        resources = tune.with_resources(trainable, {"cpu": 1, **({"gpu": gpus} if gpus else {})})
        if restoring:
            for fault in exp_dir.glob(f"*/{FAULT_FILE}"):  # faults of the last run: run again
                fault.unlink()
            tuner = _restore(exp_dir, resources, spec)
            callback = next((cb for cb in tune_compat.restored_callbacks(tuner) or []
                             if isinstance(cb, MLflowTrackingCallback)), None)
            if callback is not None:
                callback.checkpointed_only = True
            for archiver in tune_compat.restored_callbacks(tuner) or []:
                if isinstance(archiver, ArchiveFinishedCallback):
                    vars(archiver).update(at_trial_end)
        else:
            if not resume:
                save_spec(spec, exp_dir, parent_params(spec))
            callback = MLflowTrackingCallback(
                experiment_name=spec.name, experiment_dir=str(exp_dir), run_name=exp_dir.name,
                parent_params=parent_params(spec), parent_tags=parent_tags(spec),
                tracking_uri=tracking_uri, service_metrics=service_metrics,
                checkpointed_only=True)
            archiver = ArchiveFinishedCallback(spec.name, spec.scale, exp_dir, tracking_uri,
                                               **at_trial_end)
            tuner = tune.Tuner(
                resources,
                param_space=param_space(spec),
                tune_config=tune.TuneConfig(
                    num_samples=1, max_concurrent_trials=max_concurrent,
                    trial_name_creator=trial_name, trial_dirname_creator=trial_dirname),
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
        with tune_compat.one_line_faults():
            grid = tuner.fit()
        wall = time.perf_counter() - t0
        _report(spec, exp_dir, grid, wall, callback, resume_hint)
    finally:
        if started:
            ray.shutdown()
    return exp_dir


def check_inputs(spec: SweepSpec) -> None:
    """What the trials need from ``spec`` beyond its grid's own checks, before Ray starts:
    valid learner overrides, a learner that takes what seed packs and GPUs pass it
    (``member_seeds``, ``device``), a CUDA device for ``--gpus-per-trial`` (on this machine,
    unless ``RAY_ADDRESS`` names a cluster), and envs that build with the spaces the skip MDP needs;
    :class:`SweepError` (one line) otherwise."""
    try:
        checked = check_overrides(spec.overrides)
    except ValueError as exc:
        raise SweepError(f"sweep {spec.name!r}: override {exc}") from None
    for point in spec.points():  # the overrides against each method's own options
        try:
            replace(TABLE2, **{**checked, "actor_critic": point.learner_options()["actor_critic"]}
                    ).validate()
        except ValueError as exc:
            raise SweepError(f"sweep {spec.name!r}: {point.method}: {exc} (override "
                             "actor_critic=separate too, or --methods without it)") from None
        try:
            check_preact_penalty(methods.get(point.method), float(checked.get("actor_preact_penalty", 0.0)))
        except ValueError as exc:
            raise SweepError(f"sweep {spec.name!r}: {exc} (--methods without it)") from None
    needs = [(keyword, option) for keyword, option, used in (
        ("member_seeds", "seed packs (--pack-seeds)", packs.pack_size(spec) > 1),
        ("device", "--gpus-per-trial", getattr(spec, "gpus_per_trial", 0) > 0)) if used]
    for keyword, option in needs:
        if not learner_takes(keyword):
            raise SweepError(f"sweep {spec.name!r}: {option} needs build_config(..., "
                             f"{keyword}=...), which this learner does not take")
    if getattr(spec, "gpus_per_trial", 0) > 0 and not os.environ.get("RAY_ADDRESS") and not cuda_available():
        raise SweepError(f"sweep {spec.name!r}: --gpus-per-trial needs a CUDA device, and torch "
                         "sees none on this machine (set RAY_ADDRESS to run on a cluster that has one)")
    for env in {id(e): e for e in spec.envs}.values():
        try:
            check_env(env)
        except ValueError as exc:
            raise SweepError(f"sweep {spec.name!r}: {exc}") from None


def cuda_available() -> bool:
    """Whether torch sees a CUDA device on this machine (the trials' learners update there)."""
    import torch

    return bool(torch.cuda.is_available())


def learner_takes(keyword: str) -> bool:
    """Whether :func:`tte.algorithms.build_config` takes ``keyword`` (a parameter of its own
    or a learner setting of :mod:`tte.algorithms.defaults`)."""
    import inspect

    from tte.algorithms import build_config
    from tte.algorithms.defaults import TABLE2

    return keyword in inspect.signature(build_config).parameters or hasattr(TABLE2, keyword)


def _restore(exp_dir: Path, trainable: Any, spec: SweepSpec) -> Any:
    """The Tuner of experiment ``exp_dir`` restored, with its saved callbacks (MLflow
    tracking, archiving).  ``param_space`` again: trials created after the restore get
    their objects (the expert factories) instead of Tune's placeholders."""
    try:
        return tune.Tuner.restore(str(exp_dir), trainable=trainable,
                                  param_space=param_space(spec, saved_trial_order(exp_dir)),
                                  resume_errored=True, restart_errored=False)
    except (ModuleNotFoundError, AttributeError) as exc:  # tuner.pkl names what is not here
        raise SweepError(f"cannot resume {exp_dir}: its saved Tune state needs {exc}; start "
                         "a new run (without --resume, or move the experiment away)") from None


def _report(spec: SweepSpec, exp_dir: Path, grid: Any, wall_s: float, callback: Any,
            resume_hint: str | None = None) -> None:
    """Print a one-paragraph outcome, counting a seed pack's members as the trials they
    stand for; how to resume if not everything finished."""
    states: dict[str, int] = {}
    outcomes = [o for r in grid for o in _outcomes(r, spec)]
    for name, state, error in outcomes:
        states[state] = states.get(state, 0) + 1
        if error:
            print(f"[tte] trial {name} failed: {error}", file=sys.stderr, flush=True)
    line = ", ".join(f"{n} {s.lower()}" for s, n in sorted(states.items()))
    print(f"[tte] sweep {spec.name} [{spec.scale}]: {line} in {wall_s:.0f}s ({exp_dir})",
          flush=True)
    if states.get("TERMINATED", 0) != len(outcomes):
        if callback is not None:
            callback.mark_interrupted()
        hint = resume_hint or (f"make sweep EXP={spec.name} SCALE={spec.scale} RESUME=1 "
                               f"(or tte sweep {spec.name} --scale {spec.scale} --resume)")
        print(f"[tte] resume with: {hint}", file=sys.stderr, flush=True)
        raise SweepInterrupted(f"sweep {spec.name} did not finish: {line}", exp_dir)


def _outcomes(result: Any, spec: SweepSpec) -> list[tuple[str, str, str | None]]:
    """``(trial name, TERMINATED | UNFINISHED | ERROR, one-line error)`` of a Tune trial's
    result, or of each member of a seed pack's (a member that failed while the pack went
    on is an ERROR of its own)."""
    tte = (result.config or {}).get("tte") or {}
    error = one_line(result.error) if result.error else None
    metrics = result.metrics or {}
    if not tte.get(MEMBERS_KEY):
        name = tte.get("name") or Path(result.path).name
        state = "ERROR" if error else ("TERMINATED" if _finished(metrics.get("tte") or {},
                                                                 metrics, spec) else "UNFINISHED")
        return [(name, state, error)]
    reported = {m.get("seed"): m for m in metrics.get(PACK_KEY) or []}
    out = []
    for member in tte[MEMBERS_KEY]:
        mine = reported.get(member["seed"], {})
        own = mine.get("error") if mine.get("status") == MEMBER_FAILED else None
        if error or own:
            out.append((member["name"], "ERROR", own or error))
        else:
            done = _finished(mine, {}, spec)
            out.append((member["name"], "TERMINATED" if done else "UNFINISHED", None))
    return out


def _finished(tte: dict, metrics: dict, spec: SweepSpec) -> bool:
    steps = tte.get("real_env_steps", metrics.get("tte/real_env_steps"))
    return steps is not None and steps >= spec.steps


class SweepInterrupted(RuntimeError):
    """The sweep stopped before every trial finished (Ctrl-C or errored trials);
    ``exp_dir`` is its Tune experiment directory."""

    def __init__(self, message: str, exp_dir: Path | None = None) -> None:
        super().__init__(message)
        self.exp_dir = exp_dir
