"""Sweep definitions (grids, validation) and Tune orchestration (resume, retries).

The orchestration tests use the synthetic stand-in learner (``SyntheticTrainable``), which
reports the learner's ``tte/...`` keys without any RL, so they run in seconds.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from itertools import pairwise
from pathlib import Path

import pytest

import tte.sweeps as sweeps
from tte.algorithms.schedules import SCHEDULES
from tte.sweeps import SweepError, SweepSpec

REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ built-in definitions

@pytest.mark.parametrize("name,scale,n_trials", [
    ("cartpole", "paper", (2 * 2 + 2) * 10),      # ours, ours_o × 2 experts; temporl, td3 once
    ("cartpole", "smoke", (2 * 2 + 2) * 2),
    ("lunarlander", "paper", 5 * 2 * 10),         # 5 methods × 2 envs, expert ppo
    ("beta", "paper", 5 * 10),
    ("half", "paper", 2 * 10),
    ("wind", "paper", 4 * 10),                    # ours, td3, temporl, dagger on the wind env
    ("mismatch", "paper", 2 * 10),                # ours, ours_o with the 0.15 m MPC
])
def test_builtin_sweeps_grid_sizes(name, scale, n_trials):
    spec = sweeps.load(name, scale)
    points = spec.points()
    assert len(points) == n_trials
    assert len({p.name for p in points}) == n_trials  # trial names are unique


def test_builtin_sweeps_match_the_paper():
    cp = sweeps.load("cartpole", "paper")
    assert cp.steps == 100_000 and len(cp.seed_list) == 10 and cp.threshold == 500
    ll = sweeps.load("lunarlander", "paper")
    assert ll.steps == 1_000_000 and ll.threshold == 200
    assert set(ll.envs) == {"lunarlander-nowind", "lunarlander-wind"} and ll.experts == ["ppo"]
    beta = sweeps.load("beta", "paper")
    assert set(beta.beta_schedules) == set(SCHEDULES)
    assert {p.beta_schedule for p in beta.points()} == set(SCHEDULES)
    assert set(sweeps.load("half", "paper").experts) == {"ppo", "half"}
    # the wind sweep is the windy part of the lunarlander grid, trial for trial
    wind = sweeps.load("wind", "paper")
    windy = {p.name for p in ll.points()
             if p.env == "lunarlander-wind" and p.method in wind.methods}
    assert {p.name for p in wind.points()} == windy and wind.threshold == ll.threshold
    # the beta sweep's paper schedule is the cartpole sweep's Ours with the MPC expert, trial
    # for trial but the name (so `tte plot beta --include cartpole` may stand in for it)
    def run_as(p):
        return {k: v for k, v in vars(p).items() if k not in ("sweep", "beta_schedule")}
    ours = [run_as(p) for p in cp.points() if (p.method, p.expert) == ("ours", "mpc")]
    assert [run_as(p) for p in beta.points() if p.beta_schedule == "paper"] == ours
    smoke = sweeps.load("cartpole", "smoke")
    assert len(smoke.seed_list) == 2 and smoke.steps < 10_000
    assert smoke.eval_interval < smoke.steps


def test_expert_free_methods_run_once_per_seed():
    pts = sweeps.load("cartpole", "paper").points()
    td3 = [p for p in pts if p.method == "td3"]
    assert len(td3) == 10 and all(p.expert is None and p.beta_schedule is None for p in td3)
    ours = [p for p in pts if p.method == "ours"]
    assert {p.expert for p in ours} == {"mpc", "mpc_mismatched"}
    assert sweeps.load("cartpole").service_expert_names() == ["mpc", "mpc_mismatched"]
    assert sweeps.load("lunarlander").service_expert_names() == []


def test_trials_start_seed_major():
    """A sweep stopped part-way has every method on seed 0 before any method on seed 1."""
    names = [p.name for p in sweeps.load("cartpole", "paper", seeds=2).points()]
    assert names == [
        "ours-mpc-cartpole-s0", "td3-cartpole-s0", "temporl-cartpole-s0",
        "ours_o-mpc-cartpole-s0", "ours-mpc_mismatched-cartpole-s0",
        "ours_o-mpc_mismatched-cartpole-s0",
        "ours-mpc-cartpole-s1", "td3-cartpole-s1", "temporl-cartpole-s1",
        "ours_o-mpc-cartpole-s1", "ours-mpc_mismatched-cartpole-s1",
        "ours_o-mpc_mismatched-cartpole-s1"]


def test_trials_start_env_major_within_a_seed():
    """Within a seed every method runs on the first env before any runs on the second."""
    spec = sweeps.load("lunarlander", "paper", seeds=2)
    envs = [(p.seed, p.env) for p in spec.points()]
    assert envs == sorted(envs, key=lambda se: (se[0], spec.envs.index(se[1])))
    first = [p.method for p in spec.points()[:len(spec.methods)]]
    assert first == list(spec.methods)
    assert {p.env for p in spec.points()[:len(spec.methods)]} == {"lunarlander-nowind"}


def test_overrides_and_params():
    spec = sweeps.load("cartpole", "paper", seeds=3, steps=4000)
    assert spec.seed_list == [0, 1, 2] and spec.steps == 4000 and spec.eval_interval <= 4000
    p = spec.points()[0]
    params = p.params()
    for key in ("method", "expert", "beta_schedule", "seed", "env", "scale", "steps"):
        assert key in params
    assert params["steps"] == "4000" and params["scale"] == "paper"
    assert p.name == "ours-mpc-cartpole-s0"


# ------------------------------------------------------------------ validation

GOOD = """\
name: {name}
grid:
  method: [ours, td3]
  expert: [heuristic]
  env: [lunarlander-nowind]
seeds: 2
scales:
  smoke: {{steps: 1000, eval_interval: 500}}
"""


@pytest.mark.parametrize("edit,message", [
    (("[ours, td3]", "[ours, sac]"), "unknown method 'sac'"),
    (("[heuristic]", "[oracle]"), "unknown expert 'oracle'"),
    (("[lunarlander-nowind]", "[moonlander]"), "unknown env 'moonlander'"),
    (("seeds: 2", "seeds: ten"), "seeds must be"),
    (("seeds: 2", "seeds: 2\nbogus: 1"), "unknown key 'bogus'"),
    (("method: [ours, td3]", "method: ours"), "grid.method must be a list"),
    (("{steps: 1000, eval_interval: 500}", "{steps: -5}"), "steps must be a positive integer"),
    (("{steps: 1000, eval_interval: 500}", "{steps: 1000.5}"), "steps must be a positive"),
    (("{steps: 1000, eval_interval: 500}", "{steps: 1000, held_out_episodes: -1}"),
     "held_out_episodes must be a non-negative integer"),
    (("  env: [lunarlander-nowind]", "  env: [lunarlander-nowind]\n  beta_schedule: [cosine]"),
     "unknown beta schedule 'cosine'"),
    (("  expert: [heuristic]\n", ""), "need an expert"),
    (("grid:", "grid: [\n"), "not valid YAML"),
    (("seeds: 2", "seeds: 2\nbeta_horizon: 0"), "beta_horizon must be a positive integer"),
    (("seeds: 2", "seeds: 2\nin_paper: maybe"), "in_paper must be true or false"),
    (("seeds: 2", "seeds: 2\nbeta_kwargs: {paper: {floor: 2}}"), "outside [0, 1]"),
    (("seeds: 2", "seeds: 2\nbeta_kwargs: {paper: {flor: 0.1}}"),
     "unexpected keyword argument 'flor'"),
])
def test_malformed_definitions_give_one_line(tmp_path, edit, message):
    path = tmp_path / "bad.yaml"
    path.write_text(GOOD.format(name="bad").replace(*edit))
    with pytest.raises(SweepError) as err:
        sweeps.load(str(path), "smoke")
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_paper_scales_evaluate_each_finished_trial_held_out_and_it_is_no_trial_param():
    """Every paper scale evaluates its finished trials on 20 shared episodes (issue: the
    held-out comparison survives the checkpoints); smoke scales do not; the setting is not a
    trial param, so it never makes an archived trial look like another experiment."""
    for name in sweeps.names():
        assert sweeps.load(name, "paper").held_out_episodes == 20, name
        assert sweeps.load(name, "smoke").held_out_episodes == 0, name
        assert sweeps.load(name, "paper").skipmap_episodes == (5 if name == "half" else 0), name
    spec = sweeps.load("half", "paper")
    assert not any("held" in k or "skipmap" in k for p in spec.points() for k in p.params())


def test_beta_horizon_is_the_sweeps_not_the_runs_and_options_are_recorded():
    """A LunarLander run cut to 3e5 steps keeps the paper's 1e6 horizon (50k expert-only
    steps), and every trial records the learner options it resolves to."""
    spec = sweeps.load("lunarlander", "paper", seeds=1, steps=300_000)
    by_method = {p.method: p for p in spec.points()}
    ours, td3, dagger = by_method["ours"], by_method["td3"], by_method["dagger"]
    assert ours.steps == 300_000 and ours.horizon == 1_000_000
    assert ours.params()["beta_horizon"] == "1000000" and ours.params()["steps"] == "300000"
    assert (ours.params()["actor_critic"], td3.params()["actor_critic"]) == ("skip", "separate")
    assert (ours.params()["beta_floor"], dagger.params()["beta_floor"]) == ("0.05", "0.0")
    assert td3.params()["beta_floor"] == "none"
    separate = replace(spec, overrides={"actor_critic": "separate"}).points()[0]
    assert separate.params()["actor_critic"] == "separate"
    assert sweeps.load("cartpole", "smoke").points()[0].horizon == 1000  # the smoke scale's


def test_good_definition_file_and_unknown_names(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(GOOD.format(name="mine"))
    spec = sweeps.load(str(path), "smoke")
    assert spec.name == "mine" and len(spec.points()) == 4
    with pytest.raises(SweepError, match="unknown sweep 'nope'"):
        sweeps.load("nope")
    with pytest.raises(SweepError, match="no scale 'huge'"):
        sweeps.load("cartpole", "huge")
    with pytest.raises(SweepError, match="seeds must be a positive integer"):
        sweeps.load("cartpole", seeds=0)


class _Expert:
    name = "mine"

    def act(self, obs):
        return obs[:1] * 0


def _env_factory(env_config):
    import gymnasium as gym

    return gym.make("Pendulum-v1")


def test_custom_spec_with_objects():
    spec = sweeps.custom("my-sweep", env=_env_factory, expert=_Expert(),
                         methods=["ours", "td3"], seeds=[3, 4], steps=2000)
    names = sorted(p.name for p in spec.points())
    assert names == ["ours-mine-_env_factory-s3", "ours-mine-_env_factory-s4",
                     "td3-_env_factory-s3", "td3-_env_factory-s4"]
    with pytest.raises(SweepError, match="expert must be"):
        sweeps.custom("x", env="Pendulum-v1", expert=42, methods=["ours"])
    with pytest.raises(SweepError, match="unknown method"):
        SweepSpec(name="x", methods=["nope"], envs=["Pendulum-v1"])


# ------------------------------------------------------------------ orchestration

def _definition(tmp_path: Path, name: str, steps: int, per_iter: int, overrides: str = "",
                max_failures: int = 3, methods: str = "ours, td3") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(textwrap.dedent(f"""\
        name: {name}
        grid:
          method: [{methods}]
          expert: [heuristic]
          env: [lunarlander-nowind]
        seeds: 1
        threshold: 200
        max_failures: {max_failures}
        scales:
          smoke:
            steps: {steps}
            eval_interval: 500
            steps_per_iteration: {per_iter}
            checkpoint_every: 2
            overrides: {{{overrides}}}
        """))
    return path


def _env(tmp_path: Path) -> dict[str, str]:
    return {**os.environ, "TTE_RUNS_DIR": str(tmp_path / "runs"),
            "MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path / 'runs' / 'mlflow.db'}",
            "RAY_DEDUP_LOGS": "0"}


def _checkpoints(exp_root: Path) -> list[Path]:
    return list(exp_root.glob("*/*/checkpoint_*")) if exp_root.exists() else []


def _interrupt_at_checkpoints(cmd: list[str], env: dict[str, str], exp_root: Path,
                              trials: int = 1, grace_s: float = 0.0) -> tuple[int, str]:
    """Run ``cmd``, Ctrl-C it ``grace_s`` after ``trials`` trials have a checkpoint:
    ``(exit code, output)``. The driver registers a checkpoint when it gets the trial's
    result, which can come later than the directory under load."""
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.time() + 150
        while time.time() < deadline and len({c.parent for c in _checkpoints(exp_root)}) < trials:
            assert proc.poll() is None, proc.stdout.read()
            time.sleep(0.5)
        assert _checkpoints(exp_root), "no checkpoint before the deadline"
        time.sleep(grace_s)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, out


@pytest.mark.slow
def test_interrupted_sweep_resumes_with_nothing_lost(tmp_path):
    """Ctrl-C midway, then resume: both trials finish, no run lost or duplicated.

    Both calls use ``--resume-or-start`` (what ``make repro`` does): the first finds nothing
    and starts, the second continues the interrupted run in place.
    """
    path = _definition(tmp_path, "resume", steps=3000, per_iter=250,
                       overrides="synthetic_sleep_s: 0.3")
    env = _env(tmp_path)
    cmd = [sys.executable, "-m", "tte.platform.cli", "sweep", str(path), "--dry-run",
           "--no-dashboard", "--resume-or-start"]
    exp_root = tmp_path / "runs" / "ray_results" / "resume-dry-run"  # never mixed with real runs
    # interrupt once BOTH trials have a checkpoint (else one restarts from scratch)
    rc, out = _interrupt_at_checkpoints(cmd, env, exp_root, trials=2, grace_s=1.0)
    assert rc == 1, out
    assert "resume with" in out

    res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True,
                         text=True, timeout=240)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "2 terminated" in res.stdout + res.stderr
    # the archive callback saved with the run: each trial archived as it finished
    assert res.stdout.count("finished trial archived:") == 2, res.stdout[-3000:]

    from ray.tune import ExperimentAnalysis

    from tte.platform.track import read

    exp_dirs = [d for d in exp_root.iterdir() if d.is_dir()]
    assert len(exp_dirs) == 1  # resumed in place, no second experiment
    analysis = ExperimentAnalysis(str(exp_dirs[0]))
    assert sorted(t.status for t in analysis.trials) == ["TERMINATED", "TERMINATED"]
    uri = env["MLFLOW_TRACKING_URI"]
    assert not read.parent_runs("resume", uri)
    parents = read.parent_runs("resume-dry-run", uri)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    children = read.child_runs(parents[0].info.run_id, parents[0].info.experiment_id, uri)
    assert len(children) == 2
    assert len({c.data.tags["tte.trial_id"] for c in children}) == 2
    for c in children:
        assert c.info.status == "FINISHED"
        steps, _ = read.metric_curve(c.info.run_id, "tte/real_env_steps", uri)
        assert steps == list(range(250, 3001, 250))  # every iteration, none missing
        eval_steps, _ = read.metric_curve(c.info.run_id, "tte/eval_return_mean", uri)
        assert eval_steps == list(range(500, 3001, 500))
        _, restores = read.metric_curve(c.info.run_id, "tte/restores", uri)
        assert restores[-1] == 1  # continued from its checkpoint, not from scratch
        (_, first_from), (_, second_from) = read.attempts(c.info.run_id, uri)
        assert first_from == 0 and second_from in range(500, 3000, 250)  # at a checkpoint


@pytest.mark.slow
def test_a_fresh_clone_runs_only_what_the_archive_lacks(tmp_path):
    """A finished sweep's trials are archived. In a checkout without runs/ (a fresh clone),
    ``--resume-or-start`` runs none of them again, a wider grid runs only its new trials,
    and ``tte plot`` draws the archived trials beside the new ones."""
    path = _definition(tmp_path, "keep", steps=1000, per_iter=250)
    env = _env(tmp_path)

    def tte(*args: str) -> tuple[int, str]:
        res = subprocess.run([sys.executable, "-m", "tte.platform.cli", *args], cwd=REPO,
                             env=env, capture_output=True, text=True, timeout=240)
        return res.returncode, res.stdout + res.stderr

    sweep = ["sweep", str(path), "--dry-run", "--no-dashboard", "--resume-or-start"]
    rc, out = tte(*sweep)
    assert rc == 0 and "2 terminated" in out, out[-3000:]
    records = Path(env["TTE_ARCHIVE_DIR"]) / "keep-dry-run" / "trials" / "smoke"
    names = sorted(p.name.rsplit("-", 1)[0] for p in records.glob("*steps-*.json"))
    assert names == ["ours-heuristic-lunarlander-nowind-s0-1000steps",
                     "td3-lunarlander-nowind-s0-1000steps"]

    shutil.rmtree(tmp_path / "runs")  # a fresh clone: no Tune dirs, no MLflow store
    rc, out = tte(*sweep)
    assert rc == 0 and "all 2 trials of keep-dry-run [smoke] finished earlier" in out, out[-3000:]
    rc, out = tte(*sweep, "--seeds", "2")
    assert rc == 0 and "-> 2 trials (2 finished earlier, not run again)" in out, out[-3000:]
    assert "2 terminated" in out and len(list(records.glob("*steps-*.json"))) == 4
    rc, out = tte("plot", "keep-dry-run", "--out", str(tmp_path / "plot"))
    assert rc == 0, out[-3000:]
    md = (tmp_path / "plot" / "summary.md").read_text()
    assert "2 trial runs; 2 finished trials from the archive" in md
    assert "| TD3 | 2 |" in md


def _report_spans(exp_root: Path, since: float) -> list[tuple[float, float]]:
    """(first, last) report time in s of each trial that reported after ``since``, sorted."""
    spans = []
    for result in exp_root.glob("*/*/result.json"):
        times = [r["timestamp"] for r in map(json.loads, result.read_text().splitlines())]
        times = [t for t in times if t >= since]
        if times:
            spans.append((min(times), max(times)))
    return sorted(spans)


@pytest.mark.slow
def test_max_concurrent_applies_to_a_resumed_sweep(tmp_path):
    """Started 2 at a time, resumed with ``--max-concurrent 1``: the resumed run never has
    2 trials running."""
    path = _definition(tmp_path, "narrow", steps=4000, per_iter=250, methods="td3, ours, temporl",
                       overrides="synthetic_sleep_s: 0.3", max_failures=0)
    env = _env(tmp_path)
    cmd = [sys.executable, "-m", "tte.platform.cli", "sweep", str(path), "--dry-run",
           "--no-dashboard", "--resume-or-start", "--max-concurrent"]
    exp_root = tmp_path / "runs" / "ray_results" / "narrow-dry-run"
    rc, out = _interrupt_at_checkpoints(cmd + ["2"], env, exp_root)
    assert rc == 1 and "2 RUNNING" in out, out[-3000:]
    resumed_at = time.time()
    res = subprocess.run(cmd + ["1"], cwd=REPO, env=env, capture_output=True, text=True,
                         timeout=240)
    out = res.stdout + res.stderr
    assert res.returncode == 0 and "3 terminated" in out, out[-3000:]
    spans = _report_spans(exp_root, resumed_at)
    assert len(spans) >= 2, spans
    # one at a time: each starts after the one before ended (1 s: integer timestamps)
    assert all(b[0] >= a[1] - 1 for a, b in pairwise(spans)), spans
    assert "at most 1 trial(s) at once" in out, out[-3000:]


@pytest.mark.slow
def test_a_resumed_sweep_may_run_more_trials_at_once_and_its_new_trials_get_their_expert(
        tmp_path):
    """Started 1 at a time and stopped during the first trial, resumed with
    ``--max-concurrent 2``: 2 trials run at once (a restored Tuner would keep its first
    start's limit: `set_saved_max_concurrent`), and Ours, created by the restored Tuner, gets
    its expert factory, not Tune's placeholder."""
    path = _definition(tmp_path, "wider", steps=3000, per_iter=250, methods="td3, ours, temporl",
                       overrides="synthetic_sleep_s: 0.3", max_failures=0)  # ours second
    env = _env(tmp_path)
    cmd = [sys.executable, "-m", "tte.platform.cli", "sweep", str(path), "--dry-run",
           "--no-dashboard", "--resume-or-start", "--max-concurrent"]
    exp_root = tmp_path / "runs" / "ray_results" / "wider-dry-run"
    rc, out = _interrupt_at_checkpoints(cmd + ["1"], env, exp_root)
    assert rc == 1 and "resume with" in out and "2 RUNNING" not in out, out[-3000:]
    resumed_at = time.time()
    res = subprocess.run(cmd + ["2"], cwd=REPO, env=env, capture_output=True, text=True,
                         timeout=240)
    out = res.stdout + res.stderr
    assert "unresolved placeholder" not in out, out[-3000:]
    assert res.returncode == 0 and "3 terminated" in out, out[-3000:]
    assert "at most 2 trial(s) at once" in out, out[-3000:]
    spans = _report_spans(exp_root, resumed_at)
    # two at a time: some trial starts before the one before it has ended
    assert len(spans) == 3 and any(b[0] < a[1] for a, b in pairwise(spans)), spans
    # the restored run keeps its archive callback: each trial archived as it finished
    assert out.count("finished trial archived:") == 3, out[-3000:]
    records = [p for p in Path(env["TTE_ARCHIVE_DIR"]).glob("wider-dry-run/trials/*/*.json")
               if p.name != "sweep.json"]
    assert len(records) == 3


@pytest.mark.slow
def test_crashed_trial_is_retried_from_its_checkpoint(tmp_path, ray_local, monkeypatch):
    """A trial that raises once at iteration 5 is restarted from checkpoint 4 (FailureConfig)."""
    marker = tmp_path / "failed-once"
    path = _definition(tmp_path, "retry", steps=1500, per_iter=250,
                       overrides=f"synthetic_fail_at: 5, synthetic_fail_marker: '{marker}'")
    for k, v in _env(tmp_path).items():
        monkeypatch.setenv(k, v)
    from tte.platform.run.trainables import SyntheticTrainable
    from tte.platform.track import read

    spec = sweeps.load(str(path), "smoke")
    spec.methods = ["td3"]
    exp_dir = sweeps.run(spec, trainable=SyntheticTrainable, dashboard=False)
    assert marker.exists()  # it did fail
    assert marker.read_text() == "1000"  # at 4 iterations x 250 steps
    uri = os.environ["MLFLOW_TRACKING_URI"]
    parent = read.parent_runs("retry", uri)[0]
    (child,) = read.child_runs(parent.info.run_id, parent.info.experiment_id, uri)
    assert child.info.status == "FINISHED"
    assert child.data.params["method"] == "td3"
    steps, _ = read.metric_curve(child.info.run_id, "tte/real_env_steps", uri)
    assert steps == list(range(250, 1501, 250))
    _, restores = read.metric_curve(child.info.run_id, "tte/restores", uri)
    assert restores[-1] == 1  # restored once, from the checkpoint at 1000 steps
    assert exp_dir.parent.name == "retry"


def test_param_space_keeps_the_saved_trial_order():
    """A restore rebuilds the grid in the order the run started with (Tune matches its
    object placeholders by position), whatever order ``spec.points()`` gives."""
    from tte.platform.run.grid import param_space

    spec = sweeps.load("cartpole", "paper", seeds=2)
    names = [p.name for p in spec.points()]
    grid = param_space(spec, order=names[::-1])["tte"]["grid_search"]
    assert [c["name"] for c in grid] == names[::-1]
    assert [c["name"] for c in param_space(spec)["tte"]["grid_search"]] == names
    with pytest.raises(sweeps.SweepError, match="does not match"):
        param_space(spec, order=names[:-1])


def test_latest_experiment_is_the_most_recently_active(tmp_path, monkeypatch):
    """A resumed paper run comes before a smoke run started while it was stopped."""
    from tte.platform.locations import SPEC_FILE, latest_experiment

    monkeypatch.setenv("TTE_STORAGE_PATH", str(tmp_path))
    assert latest_experiment("demo") is None

    def run(name: str, written_at: float | None) -> Path:
        d = tmp_path / "demo" / name
        d.mkdir(parents=True)
        (d / SPEC_FILE).write_bytes(b"")
        if written_at is not None:
            state = d / "experiment_state-x.json"
            state.write_text("{}")
            os.utime(state, (written_at, written_at))
        return d

    paper = run("paper-20261216-135504", written_at=2_000.0)  # resumed after the smoke run
    smoke = run("smoke-20261216-160447", written_at=1_000.0)
    assert latest_experiment("demo") == paper
    assert latest_experiment("demo", "smoke") == smoke
    older = run("beta-20261216-100000", written_at=None)  # no state written yet: by name
    newer = run("beta-20261216-110000", written_at=None)
    assert latest_experiment("demo", "beta") == newer
    (newer / SPEC_FILE).unlink()  # not a tte run: ignored
    assert latest_experiment("demo", "beta") == older
