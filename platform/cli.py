"""The ``tte`` command: ``sweep``, ``plot``, ``mlflow-ui``, ``list``, ``skipmap``, ``evaluate``.

    tte sweep cartpole --scale smoke [--seeds 3] [--steps 5000] [--resume] [--dry-run]
    tte sweep cartpole --scale paper --seeds 3 --resume-or-start   # re-run to continue
    tte sweep cartpole --scale paper --pack-seeds 5   # 5 seeds trained together per trial
    tte plot cartpole                    # results/cartpole/*.png + summary.md from MLflow
    tte mlflow-ui [--sweep cartpole]     # http://127.0.0.1:5000 on the SQLite store
    tte list                             # sweeps, scales and their grids
    tte skipmap half                     # Fig. 4: skip lengths along trajectories
    tte evaluate cartpole --episodes 20  # trained agents alone, on more episodes

Bad input (unknown sweep/scale/method, malformed definition, non-integer seeds) gives
one line on stderr and exit code 2, before anything (Ray, MLflow) starts.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

DRY_RUN_SUFFIX = "-dry-run"  # `tte sweep X --dry-run` runs as sweep "X-dry-run"


class UsageError(Exception):
    """Bad input: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, not usage + message
        raise UsageError(message)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _csv(text: str) -> list[str]:
    """``"a, b,"`` -> ``["a", "b"]``."""
    return [item.strip() for item in text.split(",") if item.strip()]


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="tte", description="trust-the-expert experiment platform")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("sweep", help="run a sweep with Ray Tune (tracked in MLflow)")
    s.add_argument("name", help="a built-in sweep (tte list) or a path to a .yaml definition")
    s.add_argument("--scale", default="smoke", help="paper | smoke (default smoke)")
    s.add_argument("--seeds", type=_positive_int, help="number of seeds (overrides the scale)")
    s.add_argument("--steps", type=_positive_int, help="real env steps per trial")
    s.add_argument("--pack-seeds", type=_positive_int, metavar="K",
                   help="train K seeds of each configuration together in one trial (a seed "
                        "pack; each seed is still its own MLflow run and archive record); "
                        "default: the scale's seeds_per_trial, else 1")
    s.add_argument("--gpus-per-trial", type=_positive_float, metavar="G",
                   help="GPUs Tune gives each trial (fractions share one); the learner then "
                        "updates on the GPU (build_config(device='cuda'))")
    s.add_argument("--methods", help="comma-separated methods replacing the grid's")
    s.add_argument("--experts", help="comma-separated experts replacing the grid's")
    s.add_argument("--betas", help="comma-separated beta schedules replacing the grid's")
    s.add_argument("--envs", help="comma-separated envs replacing the grid's")
    s.add_argument("--cells", help="comma-separated degradation cells replacing the grid's, "
                   "KIND:SIGMA or none, e.g. none,bias:0.25,mismatch:0.3 (the degrade sweep)")
    s.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="a learner setting for every trial (repeatable; VALUE is read as YAML), "
                        "e.g. --override bf16_autocast=true; a trial's params record it")
    s.add_argument("--resume", action="store_true",
                   help="continue the interrupted run of this grid (else the most recently "
                        "active run of the sweep and scale, with its own grid)")
    s.add_argument("--resume-or-start", action="store_true",
                   help="continue the most recently active run of this sweep, scale, grid and "
                        "trial settings if there is one, else start; either way, trials the "
                        "archive (results/<sweep>/trials/) holds as finished are not run again")
    s.add_argument("--dry-run", action="store_true",
                   help="a synthetic stand-in learner: checks Ray/Tune/MLflow/plots in seconds "
                        f"(written as sweep <name>{DRY_RUN_SUFFIX})")
    s.add_argument("--in-process-experts", action="store_true",
                   help="build each trial's experts inside the trial instead of querying the "
                        "sweep's shared Ray services (the MPCs): the same actions without a "
                        "round trip per query, faster where trials and services share a few "
                        "cores; a resumed run keeps the hosting it started with")
    s.add_argument("--max-concurrent", type=_positive_int, help="trials at once (default: CPUs)")
    s.add_argument("--no-dashboard", action="store_true", help="start local Ray without it")

    pl = sub.add_parser("plot", help="figures and summary.md from the tracked runs")
    pl.add_argument("name", help="sweep name (the MLflow experiment)")
    pl.add_argument("--scale", help="only runs of this scale (default: the most recently active run)")
    pl.add_argument("--run-id", help="a specific parent run")
    pl.add_argument("--out", help="output directory (default results/<name>)")
    pl.add_argument("--threshold", type=float, help="return threshold instead of the sweep's")
    pl.add_argument("--finished-only", action="store_true",
                    help="leave out trials that have not run their full budget yet")
    pl.add_argument("--include", action="append", default=[], metavar="SWEEP",
                    help="also draw another sweep's trials that ran the same setting (method, "
                         "expert, env, budget, evaluation; any seed and β schedule) (e.g. `tte plot beta --include cartpole` adds the paper "
                         "schedule, which is Ours there); repeatable")

    ui = sub.add_parser("mlflow-ui", help="serve the MLflow UI on the tracking store")
    ui.add_argument("--host", default="127.0.0.1")
    ui.add_argument("--port", type=_positive_int, default=5000)
    ui.add_argument("--workers", type=_positive_int, default=1,
                    help="server worker processes (default 1: enough for one user)")
    ui.add_argument("--sweep", help="the sweep whose experiment to open (default: the most "
                                    "recently active one)")

    sub.add_parser("list", help="the sweeps, their scales and grids")

    sm = sub.add_parser("skipmap", help="Fig. 4: chosen skip lengths along trajectories")
    sm.add_argument("targets", nargs="+", help="a sweep name (its most recently active run) or trial/checkpoint dirs")
    sm.add_argument("--episodes", type=_positive_int, default=5, help="episodes per agent (default 5)")
    sm.add_argument("--env", help="env name (default: from the trial's params.json)")
    sm.add_argument("--expert", help="expert name (default: from the trial's params.json)")
    sm.add_argument("--scale", help="with a sweep name: its newest run at this scale")
    sm.add_argument("--out", help="output directory (default results/<sweep>)")
    sm.add_argument("--keep-earlier", action="store_true",
                    help="keep the agents of the existing skip_map.json that these targets do not replace")

    ev = sub.add_parser("evaluate", help="trained agents without the expert, on N seeded episodes")
    ev.add_argument("targets", nargs="+", help="a sweep name (its most recently active run) or trial/checkpoint dirs")
    ev.add_argument("--episodes", type=_positive_int, default=20, help="episodes per agent (default 20)")
    ev.add_argument("--seed", type=int, default=10_000, help="seed of the first episode (default 10000)")
    ev.add_argument("--env", help="env name (default: from the trial's params.json)")
    ev.add_argument("--scale", help="with a sweep name: its newest run at this scale")
    ev.add_argument("--out", help="output directory (default results/<sweep>)")
    ev.add_argument("--with-experts", action="store_true",
                    help="also run each trial's expert alone on the same episodes")
    return p


def sweep_spec(args: argparse.Namespace) -> Any:
    """The :class:`~tte.sweeps.SweepSpec` that ``tte sweep`` args name (axes replaced)."""
    from dataclasses import replace

    import tte.sweeps as sweeps

    spec = sweeps.load(args.name, args.scale, seeds=args.seeds, steps=args.steps,
                       seeds_per_trial=getattr(args, "pack_seeds", None))
    axes = {"methods": args.methods, "experts": args.experts, "beta_schedules": args.betas,
            "envs": args.envs}
    chosen: dict[str, Any] = {axis: _csv(text) for axis, text in axes.items() if text}
    if getattr(args, "cells", None):
        from tte.sweeps.definitions import parse_cells

        chosen["degrade"] = parse_cells(args.cells)
    if args.override:
        chosen["overrides"] = {**spec.overrides, **dict(map(_override, args.override))}
    if getattr(args, "gpus_per_trial", None):
        chosen["gpus_per_trial"] = args.gpus_per_trial
    if getattr(args, "in_process_experts", False):
        chosen["service_experts"] = []
    return replace(spec, **chosen) if chosen else spec  # replace() validates again


def _override(text: str) -> tuple[str, Any]:
    """``"key=value"`` -> ``(key, value)``: a learner setting, its value read as YAML and
    converted to the type of the setting's default (``1e-3`` for a float is 0.001)."""
    import yaml

    from tte.algorithms.defaults import check_overrides  # pure: no Ray, no RLlib

    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise UsageError(f"--override {text!r}: expected KEY=VALUE")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        raise UsageError(f"--override {text!r}: VALUE is not YAML") from None
    try:
        return key, check_overrides({key: value})[key]
    except ValueError as exc:
        raise UsageError(f"--override {exc}") from None


def resume_command(args: argparse.Namespace) -> str:
    """How to continue the sweep ``args`` started: the same grid flags with ``--resume``,
    as a ``make sweep`` line (not for a dry run, which make has no flag for) and a ``tte``
    line, e.g. ``make sweep EXP=lunarlander SCALE=paper METHODS=td3 RESUME=1 (or tte sweep
    lunarlander --scale paper --methods td3 --resume)``."""
    grid = [("seeds", "SEEDS"), ("steps", "STEPS"), ("pack_seeds", "PACK"), ("gpus_per_trial", "GPUS"),
            ("methods", "METHODS"), ("experts", "EXPERTS"), ("betas", "BETAS"), ("envs", "ENVS"), ("cells", "CELLS")]
    tte = ["tte", "sweep", args.name, "--scale", args.scale]
    make = ["make", "sweep", f"EXP={args.name}", f"SCALE={args.scale}"]
    for flag, var in grid:
        value = getattr(args, flag, None)
        if isinstance(value, str):  # a comma-separated list: without spaces, one make word
            value = ",".join(_csv(value))
        if value is not None:
            tte += [f"--{flag.replace('_', '-')}", str(value)]
            make.append(f"{var}={value}")
    for item in args.override:
        tte += ["--override", item]
    if args.override:
        make.append(f"OVERRIDES={' '.join(args.override)}")
    if args.max_concurrent:
        tte += ["--max-concurrent", str(args.max_concurrent)]
    on_flags = (("--in-process-experts", getattr(args, "in_process_experts", False)),
                ("--dry-run", args.dry_run), ("--no-dashboard", args.no_dashboard))
    tte += [flag for flag, on in on_flags if on] + ["--resume"]
    if getattr(args, "in_process_experts", False):
        make.append("IN_PROCESS=1")
    line = shlex.join(tte)
    return line if args.dry_run else f"{shlex.join(make + ['RESUME=1'])} (or {line})"


def cmd_sweep(args: argparse.Namespace) -> int:
    from dataclasses import replace

    import tte.sweeps as sweeps

    spec = sweep_spec(args)
    if args.dry_run:  # its synthetic results must never mix with (or resume as) real ones
        spec = replace(spec, name=f"{spec.name}{DRY_RUN_SUFFIX}")
        print(f"[tte] dry run: writes to sweep {spec.name!r} (Tune dir and MLflow experiment)",
              flush=True)
    if args.resume_or_start:
        spec = replace(spec, skip=_skip_archived(spec))
        if not spec.points():
            from tte.platform.locations import archive_root

            print(f"[tte] all {len(spec.skip)} trials of {spec.name} [{spec.scale}] finished "
                  f"earlier (archived in {archive_root()}/*/trials/{spec.scale}/): nothing to "
                  "run", flush=True)
            return 0
    from tte.platform.locations import latest_experiment
    from tte.platform.run.ray_init import RayStartError
    from tte.platform.run.resume import experiment_to_resume
    from tte.platform.run.runner import (  # imports Ray; starts nothing
        SweepInterrupted,
        run_sweep,
    )
    from tte.platform.run.trainables import SyntheticTrainable
    from tte.platform.run.tune_compat import every_trial_terminated

    if args.resume and args.resume_or_start:
        raise sweeps.SweepError("--resume and --resume-or-start exclude each other: --resume "
                                "continues a run or fails, --resume-or-start starts one if none")
    existing = None
    if args.resume or args.resume_or_start:  # --resume: else the most recently active run
        existing = experiment_to_resume(spec, any_grid=args.resume, required=args.resume)
    if args.resume_or_start and existing is not None and every_trial_terminated(existing):
        # e.g. a seed pack whose member failed while the others finished: a restore would
        # run nothing, so the trials the archive lacks run again in a new run
        print(f"[tte] {existing.name} ran every trial to its end: starting a new run for the "
              f"{len(spec.points())} trial(s) the archive does not hold as finished", flush=True)
        existing = None
    elif args.resume_or_start and existing is None \
            and latest_experiment(spec.name, spec.scale) is not None:
        print(f"[tte] no run of {spec.name} [{spec.scale}] has this grid and budget: "
              "starting a new run", flush=True)

    exp_dir = existing
    try:
        exp_dir = run_sweep(spec, resume=existing is not None, resume_dir=existing,
                            trainable=SyntheticTrainable if args.dry_run else None,
                            dashboard=not args.no_dashboard, max_concurrent=args.max_concurrent,
                            resume_hint=resume_command(args))
    except SweepInterrupted as exc:
        exp_dir = exc.exp_dir
        print(f"tte: {exc}", file=sys.stderr)
        return 1
    except RayStartError as exc:  # the machine, not the user's input: exit 1, not 2
        print(f"tte: error: {exc}", file=sys.stderr)
        return 1
    finally:
        _archive_tracked(spec, exp_dir)
    return 0


def _archive_dir(spec: Any) -> Any:
    from tte.platform.report import archive

    return archive.trials_dir(spec.name, spec.scale)


def _skip_archived(spec: Any) -> tuple[str, ...]:
    """Names of ``spec``'s trials that the archive holds as finished, in this sweep or
    another at the same scale (same setting); another sweep's records are copied into
    this one's archive, so that its plots show them."""
    from tte.platform.report import archive

    dry = spec.name.endswith(DRY_RUN_SUFFIX)  # a dry run's synthetic trials never stand for real ones
    runs = archive.load_all(spec.scale, among=lambda sweep: sweep.endswith(DRY_RUN_SUFFIX) == dry)
    done = archive.finished_elsewhere(spec.points(include_skipped=True), runs)
    other = [r for r in done.values() if r.get("sweep") != spec.name]
    if other and archive.adopt(other, spec.name, spec.scale):
        where = ", ".join(f"{r.name} (sweep {r.get('sweep')})" for r in other)
        print(f"[tte] finished under another sweep with the same setting, not run again: {where}",
              flush=True)
    return tuple(done)


def _archive_tracked(spec: Any, exp_dir: Any = None) -> None:
    """Archive the finished trials of the tracked run of Tune experiment ``exp_dir`` (by
    default the sweep's most recently active one) that the sweep did not archive as they
    finished; a warning if that fails."""
    from tte.platform.report.load import save_tracked

    try:
        written = save_tracked(spec.name, spec.scale, exp_dir)
    except Exception as exc:  # noqa: BLE001 - runs in a finally: never hide the sweep's own error
        print(f"[tte] warning: finished trials not archived: {exc}", file=sys.stderr, flush=True)
        return
    if written:
        print(f"[tte] {len(written)} finished trial(s) archived in {_archive_dir(spec)}",
              flush=True)


def cmd_plot(args: argparse.Namespace) -> int:
    from tte.platform.report.plot import plot_sweep

    written = plot_sweep(args.name, scale=args.scale, run_id=args.run_id, out_dir=args.out,
                         threshold=args.threshold, finished_only=args.finished_only,
                         include=args.include)
    for path in written:
        print(path)
    return 0


def cmd_mlflow_ui(args: argparse.Namespace) -> int:
    from tte.platform.track.ui import serve

    return serve(args.host, args.port, workers=args.workers, sweep=args.sweep)


def cmd_list(args: argparse.Namespace) -> int:
    import tte.sweeps as sweeps
    from tte.sweeps.packs import describe

    for name in sweeps.names():
        first = True
        for scale in sweeps.scales(name):
            spec = sweeps.load(name, scale)
            if first:
                print(f"{name}: {spec.description}")
                first = False
            print(f"  {describe(spec)}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from tte.platform.report.evaluate import evaluate

    print(evaluate(args.targets, episodes=args.episodes, seed=args.seed, scale=args.scale,
                   env=args.env, out_dir=args.out, with_experts=args.with_experts))
    return 0


def cmd_skipmap(args: argparse.Namespace) -> int:
    from tte.platform.report.skipmap import skipmap

    for path in skipmap(args.targets, out_dir=args.out, episodes=args.episodes, env=args.env,
                        expert=args.expert, scale=args.scale, keep_earlier=args.keep_earlier):
        print(path)
    return 0


COMMANDS = {"sweep": cmd_sweep, "plot": cmd_plot, "mlflow-ui": cmd_mlflow_ui, "list": cmd_list,
            "skipmap": cmd_skipmap, "evaluate": cmd_evaluate}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``tte`` and ``python -m tte.platform.cli``; returns the exit code."""
    from tte.platform.report.data import PlotError
    from tte.sweeps.spec import SweepError

    try:
        args = build_parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except (UsageError, SweepError, PlotError) as exc:
        print(f"tte: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tte: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
