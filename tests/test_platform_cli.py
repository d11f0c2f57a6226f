"""The ``tte`` command: bad input gives one stderr line and exit code 2, starting nothing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tte.sweeps import SweepError

REPO = Path(__file__).resolve().parents[1]

BAD = {
    "unknown sweep": (["sweep", "nope"], "unknown sweep 'nope'"),
    "bad scale": (["sweep", "cartpole", "--scale", "huge"], "no scale 'huge'"),
    "non-integer seeds": (["sweep", "cartpole", "--seeds", "two"], "must be a positive integer"),
    "zero seeds": (["sweep", "cartpole", "--seeds", "0"], "must be a positive integer"),
    "non-integer steps": (["sweep", "cartpole", "--steps", "1e3"], "must be a positive integer"),
    "unknown method": (["sweep", "cartpole", "--methods", "ours,sac"], "unknown method 'sac'"),
    "unknown expert": (["sweep", "half", "--experts", "half,oracle"], "unknown expert 'oracle'"),
    "unknown beta schedule": (["sweep", "beta", "--betas", "cosine"], "unknown beta schedule"),
    "malformed definition": (["sweep", "{bad_yaml}"], "unknown expert 'oracle'"),
    "missing definition": (["sweep", "{tmp}/absent.yaml"], "does not exist"),
    "bad override in a definition": (["sweep", "{bad_override}", "--no-dashboard"],
                                     "override skip_target must be one of eq4, critic"),
    "bad beta horizon in a definition": (["sweep", "{bad_horizon}", "--no-dashboard"],
                                         "beta_horizon must be a positive integer"),
    "bad beta floor in a definition": (["sweep", "{bad_floor}", "--no-dashboard"],
                                       "give a beta outside [0, 1]"),
    "bad JSRL window": (["sweep", "degrade", "--methods", "jsrl", "--override", "jsrl_window=0",
                         "--no-dashboard"], "jsrl_window must be positive"),
    "bad JSRL cadence": (["sweep", "degrade", "--methods", "jsrl", "--override",
                          "jsrl_eval_interval=-5", "--no-dashboard"],
                         "jsrl_eval_interval must be positive"),
    "bad residual scale": (["sweep", "degrade", "--methods", "residual", "--override",
                            "residual_scale=0", "--no-dashboard"], "residual_scale must be positive"),
    "negative actor penalty": (["sweep", "cartpole", "--override", "actor_preact_penalty=-0.1",
                                "--no-dashboard"], "actor_preact_penalty must be >= 0"),
    "actor penalty for DAgger": (["sweep", "degrade", "--methods", "dagger", "--override",
                                  "actor_preact_penalty=0.01", "--no-dashboard"],
                                 "not to dagger's actor (--methods without it)"),
    "unknown degradation cell": (["sweep", "degrade", "--cells", "none,blur:0.1"],
                                 "unknown degradation kind 'blur'"),
    "degradation cell without its level": (["sweep", "degrade", "--cells", "bias"],
                                           "give the level as bias:SIGMA"),
    "degradation level not a number": (["sweep", "degrade", "--cells", "bias:half"],
                                       "sigma must be a number"),
    "clean expert as a level": (["sweep", "degrade", "--cells", "obs_noise:0"],
                                "list it as the cell none"),
    "nothing to resume": (["sweep", "cartpole", "--resume"], "nothing to resume"),
    "no command": ([], "required"),
    "unknown command": (["fly"], "invalid choice"),
    "plot without a store": (["plot", "nope"], "no MLflow store"),
}

SCRIPT = """
import contextlib, io, json, sys
from tte.platform.cli import main
cases = json.loads(sys.argv[1])
out = {}
for name, argv in cases.items():
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    ray = sys.modules.get("ray")
    out[name] = [rc, err.getvalue(), bool(ray and ray.is_initialized())]
print(json.dumps(out))
"""


def test_bad_inputs_one_line_exit_2_nothing_started(tmp_path):
    definitions = {  # name -> a YAML definition with one mistake
        "bad_yaml": "grid: {method: [ours], expert: [oracle], env: [cartpole]}\n"
                    "scales: {smoke: {steps: 100}}",
        "bad_override": "grid: {method: [td3], env: [cartpole]}\n"
                        "scales: {smoke: {steps: 100, overrides: {skip_target: temporl}}}",
        "bad_horizon": "grid: {method: [td3], env: [cartpole]}\nbeta_horizon: -5\n"
                       "scales: {smoke: {steps: 100}}",
        "bad_floor": "grid: {method: [ours], expert: [mpc], env: [cartpole]}\n"
                     "beta_kwargs: {paper: {floor: 1.5}}\nscales: {smoke: {steps: 100}}",
    }
    paths = {}
    for name, body in definitions.items():
        paths[name] = tmp_path / f"{name}.yaml"
        paths[name].write_text(f"name: {name}\n{body}\n")
    cases = {name: [a.format(tmp=tmp_path, **paths) for a in argv]
             for name, (argv, _) in BAD.items()}
    env = {**os.environ, "TTE_RUNS_DIR": str(tmp_path / "runs"),
           "MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path / 'mlflow.db'}"}
    res = subprocess.run([sys.executable, "-c", SCRIPT, json.dumps(cases)], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stderr[-2000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    for name, (_, message) in BAD.items():
        rc, err, ray_started = got[name]
        assert rc == 2, (name, err)
        assert err.count("\n") == 1 and err.startswith("tte: error: "), (name, err)
        assert message in err, (name, err)
        assert not ray_started, name
    assert not (tmp_path / "runs" / "ray_results").exists()  # no experiment was created


def test_module_entry_point_exit_code():
    res = subprocess.run([sys.executable, "-m", "tte.platform.cli", "sweep", "nope"], cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        res.stderr.strip()] and "unknown sweep 'nope'" in res.stderr
    assert res.stdout == ""


def test_list_shows_every_sweep_and_grid(capsys):
    from tte.platform.cli import main

    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("cartpole", "lunarlander", "beta", "half", "wind"):
        assert f"{name}: " in out
    assert "cartpole [paper]: methods=ours,td3,temporl,ours_o experts=mpc,mpc_mismatched" in out
    assert "-> 60 trials" in out and "-> 12 trials" in out


def test_parser_accepts_the_makefile_arguments():
    from tte.platform.cli import build_parser

    args = build_parser().parse_args(["sweep", "cartpole", "--scale", "smoke", "--seeds", "3",
                                      "--steps", "5000", "--resume"])
    assert (args.name, args.scale, args.seeds, args.steps, args.resume) == \
        ("cartpole", "smoke", 3, 5000, True)
    assert build_parser().parse_args(["mlflow-ui"]).port == 5000


REPRO_TARGETS = ["repro-cartpole", "repro-ablation", "repro-lunarlander", "repro-wind",
                 "repro-beta", "repro-degrade"]


def makefile_recipe(target: str) -> str:
    """The recipe of a Makefile target, its continued lines joined."""
    text = (REPO / "Makefile").read_text()
    return text.split(f"\n{target}:", 1)[1].split("\n\n", 1)[0].replace("\\\n", " ")


@pytest.mark.parametrize("target", ["sweep", "plot", "mlflow-ui", *REPRO_TARGETS])
def test_makefile_targets_call_this_cli(target):
    assert "-m tte.platform.cli" in makefile_recipe(target)


@pytest.mark.parametrize("target", REPRO_TARGETS)
def test_every_repro_target_continues_where_it_stopped(target):
    sweeps = [line for line in makefile_recipe(target).splitlines() if "cli sweep " in line]
    assert sweeps and all("--resume-or-start" in line for line in sweeps), sweeps


def test_resume_or_start_continues_only_the_same_grid():
    import tte.sweeps as sweeps
    from tte.platform.run.resume import same_grid

    three = sweeps.load("cartpole", "paper", seeds=3)
    assert same_grid(three, sweeps.load("cartpole", "paper", seeds=3))
    assert not same_grid(three, sweeps.load("cartpole", "paper", seeds=2))  # other trials
    assert not same_grid(three, sweeps.load("cartpole", "paper", seeds=3, steps=5000))  # budget


LUNAR_NOWIND = ["sweep", "lunarlander", "--scale", "paper", "--seeds", "2", "--steps", "300000",
                "--envs", "lunarlander-nowind"]


@pytest.fixture
def two_runs_side_by_side(tmp_path, monkeypatch):
    """A `--methods ours` run (written last at t=1000 s) and a newer `--methods td3` one."""
    import pickle

    from tte.platform.cli import build_parser, sweep_spec
    from tte.platform.locations import SPEC_FILE

    monkeypatch.setenv("TTE_STORAGE_PATH", str(tmp_path / "ray_results"))
    monkeypatch.setenv("TTE_ARCHIVE_DIR", str(tmp_path / "archive"))
    dirs = {}
    for methods, name, written_at in (("ours", "paper-20261216-193800", 1_000.0),
                                      ("td3", "paper-20261216-194500", 2_000.0)):
        spec = sweep_spec(build_parser().parse_args([*LUNAR_NOWIND, "--methods", methods]))
        d = tmp_path / "ray_results" / "lunarlander" / name
        d.mkdir(parents=True)
        (d / SPEC_FILE).write_bytes(pickle.dumps(spec))
        (d / "experiment_state-x.json").write_text("{}")
        os.utime(d / "experiment_state-x.json", (written_at, written_at))
        dirs[methods] = d
    return dirs


def test_resume_or_start_finds_its_grid_beside_a_newer_run_of_another(two_runs_side_by_side):
    """``--methods ours`` and ``--methods td3`` of one sweep, run side by side: each
    ``--resume-or-start`` continues its own run, not the most recently active one."""
    from tte.platform.cli import build_parser, sweep_spec
    from tte.platform.run.resume import same_grid_experiment

    def spec(methods: str):
        return sweep_spec(build_parser().parse_args([*LUNAR_NOWIND, "--methods", methods]))

    assert same_grid_experiment(spec("ours")) == two_runs_side_by_side["ours"]
    assert same_grid_experiment(spec("td3")) == two_runs_side_by_side["td3"]
    assert same_grid_experiment(spec("ours,td3")) is None
    longer = sweep_spec(build_parser().parse_args([*LUNAR_NOWIND, "--methods", "ours",
                                                   "--override", "learning_starts=500"]))
    assert same_grid_experiment(longer) is None  # another trial setting: another run


def test_sweep_command_resumes_what_its_flags_say(two_runs_side_by_side, monkeypatch, capsys):
    """Which run `tte sweep` continues (if any), and which run's trials it archives."""
    import tte.platform.cli as cli
    import tte.platform.run.runner as runner

    calls: list[tuple[bool, Path | None]] = []
    archived: list[Path | None] = []

    def fake_run_sweep(spec, resume=False, resume_dir=None, **kwargs):
        calls.append((resume, resume_dir))
        return resume_dir or Path("/new/run")

    monkeypatch.setattr(runner, "run_sweep", fake_run_sweep)
    monkeypatch.setattr(cli, "_archive_tracked", lambda spec, exp_dir=None: archived.append(exp_dir))
    ours = [*LUNAR_NOWIND, "--methods", "ours"]
    assert cli.main(ours) == 0  # no flag: a new run, never a resume
    assert calls[-1] == (False, None) and archived[-1] == Path("/new/run")
    assert cli.main([*ours, "--resume-or-start"]) == 0  # its own grid's run, though older
    assert calls[-1] == (True, two_runs_side_by_side["ours"])
    assert archived[-1] == two_runs_side_by_side["ours"]
    assert cli.main([*LUNAR_NOWIND, "--methods", "ours,td3", "--resume-or-start"]) == 0
    assert calls[-1] == (False, None) and "has this grid and budget" in capsys.readouterr().out
    assert cli.main([*LUNAR_NOWIND, "--methods", "ours,td3", "--resume"]) == 0  # newest run
    assert calls[-1] == (True, two_runs_side_by_side["td3"])
    n = len(calls)
    assert cli.main([*ours, "--resume", "--resume-or-start"]) == 2
    assert len(calls) == n and "exclude each other" in capsys.readouterr().err


def test_the_resume_hint_continues_the_run_it_was_printed_for(two_runs_side_by_side, monkeypatch):
    """A stopped sweep prints how to resume it: both the ``tte`` and the ``make`` line must
    repeat its grid flags (``--methods``, ``--envs``, ...), so that a run of one part of a
    sweep, beside another part, resumes itself and not the other."""
    import shlex

    import tte.platform.cli as cli
    import tte.platform.run.runner as runner
    from tte.platform.run.resume import same_grid

    calls: list[tuple[Path | None, str | None]] = []

    def fake_run_sweep(spec, resume=False, resume_dir=None, resume_hint=None, **kwargs):
        calls.append((resume_dir, resume_hint))
        return resume_dir or Path("/new/run")

    monkeypatch.setattr(runner, "run_sweep", fake_run_sweep)
    monkeypatch.setattr(cli, "_archive_tracked", lambda spec, exp_dir=None: None)
    ours = [*LUNAR_NOWIND, "--methods", "ours"]
    assert cli.main([*ours, "--resume-or-start", "--max-concurrent", "1", "--no-dashboard"]) == 0
    tte_args = shlex.split(calls[-1][1].removesuffix(")").split(" (or ")[1])
    assert tte_args[:2] == ["tte", "sweep"] and "--max-concurrent" in tte_args
    assert cli.main(tte_args[1:]) == 0
    assert calls[-1][0] == two_runs_side_by_side["ours"]  # the run it was printed for

    tuned = [*ours, "--override", "learning_starts=500", "--override", "tau=0.01"]
    assert cli.main(tuned) == 0
    make_line = calls[-1][1].split(" (or ")[0]
    make = subprocess.run(["make", "-n", *shlex.split(make_line)[1:]], cwd=REPO,
                          capture_output=True, text=True, check=True).stdout
    (command,) = [line for line in make.splitlines() if "-m tte.platform.cli sweep" in line]
    make_args = shlex.split(command.split("-m tte.platform.cli ", 1)[1])
    assert "--resume" in make_args
    assert same_grid(cli.sweep_spec(cli.build_parser().parse_args(make_args)),
                          cli.sweep_spec(cli.build_parser().parse_args(tuned)))
    assert cli.main([*LUNAR_NOWIND, "--dry-run", "--resume-or-start"]) == 0
    assert not calls[-1][1].startswith("make")  # make has no flag for a dry run


def test_axis_options_replace_the_grids_axes():
    """``--experts half`` runs only the half-expert trials of the half sweep, and so on."""
    from tte.platform.cli import build_parser, sweep_spec

    args = build_parser().parse_args(["sweep", "half", "--scale", "paper", "--seeds", "1",
                                      "--experts", " half,", "--steps", "50000"])
    spec = sweep_spec(args)
    assert [(p.method, p.expert) for p in spec.points()] == [("ours", "half")]
    args = build_parser().parse_args(["sweep", "lunarlander", "--envs", "lunarlander-nowind",
                                      "--methods", "dagger"])
    assert {(p.method, p.env) for p in sweep_spec(args).points()} == {("dagger", "lunarlander-nowind")}
    bad = build_parser().parse_args(["sweep", "lunarlander", "--envs", "moon"])
    with pytest.raises(SweepError, match="moon"):
        sweep_spec(bad)
    args = build_parser().parse_args(["sweep", "beta", "--betas", "paper,linear",
                                      "--methods", "ours"])
    assert [p.beta_schedule for p in sweep_spec(args).points()] == ["paper", "linear"] * 2  # smoke: 2 seeds


def test_override_sets_a_learner_setting_for_every_trial(capsys):
    from tte.platform.cli import build_parser, main, sweep_spec

    args = build_parser().parse_args(["sweep", "cartpole", "--override", "bf16_autocast=true",
                                      "--override", "tau=1e-2", "--override", "learning_starts=100",
                                      "--override", "adam_betas=[0.9, 0.99]", "--override",
                                      "skip_target=critic"])
    spec = sweep_spec(args)
    assert spec.overrides == {"learning_starts": 100, "bf16_autocast": True, "tau": 0.01,  # smoke's
                              "adam_betas": (0.9, 0.99), "skip_target": "critic"}  # replaced
    assert {p.params()["override.tau"] for p in spec.points()} == {"0.01"}
    for bad, message in ((["--override", "nope=1"], "not a learner setting"),
                         (["--override", "tau"], "expected KEY=VALUE"),
                         (["--override", "eval_episodes=3"], "not a learner setting"),
                         (["--override", "tau=[1"], "VALUE is not YAML"),
                         (["--override", "tau=abc"], "float expected, like the default 0.005"),
                         (["--override", "policy_delay=2.5"], "int expected"),
                         (["--override", "bf16_autocast=1"], "bool expected"),
                         (["--override", "adam_betas=[0.9]"], "tuple expected"),
                         (["--override", "adam_betas=[0.9, 1]"], "adam_betas must be in [0, 1)"),
                         (["--override", "skip_target=temporl"],
                          "skip_target must be one of eq4, critic"),
                         (["--override", "gamma=1.5"], "gamma must be in (0.0, 1.0]"),
                         (["--override", "actor_critic=both"],
                          "actor_critic must be one of skip, separate"),
                         (["--override", "actor_critic=skip", "--override", "skip_target=critic"],
                          "skip_target 'critic' bootstraps on the 1-step critic"),
                         (["--override", "skip_target=critic"],  # Ours' own critic is the skip one
                          "ours: skip_target 'critic' bootstraps on the 1-step critic")):
        assert main(["sweep", "cartpole", *bad]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_one_resume_search_for_the_cli_and_run_sweep(two_runs_side_by_side, monkeypatch):
    """``tte sweep --resume`` / ``--resume-or-start`` and ``run_sweep(resume=True)`` find the
    run to continue with the same function: its own grid's run, else (``any_grid``) the
    most recently active one, else nothing (an error where a resume is required)."""
    import tte.platform.run.runner as runner
    from tte.platform.cli import build_parser, sweep_spec
    from tte.platform.run.resume import experiment_to_resume

    def spec(methods: str):
        return sweep_spec(build_parser().parse_args([*LUNAR_NOWIND, "--methods", methods]))

    assert experiment_to_resume(spec("ours"), any_grid=False) == two_runs_side_by_side["ours"]
    assert experiment_to_resume(spec("ours")) == two_runs_side_by_side["ours"]  # though older
    assert experiment_to_resume(spec("ours,td3"), any_grid=False) is None
    assert experiment_to_resume(spec("ours,td3")) == two_runs_side_by_side["td3"]
    nothing = sweep_spec(build_parser().parse_args(["sweep", "cartpole"]))
    assert experiment_to_resume(nothing) is None
    with pytest.raises(SweepError, match="nothing to resume for sweep 'cartpole'"):
        experiment_to_resume(nothing, required=True)

    asked = []

    def found(spec, any_grid=True, required=False):
        asked.append((spec.name, any_grid, required))
        raise SweepError("stop here")  # before Ray starts

    monkeypatch.setattr(runner, "experiment_to_resume", found)
    with pytest.raises(SweepError, match="stop here"):
        runner.run_sweep(spec("ours"), resume=True)
    assert asked == [("lunarlander", True, True)]


def test_a_resumed_run_keeps_the_expert_hosting_it_started_with(tmp_path, monkeypatch, capsys):
    """``--in-process-experts`` on a resume of a run that started with the shared services:
    the run goes on with its services, and says so."""
    import tte.platform.run.runner as runner
    from tte.platform.cli import build_parser, sweep_spec
    from tte.platform.run.resume import save_spec

    argv = ["sweep", "degrade", "--scale", "paper", "--cells", "mismatch:0.15", "--methods", "ibrl"]
    shared = sweep_spec(build_parser().parse_args(argv))
    inside = sweep_spec(build_parser().parse_args([*argv, "--in-process-experts"]))
    save_spec(shared, tmp_path / "run")
    kept = []

    def stop(spec):
        kept.append(spec.service_expert_names())
        raise SweepError("stop here")  # before Ray starts

    monkeypatch.setattr(runner, "check_inputs", stop)
    for spec in (inside, shared):
        with pytest.raises(SweepError, match="stop here"):
            runner.run_sweep(spec, resume=True, resume_dir=tmp_path / "run")
    assert kept == [["mpc_mismatched_strong"], ["mpc_mismatched_strong"]]
    out = capsys.readouterr().out
    assert out.count("with the hosting it started with: mpc_mismatched_strong as shared "
                     "services") == 1  # said for the in-process spec only


def _failing_ray(monkeypatch, fails: int) -> list[str]:
    """``ray.init`` raising Ray's start-up timeout ``fails`` times, then starting."""
    import ray

    import tte.platform.run.ray_init as ray_init

    calls: list[str] = []

    def init(**kwargs):
        calls.append("init")
        if calls.count("init") <= fails:
            left = subprocess.Popen(["sleep", "60"])  # as Ray's GCS that a failed start leaves
            calls.append(f"pid {left.pid}")
            raise Exception("The current node timed out during startup. This could happen "
                            "because some of the raylet failed to startup.")
        return type("Context", (), {"dashboard_url": None})()

    monkeypatch.setattr(ray, "init", init)
    monkeypatch.setattr(ray, "shutdown", lambda: calls.append("shutdown"))
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray_init, "RETRY_WAIT_S", 0.0)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    return calls


def test_a_local_ray_that_misses_its_start_is_started_again(monkeypatch, capsys):
    from tte.platform.run.ray_init import init_ray

    def alive(pid: int) -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True

    calls = _failing_ray(monkeypatch, fails=2)
    assert init_ray(dashboard=False) is True
    assert [c for c in calls if not c.startswith("pid")] == \
        ["init", "shutdown", "init", "shutdown", "init"]
    left = [int(c.split()[1]) for c in calls if c.startswith("pid")]
    assert len(left) == 2 and not any(map(alive, left))  # killed and reaped
    assert capsys.readouterr().out.count("did not start (The current node timed out") == 2


def test_a_ray_that_never_starts_is_one_line_and_exit_1(tmp_path, monkeypatch, capsys):
    import tte.platform.cli as cli

    calls = _failing_ray(monkeypatch, fails=99)
    monkeypatch.setenv("TTE_RUNS_DIR", str(tmp_path))
    monkeypatch.setattr(cli, "_archive_tracked", lambda spec, exp_dir=None: None)
    assert cli.main(["sweep", "cartpole", "--dry-run", "--no-dashboard"]) == 1
    assert calls.count("init") == 3 and calls[-1] == "shutdown"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tte: error: the local Ray did not start in 3 tries")
    assert "run the same command again" in err[0]
