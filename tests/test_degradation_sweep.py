"""The degradation sweep: a trial's degraded expert and env, the YAML grid, bad cells
rejected before Ray starts, the normalised score and the report on a synthetic archive."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from tte.algorithms.degradation import Degradation, degrade
from tte.algorithms.methods import METHODS
from tte.algorithms.settings import SkipEnvSettings, make_base_env, make_skip_env
from tte.experts.degrade import BiasedExpert, NoisyObservation, action_bias
from tte.platform.report.data import RunData
from tte.platform.report.degrade_scores import (
    CLEAN,
    axis_cells,
    normalised_score,
    reference_return,
    scores_by_line,
)
from tte.sweeps import SweepError
from tte.sweeps.definitions import load
from tte.sweeps.spec import SweepSpec

REPO = Path(__file__).resolve().parents[1]


class RecordingExpert:
    """Answers 0.1 and remembers every observation it was asked about."""

    name = "recording"

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.seen.append(np.array(obs, dtype=np.float32))
        return np.array([0.1], dtype=np.float32)


def _settings(expert, kind: str, sigma: float, seed: int, method: str = "residual"):
    return SkipEnvSettings.for_method(
        METHODS[method], "cartpole", expert=expert, max_skip=4, beta_horizon=1000,
        learning_starts=0, degradation=Degradation(kind, sigma, seed))


def _chain(env: gym.Env) -> list[gym.Env]:
    out = [env]
    while hasattr(out[-1], "env"):
        out.append(out[-1].env)
    return out


def test_bias_drawn_from_the_trial_seed_the_same_for_every_env():
    expert = RecordingExpert()
    first = make_skip_env(_settings(expert, "bias", 0.5, seed=3))
    again = make_skip_env(_settings(expert, "bias", 0.5, seed=3))
    other = make_skip_env(_settings(expert, "bias", 0.5, seed=4))
    biased = first._expert_or_factory
    assert isinstance(biased, BiasedExpert) and biased.base is expert
    np.testing.assert_array_equal(biased.bias, action_bias(0.5, 1, 3))
    np.testing.assert_array_equal(again._expert_or_factory.bias, biased.bias)
    assert not np.array_equal(other._expert_or_factory.bias, biased.bias)
    assert abs(float(biased.bias[0])) <= 0.5
    # clip(a* + b): 0.1 + b, within [-1, 1]
    np.testing.assert_allclose(biased.act(np.zeros(4, np.float32)),
                               np.clip(0.1 + biased.bias, -1, 1))


def test_observation_noise_seen_by_agent_and_expert_clean_eval_env_untouched():
    expert = RecordingExpert()
    settings = _settings(expert, "obs_noise", 0.3, seed=1)
    skip = make_skip_env(settings)
    noisy = [e for e in _chain(skip) if isinstance(e, NoisyObservation)]
    assert len(noisy) == 1 and noisy[0].sigma == 0.3
    assert np.all(noisy[0].std > 0)  # measured by the warm-up pass of the clean expert
    assert skip._expert_or_factory is expert  # the expert itself is not changed
    obs, _ = skip.reset(seed=5)
    expert.seen.clear()
    skip.step((np.zeros(1, np.float32), 0))
    np.testing.assert_array_equal(expert.seen[0], obs)  # the expert saw the agent's obs
    clean_obs, _ = gym.make("tte/ConstrainedCartPole-v0").unwrapped.reset(seed=5)
    assert not np.allclose(obs, clean_obs)  # ... and it is noisy
    # the evaluation env is built from the clean settings, without the degradation
    eval_env = make_base_env(settings.env, settings.env_kwargs)
    assert not any(isinstance(e, NoisyObservation) for e in _chain(eval_env))
    np.testing.assert_array_equal(eval_env.reset(seed=5)[0], clean_obs)


def test_none_and_mismatch_leave_the_expert_and_env_as_given():
    expert, env = RecordingExpert(), make_base_env("cartpole")
    for d in (None, Degradation(), Degradation("mismatch", 0.3, 0)):
        assert degrade(expert, env, d) == (expert, env)
    assert _settings(expert, "bias", 0.25, 0, method="td3").degradation is None


def test_a_mismatch_cell_deploys_the_mpc_of_the_envs_own_model():
    """Degraded in training only: residual RL of a mismatch cell is evaluated with the MPC
    whose model is the env's, any other trial with its own (already clean) expert."""
    from tte.algorithms.degradation import clean_expert
    from tte.algorithms.networks import Actor
    from tte.algorithms.policy import SkipPolicy
    from tte.platform.report.evaluate import with_its_expert

    assert clean_expert("mpc_mismatched", Degradation("mismatch", 0.3)) == "mpc"
    assert clean_expert("mpc_mismatched_strong", Degradation("mismatch", 0.15)) == "mpc"
    expert = RecordingExpert()
    assert clean_expert(expert, Degradation("bias", 0.25)) is expert
    assert clean_expert(expert, None) is expert
    obs_dim = make_base_env("cartpole").observation_space.shape[0]
    policy = SkipPolicy(Actor(obs_dim, 1, (8,)))
    params = {"method": "residual", "name": "r",
              "params": {"expert": "mpc_mismatched", "degrade_kind": "mismatch", "degrade_sigma": "0.3"}}
    assert with_its_expert(policy, params, "cartpole").expert.expert.name == "mpc"
    params["params"] = {"expert": "mpc_mismatched"}  # the paper's Ours_M grid: no cell
    assert with_its_expert(policy, params, "cartpole").expert.expert.name == "mpc_mismatched"


def test_yaml_grid_cells_times_methods_plus_two_references():
    spec = load("degrade", "paper")
    points = spec.points()
    guided = ["ours", "dagger", "jsrl", "ibrl", "residual"]
    assert len(points) == (7 * len(guided) + 2) * 3
    names = {p.name for p in points}
    for m in guided:
        for s in range(3):
            assert {f"{m}-mpc-cartpole-s{s}", f"{m}-mpc-cartpole-bias0.25-s{s}",
                    f"{m}-mpc-cartpole-bias0.5-s{s}", f"{m}-mpc-cartpole-obs_noise0.15-s{s}",
                    f"{m}-mpc-cartpole-obs_noise0.3-s{s}",
                    f"{m}-mpc_mismatched-cartpole-mismatch0.3-s{s}",
                    f"{m}-mpc_mismatched_strong-cartpole-mismatch0.15-s{s}"} <= names
    assert {f"{m}-cartpole-s{s}" for m in ("td3", "temporl") for s in range(3)} <= names
    by_name = {p.name: p.params() for p in points}
    expected = {"degrade_kind": "bias", "degrade_sigma": "0.5", "seed": "2", "steps": "100000",
                "beta_horizon": "100000", "eval_interval": "5000", "eval_episodes": "10"}
    assert by_name["ibrl-mpc-cartpole-bias0.5-s2"].items() >= expected.items()
    assert by_name["ours-mpc-cartpole-s0"]["degrade_kind"] == "none"
    assert by_name["ours-mpc_mismatched-cartpole-mismatch0.3-s0"]["expert"] == "mpc_mismatched"
    assert "degrade_kind" not in by_name["td3-cartpole-s0"]
    smoke = load("degrade", "smoke")
    assert smoke.seed_list == [0] and smoke.steps < 1000
    assert len(smoke.points()) == 7 * (len(smoke.methods) - 1) + 1


def test_cells_on_the_command_line_pick_those_cells_with_the_full_grids_settings():
    from tte.platform.cli import build_parser, resume_command, sweep_spec
    from tte.platform.report.archive import setting_key

    argv = ["sweep", "degrade", "--scale", "paper", "--cells", "none, mismatch:0.15"]
    args = build_parser().parse_args(argv)
    spec = sweep_spec(args)
    assert spec.degrade == [("none", 0.0), ("mismatch", 0.15)]
    full = {p.name: setting_key(p.params()) for p in load("degrade", "paper").points()}
    picked = {p.name: setting_key(p.params()) for p in spec.points()}
    assert len(picked) == (2 * 5 + 2) * 3  # 2 cells x 5 guided methods + td3 and temporl, 3 seeds
    assert "ours-mpc_mismatched_strong-cartpole-mismatch0.15-s2" in picked
    assert not any("bias" in name or "obs_noise" in name for name in picked)
    # the same experiments as the full grid's: one archive fills from runs of different cells
    assert all(full[name] == key for name, key in picked.items())
    make, tte = resume_command(args).removesuffix(")").split(" (or ")
    assert "CELLS=none,mismatch:0.15" in make.split() and "--cells none,mismatch:0.15" in tte
    make_n = subprocess.run(["make", "-n", *make.split()[1:]], cwd=REPO, capture_output=True,
                            text=True, check=True).stdout
    assert "--cells none,mismatch:0.15" in make_n and "--resume" in make_n


def test_in_process_experts_build_each_trials_mpc_inside_it_and_resume_with_the_flag():
    from tte.experts import ExpertFactory
    from tte.platform.cli import build_parser, resume_command, sweep_spec
    from tte.platform.run.grid import param_space
    from tte.platform.run.services import ServiceExpertFactory

    argv = ["sweep", "degrade", "--scale", "paper", "--cells", "mismatch:0.15",
            "--methods", "ibrl"]
    shared = param_space(sweep_spec(build_parser().parse_args(argv)))["tte"]["grid_search"]
    args = build_parser().parse_args([*argv, "--in-process-experts"])
    spec = sweep_spec(args)
    assert spec.service_expert_names() == []
    inside = param_space(spec)["tte"]["grid_search"]
    assert [c["name"] for c in inside] == [c["name"] for c in shared]  # the same trials
    assert [c["params"] for c in inside] == [c["params"] for c in shared]
    assert all(isinstance(c["expert"], ServiceExpertFactory) and c["services"] for c in shared)
    assert all(type(c["expert"]) is ExpertFactory and c["services"] == [] for c in inside)
    assert inside[0]["expert"].name == "mpc_mismatched_strong"
    make, tte = resume_command(args).removesuffix(")").split(" (or ")
    assert "IN_PROCESS=1" in make.split() and "--in-process-experts" in tte.split()
    make_n = subprocess.run(["make", "-n", *make.split()[1:]], cwd=REPO, capture_output=True,
                            text=True, check=True).stdout
    assert "--in-process-experts" in make_n and "--resume" in make_n


@pytest.mark.parametrize("cell, message", [
    (("blur", 0.1), "unknown degradation kind 'blur'"),
    (("bias", -0.25), "sigma must be a number >= 0"),
    (("mismatch", 0.2), "model pole half-length"),
    (("none", 0.5), "takes sigma 0"),
    (("bias", 0.0), "bias at sigma 0 is the clean expert"),
    (("obs_noise", 0), "obs_noise at sigma 0 is the clean expert"),
    (("mismatch", 0.5), "mismatch at sigma 0.5 is the clean expert"),
])
def test_bad_cells_rejected_by_the_spec(cell, message):
    with pytest.raises(SweepError, match=message):
        SweepSpec(name="d", methods=["ours"], envs=["cartpole"], experts=["mpc"], degrade=[cell])


def test_a_mismatch_cell_needs_cartpole_and_its_mpc():
    with pytest.raises(SweepError, match=r"needs envs \[cartpole\] and experts \[mpc\]"):
        SweepSpec(name="d", methods=["ours"], envs=["pointreach"], experts=["mpc"],
                  degrade=[("mismatch", 0.3)])
    with pytest.raises(SweepError, match=r"needs envs \[cartpole\] and experts \[mpc\]"):
        SweepSpec(name="d", methods=["ours"], envs=["cartpole"], experts=["mpc", "half"],
                  degrade=[("mismatch", 0.3)])


def test_a_definition_cell_names_its_sigma(tmp_path):
    bad = tmp_path / "no_sigma.yaml"
    bad.write_text("name: no_sigma\ngrid: {method: [ours], expert: [mpc], env: [cartpole], "
                   "degrade: [{kind: none}, {kind: bias}]}\nscales: {smoke: {steps: 100}}\n")
    with pytest.raises(SweepError, match="grid.degrade 'bias' needs its sigma"):
        load(str(bad), "smoke")


def test_bad_cell_in_a_definition_exit_2_before_ray(tmp_path):
    bad = tmp_path / "bad_degrade.yaml"
    bad.write_text("name: bad_degrade\ngrid: {method: [ours], expert: [mpc], env: [cartpole], "
                   "degrade: [{kind: bias, sigma: -0.5}]}\nscales: {smoke: {steps: 100}}\n")
    script = ("import contextlib, io, sys; from tte.platform.cli import main\n"
              "err = io.StringIO()\n"
              "with contextlib.redirect_stderr(err): rc = main(['sweep', sys.argv[1], "
              "'--no-dashboard'])\n"
              "ray = sys.modules.get('ray')\n"
              "print(rc, bool(ray and ray.is_initialized()), repr(err.getvalue()))\n")
    env = {**os.environ, "TTE_RUNS_DIR": str(tmp_path / "runs")}
    res = subprocess.run([sys.executable, "-c", script, str(bad)], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=120)
    rc, started, err = res.stdout.strip().split(" ", 2)
    assert (rc, started) == ("2", "False"), res.stderr[-2000:]
    assert err.count("\\n") == 1 and "sigma must be a number >= 0" in err
    assert not (tmp_path / "runs" / "ray_results").exists()


def test_the_degraded_expert_plays_the_episodes_of_the_trials_evaluation():
    from tte.platform.report import degrade_report

    runs = [_run("ours", None, s, [0, 400]) for s in range(2)]
    assert degrade_report.expert_episodes(runs) == degrade_report.EXPERT_EPISODES  # not recorded
    for r in runs:
        r.params["eval_episodes"] = "10"
    assert degrade_report.expert_episodes(runs) == 10
    runs[0].params["eval_episodes"] = "5"  # two counts: the default
    assert degrade_report.expert_episodes(runs) == degrade_report.EXPERT_EPISODES


def _run(method: str, cell, seed: int, finals: list[float], steps: int = 1000) -> RunData:
    params = {"method": method, "seed": str(seed), "steps": str(steps), "env": "cartpole",
              "expert": "mpc" if method not in ("td3", "temporl") else "none"}
    if cell is not None:
        params |= {"degrade_kind": cell[0], "degrade_sigma": f"{cell[1]:g}"}
    xs = list(range(0, steps + 1, steps // (len(finals) - 1)))
    return RunData(params=params, eval=(xs, finals), train=([], []), steps_done=float(steps),
                   name=f"{method}-{cell}-s{seed}")


def test_the_answer_says_where_trusting_the_expert_pays_off_and_who_degrades_gently():
    from tte.platform.report import degrade_report

    runs = [_run("td3", CLEAN, 0, [0, 400]), _run("ours", CLEAN, 0, [0, 480]),
            _run("dagger", CLEAN, 0, [0, 470]), _run("ours", ("bias", 0.5), 0, [0, 450]),
            _run("dagger", ("bias", 0.5), 0, [0, 300])]
    report = degrade_report.Report(runs, {(k, s, 0): 200.0 for k, s in (CLEAN, ("bias", 0.5))})
    (line,) = degrade_report.answer_text(report, "paper", all_ran=True)
    assert line.startswith("- bias at its strongest (bias 0.5): highest IQM Ours")
    assert "pays off (a final return above the best method without one, TD3 at 400.0) for: Ours;" in line
    assert "this one: Ours 480.0 → 450.0 (the gentlest), DAgger 470.0 → 300.0 (the steepest)." in line


def test_the_gentlest_change_says_when_it_starts_below_the_methods_without_an_expert():
    from tte.platform.report import degrade_report

    # JSRL's return rises from a clean 240 (below TD3's 400): its change is the gentlest,
    # and the answer says where it starts; Ours drops 480 -> 450 and DAgger 470 -> 300
    runs = [_run("td3", CLEAN, 0, [0, 400]), _run("ours", CLEAN, 0, [0, 480]),
            _run("dagger", CLEAN, 0, [0, 470]), _run("jsrl", CLEAN, 0, [0, 240]),
            _run("ours", ("bias", 0.5), 0, [0, 450]), _run("dagger", ("bias", 0.5), 0, [0, 300]),
            _run("jsrl", ("bias", 0.5), 0, [0, 320])]
    report = degrade_report.Report(runs, {(k, s, 0): 200.0 for k, s in (CLEAN, ("bias", 0.5))})
    (line,) = degrade_report.answer_text(report, "paper", all_ran=True)
    assert ("this one: JSRL 240.0 → 320.0 (the gentlest, from a clean return below TD3's "
            "400.0), DAgger 470.0 → 300.0 (the steepest).") in line


def test_the_failed_seeds_are_those_whose_last_three_evaluations_stay_below_a_tenth():
    from tte.platform.report import degrade_report

    runs = [_run("ours", ("bias", 0.25), 0, [47, 9, 9, 9, 9]),      # below 50 throughout
            _run("ibrl", CLEAN, 1, [30, 300, 40, 20, 10]),           # below from step 500 on
            _run("ours", CLEAN, 0, [47, 9, 9, 60, 9]),               # one of its last 3 is 60
            _run("dagger", CLEAN, 0, [47, 500, 500, 500, 500])]
    report = degrade_report.Report(runs, {})
    assert degrade_report.failed_text(report, 500.0) == [
        "- Ours, bias 0.25, seed 0: every evaluation below 50 (the last 9.0, at 1,000 steps)",
        "- IBRL, clean, seed 1: every evaluation from 500 steps on below 50 (the last 10.0, at "
        "1,000 steps)"]
    assert degrade_report.failed_text(report, 50.0) == [  # bar 5: nothing below it
        "No finished seed-trial ended below 5 in its last 3 evaluations."]


def test_normalised_score_on_hand_computed_numbers():
    assert normalised_score(400.0, 300.0, 500.0) == 0.5
    assert normalised_score(300.0, 300.0, 500.0) == 0.0
    assert normalised_score(200.0, 300.0, 500.0) == -0.5
    # an expert above the reference: the reference scores -1, a higher return still scores higher
    assert normalised_score(450.0, 500.0, 450.0) == -1.0
    assert normalised_score(400.0, 500.0, 450.0) == -2.0
    assert normalised_score(500.0, 500.0, 450.0) == 0.0
    assert math.isnan(normalised_score(500.0, 500.0, 500.0))  # J_ref = J_expert: undefined
    assert math.isnan(normalised_score(math.nan, 300.0, 500.0))
    runs = [_run("td3", None, 0, [10, 420]), _run("td3", None, 1, [10, 380]),   # mean 400
            _run("ours", CLEAN, 0, [10, 450]), _run("ours", CLEAN, 1, [10, 410]),  # mean 430
            _run("residual", CLEAN, 0, [10, 500]),  # needs the expert: never J_ref
            _run("ours", ("bias", 0.5), 0, [10, 999])]  # not the clean cell
    assert reference_return(runs) == ("ours", 430.0)
    j_expert = {("bias", 0.5, 0): 230.0, ("none", 0.0, 0): 330.0}
    scores = scores_by_line(runs, j_expert, 430.0)
    assert scores[("ours", ("bias", 0.5))] == [pytest.approx((999 - 230) / 200)]
    assert scores[("td3", CLEAN)][0] == pytest.approx((420 - 330) / 100)
    assert math.isnan(scores[("td3", CLEAN)][1])  # no J_expert for seed 1
    assert axis_cells([CLEAN, ("mismatch", 0.3), ("mismatch", 0.15), ("bias", 0.5)],
                      "mismatch") == [(0.15, ("mismatch", 0.15)), (0.3, ("mismatch", 0.3)),
                                      (0.5, CLEAN)]


def test_report_on_a_synthetic_archive(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    from tte.platform.report import archive, degrade_report

    monkeypatch.setenv("TTE_ARCHIVE_DIR", str(tmp_path / "archive"))
    runs = [_run("td3", None, s, [0, 400 + 10 * s]) for s in range(2)]
    runs += [_run("ours", CLEAN, s, [0, 450]) for s in range(2)]
    runs += [_run("ours", ("bias", 0.5), s, [0, 300 + 50 * s]) for s in range(2)]
    runs += [_run("dagger", ("bias", 0.5), s, [0, 200]) for s in range(2)]
    runs += [_run("residual", ("bias", 0.5), s, [0, 480]) for s in range(2)]
    runs.append(_run("ours", CLEAN, 2, [0, 100], steps=2000))  # unfinished: left out
    runs[-1].steps_done = 500.0
    for run in runs:
        path = archive.record_path(run, "degrade", "paper")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(archive.to_record(run)))
    loaded = archive.load("degrade", "paper")
    assert len(loaded) == len(runs)
    out = tmp_path / "out"
    out.mkdir()
    cache = {f"{k}/{s:g}/s{seed}/{degrade_report.EXPERT_EPISODES}ep": v
             for (k, s), v in {("none", 0.0): 400.0, ("bias", 0.5): 250.0}.items()
             for seed in range(3)}
    (out / "expert_returns.json").write_text(json.dumps(cache))  # no MPC rollout here
    with contextlib.redirect_stdout(io.StringIO()):
        paths = degrade_report.write_report(loaded, "paper", out)
    assert (out / "degrade_bias.png") in paths and (out / "degrade_bias.png").stat().st_size > 0
    text = (out / "benchmark.md").read_text()
    assert "J_ref = 450.0" in text and "Ours" in text  # ours 450 > td3 405 in the clean cell
    # bias 0.5, Ours: scores (300-250)/(450-250) = 0.25 and 0.5; IQM of two = their mean
    assert "| bias 0.5 | 250.0 | Ours | 2 | 325.0 | – | – | 0.38 (range 0.25 to 0.50) | – |" in text
    # DAgger: -0.25 both seeds; P(Ours > DAgger) = 1
    assert "| bias 0.5 | 250.0 | DAgger | 2 | 200.0 | – | – | -0.25 (range -0.25 to -0.25) | " \
           "1.00 (no interval) |" in text
    assert "Residual (uses expert at deployment)" in text
    assert "| clean | 400.0 | Ours | 2 |" in text  # the unfinished third seed left out
    assert degrade_report.NOT_RUN in text  # not every grid point: no answer


def test_an_obs_noise_trial_is_evaluated_on_the_clean_and_the_noisy_env():
    from tte.algorithms import build_config

    config = build_config("ours", "cartpole", expert=RecordingExpert(), seed=2,
                          degrade=("obs_noise", 0.3), beta_horizon=100, steps_per_iteration=50,
                          learning_starts=50, eval_interval=50, eval_episodes=1, batch_size=16,
                          hidden=(8, 8))
    assert config.skip_env_settings.degradation == Degradation("obs_noise", 0.3, 2)
    algo = config.build_algo()
    try:
        assert not any(isinstance(e, NoisyObservation) for e in _chain(algo._eval_env))
        assert any(isinstance(e, NoisyObservation) for e in _chain(algo._noisy_eval_env))
        tte = algo.train()["tte"]
        assert math.isfinite(tte["eval_return_mean"]) and math.isfinite(tte["eval_noisy_return_mean"])
    finally:
        algo.stop()
    clean = build_config("ours", "cartpole", expert=RecordingExpert(), beta_horizon=100)
    assert clean.skip_env_settings.degradation is None


def test_the_answer_is_stated_from_the_numbers_once_every_paper_point_ran(tmp_path):
    from tte.platform.report import degrade_report

    finals = {"ours": 480.0, "dagger": 300.0, "jsrl": 350.0, "ibrl": 420.0, "residual": 500.0,
              "td3": 400.0, "temporl": 380.0}
    runs = []
    for p in load("degrade", "paper").points():
        run = _run(p.method, p.degrade, p.seed, [0, finals[p.method]], steps=p.steps)
        run.name = p.name
        runs.append(run)
    j_expert = {(k, s, seed): 250.0 for k, s in [CLEAN, ("bias", 0.25), ("bias", 0.5),
                                                ("obs_noise", 0.15), ("obs_noise", 0.3),
                                                ("mismatch", 0.3), ("mismatch", 0.15)]
                for seed in range(3)}
    report = degrade_report.Report(runs, j_expert)
    assert (report.ref_method, report.j_ref) == ("ours", 480.0)  # residual is not J_ref
    answer = degrade_report.blocks(report, "paper", [])["answer"]
    assert degrade_report.NOT_RUN not in answer
    # bias 0.5: Ours (480 - 250) / 230 = 1 is the highest; every method above 250 scores > 0
    assert "bias at its strongest (bias 0.5): highest IQM Ours (1.00" in answer
    assert "mismatch at its strongest (mismatch 0.15)" in answer
    assert "Residual" not in answer  # never ranked among the act-alone methods
    short = degrade_report.Report(runs[:-1], j_expert)  # one seed short: provisional
    assert degrade_report.blocks(short, "paper", [])["answer"].startswith("Provisional:")


def test_a_partial_archive_answers_provisionally_over_the_cells_with_every_method():
    from tte.platform.report import degrade_report

    finals = {"ours": 480.0, "dagger": 300.0, "jsrl": 350.0, "ibrl": 420.0, "residual": 500.0,
              "td3": 400.0, "temporl": 380.0}
    runs = [_run(m, CLEAN, 0, [0, j]) for m, j in finals.items()]
    biased = {"ours": 450.0, "dagger": 150.0, "jsrl": 250.0, "ibrl": 320.0, "residual": 500.0}
    runs += [_run(m, ("bias", 0.5), 0, [0, j]) for m, j in biased.items()]
    runs.append(_run("ours", ("obs_noise", 0.3), 0, [0, 10]))  # a cell with Ours alone
    j_expert = {(k, s, 0): 250.0 for k, s in [CLEAN, ("bias", 0.5), ("obs_noise", 0.3)]}
    report = degrade_report.Report(runs, j_expert)
    assert degrade_report.provisional_cells(report, "paper") == [("bias", 0.5)]
    (head, line) = degrade_report.blocks(report, "paper", [])["answer"].splitlines()
    assert head.startswith("Provisional: not every seed") and "bias 0.5, with the clean" in head
    # bias 0.5, J_ref 480 (Ours, clean): Ours (450 - 250) / 230 = 0.87 is the highest; JSRL
    # at the expert's 250 scores 0, so only IBRL (320) also beats it; Ours alone beats TD3's 400
    assert line.startswith("- bias at its strongest level run (bias 0.5): highest IQM Ours (0.87")
    assert "above the degraded expert (score > 0): Ours, IBRL;" in line
    assert "pays off (a final return above the best method without one, TD3 at 400.0) for: Ours;" in line
    assert "this one: Ours 480.0 → 450.0 (the gentlest), DAgger 300.0 → 150.0 (the steepest)." in line
    assert "obs_noise" not in line  # that cell lacks methods: not read
    without_ibrl = degrade_report.Report([r for r in runs if r.name != "ibrl-('bias', 0.5)-s0"],
                                         j_expert)
    assert degrade_report.provisional_cells(without_ibrl, "paper") == []
    assert degrade_report.blocks(without_ibrl, "paper", [])["answer"].strip() == degrade_report.NOT_RUN
    assert degrade_report.blocks(report, "smoke", [])["answer"].strip() == degrade_report.NOT_RUN


def test_a_cell_whose_expert_still_scores_j_ref_has_no_score_and_says_so():
    from tte.platform.report import degrade_report

    runs = [_run("td3", None, 0, [0, 400]), _run("dagger", CLEAN, 0, [0, 500]),
            _run("ours", CLEAN, 0, [0, 480]), _run("ours", ("bias", 0.5), 0, [0, 450]),
            _run("dagger", ("bias", 0.5), 0, [0, 300])]
    report = degrade_report.Report(runs, {(k, s, 0): 500.0 for k, s in (CLEAN, ("bias", 0.5))})
    assert report.expert_at_reference(("bias", 0.5)) and not report.expert_at_reference(("bias", 0.25))
    assert "J_expert = J_ref for every seed in clean, bias 0.5:" in " ".join(
        degrade_report.setup_text(report, "paper"))
    (line,) = degrade_report.answer_text(report, "paper", all_ran=True)
    assert line.startswith("- bias at its strongest (bias 0.5): no score is defined (the degraded "
                           "expert scores 500.0, J_ref itself); trusting the expert pays off (a "
                           "final return above the best method without one, TD3 at 400.0) for: Ours;")
    assert "this one: Ours 480.0 → 450.0 (the gentlest), DAgger 500.0 → 300.0 (the steepest)." in line


def test_the_experts_table_lists_every_cell_and_seed_of_the_grid():
    from tte.platform.report import degrade_report

    grid = degrade_report.grid_experts("paper")
    assert len(grid) == 7 * 3 and ("mismatch", 0.15, 2) in grid and ("none", 0.0, 0) in grid
    report = degrade_report.Report([_run("td3", None, 0, [0, 400])],
                                   {("none", 0.0, 0): 500.0, ("bias", 0.5, 0): 480.0,
                                    ("bias", 0.5, 1): 460.0})
    assert degrade_report.experts_table(report) == [
        "| cell | J_expert, seed 0 | J_expert, seed 1 | mean |", "|---|---|---|---|",
        "| clean | 500.0 | – | 500.0 |", "| bias 0.5 | 480.0 | 460.0 | 470.0 |"]
    report.runs.append(_run("ours", ("bias", 0.5), 0, [0, 450]))
    assert report.line_expert("ours", ("bias", 0.5)) == 480.0  # its seed's, not the cell's mean
    assert report.expert_over_run_seeds(("bias", 0.5)) == 480.0  # the figure's: seed 0 alone ran
    report.runs.append(_run("dagger", ("bias", 0.5), 1, [0, 300]))
    assert report.expert_over_run_seeds(("bias", 0.5)) == 470.0
    assert report.line_expert("ours", ("bias", 0.5)) == 480.0
    assert math.isnan(report.expert_over_run_seeds(("obs_noise", 0.3)))  # nothing ran there
    report.j_expert[("none", 0.0, 1)] = 300.0  # a seed only the reference TD3 ran (none here)
    report.runs.append(_run("td3", None, 1, [0, 400]))
    report.runs.append(_run("ours", CLEAN, 0, [0, 450]))
    assert report.expert_over_run_seeds(CLEAN) == 500.0  # TD3's seed 1 is no line's expert


def test_each_baselines_paper_claim_is_set_against_td3_in_the_clean_cell():
    from tte.platform.report import degrade_papers, degrade_report, stats

    runs = [_run("td3", None, s, [0, j]) for s, j in enumerate([400, 410, 420])]
    runs.append(_run("jsrl", CLEAN, 0, [0, 300]))
    ibrl = _run("ibrl", CLEAN, 0, [0, 405])
    ibrl.eval_hybrid = ([0, 100000], [0, 500])  # its hybrid with the clean expert
    runs.append(ibrl)
    report = degrade_report.Report(runs, {})
    jsrl, ibrl_alone, hybrid = degrade_papers.papers_text(report)
    assert jsrl == ("- Uchendu et al. (2022) report Jump-Start RL above the same learner from "
                    "scratch. Clean cell: JSRL ends at 300.0 (mean of 1 seed), TD3 at 410.0 "
                    "(3 seeds); P(> TD3) 0.00 (no interval): contradicts it, direction only.")
    assert "IBRL ends at 405.0" in ibrl_alone and "P(> TD3) 0.33 (no interval)" in ibrl_alone
    assert "IBRL's hybrid (clean expert) ends at 500.0" in hybrid and hybrid.endswith(
        "P(> TD3) 1.00 (no interval): agrees, direction only.")
    assert degrade_papers.paper_verdict(stats.Estimate(0.3, 0.1, 0.45, 5, True)) == "contradicts it"
    assert degrade_papers.paper_verdict(stats.Estimate(0.7, 0.55, 0.9, 5, True)) == "agrees"
    assert "CI spans" in degrade_papers.paper_verdict(stats.Estimate(0.7, 0.4, 0.9, 5, True))
    assert degrade_papers.papers_text(degrade_report.Report(runs[3:], {}))[0].startswith(
        "No finished TD3 trial")


def test_a_pack_member_is_degraded_as_its_single_seed_trial():
    from tte.algorithms import build_config

    small = dict(beta_horizon=100, steps_per_iteration=50, learning_starts=50, eval_interval=50,
                 eval_episodes=1, batch_size=16, hidden=(8, 8))
    algo = build_config("ours", "cartpole", expert=RecordingExpert(), member_seeds=[3, 4],
                        degrade=("bias", 0.5), **small).build_algo()
    try:  # each member's bias is its own seed's, as a single-seed trial with that seed draws it
        biases = [m.env._expert_or_factory.bias for m in algo.pack.members]
        np.testing.assert_array_equal(biases[0], action_bias(0.5, 1, 3))
        np.testing.assert_array_equal(biases[1], action_bias(0.5, 1, 4))
    finally:
        algo.stop()
    algo = build_config("ours", "cartpole", expert=RecordingExpert(), member_seeds=[3, 4],
                        degrade=("obs_noise", 0.3), **small).build_algo()
    try:  # obs_noise members are evaluated on the clean and on their own noisy env
        assert all(any(isinstance(e, NoisyObservation) for e in _chain(m.noisy_eval_env))
                   for m in algo.pack.members)
        members = algo.train()["tte_pack"]
        assert all(math.isfinite(m["eval_noisy_return_mean"]) for m in members)
    finally:
        algo.stop()


def test_scores_pooled_over_the_degraded_cells_have_their_interval_at_three_seeds():
    """Two degraded cells of 3 seeds: no cell has an interval of its own, the pool (6 runs,
    each cell's resampled on its own) does; P(Ours > DAgger) is 1 where Ours is above in every
    pairing of every cell."""
    from tte.platform.report import degrade_report, stats

    cells = [("bias", 0.5), ("obs_noise", 0.3)]
    runs = [_run("td3", None, s, [0, 400]) for s in range(3)]
    runs += [_run("ours", CLEAN, s, [0, 500]) for s in range(3)]
    for c in cells:
        runs += [_run("ours", c, s, [0, 400 + 20 * s]) for s in range(3)]
        runs += [_run("dagger", c, s, [0, 300 + 10 * s]) for s in range(3)]
    j_expert = {(k, sg, seed): 300.0 for k, sg in [CLEAN, *cells] for seed in range(3)}
    report = degrade_report.Report(runs, j_expert)
    assert report.degraded_cells("ours", "dagger") == sorted(cells)
    ours, n = report.pooled_iqm("ours")
    assert n == 2 and ours.n == 3 and ours.interval
    # (400, 420, 440 - 300) / 200 in each cell: IQM of [0.5, 0.6, 0.7] twice = 0.6
    assert ours.point == pytest.approx(0.6) and 0.5 <= ours.lo < 0.6 < ours.hi <= 0.7
    assert not report.iqm("ours", cells[0]).interval  # one cell alone: the range
    poi = report.pooled_improvement("dagger")
    assert poi.point == 1.0 and poi.interval and poi.lo == 1.0
    assert report.pooled_improvement("ours") is None
    rows = degrade_report.pooled_table(report)
    assert rows[2].startswith("| Ours | 2 | 3 | 0.60 [95 % CI ") and rows[3].startswith("| DAgger | 2 | 3 | ")
    assert len(rows) == 4  # TD3 uses no expert: not pooled
    assert not stats.has_interval(3, 1, pooled=True) and stats.has_interval(3, 2, pooled=True)
    assert not stats.has_interval(1, 6, pooled=True) and not stats.has_interval(3, 2)


def test_the_figures_lines_step_aside_of_sigma_centred_on_it():
    from tte.platform.report.degrade_figures import DODGE, dodged

    xs = [0.0, 0.25, 0.5]
    step = DODGE * 0.5
    assert dodged(xs, 1, 3) == xs  # the middle line of three sits on the levels
    assert dodged(xs, 0, 3) == pytest.approx([x - step for x in xs])
    assert dodged(xs, 1, 2) == pytest.approx([x + step / 2 for x in xs])
    assert dodged(xs, 0, 1) == xs


def test_the_grid_so_far_counts_each_lines_finished_seeds_and_says_what_is_left():
    from tte.platform.report.degrade_progress import progress_table
    from tte.sweeps.definitions import load

    points = load("degrade", "paper").points()
    assert len(points) == 7 * 5 * 3 + 2 * 3
    finished = {"ours-mpc-cartpole-s0", "ours-mpc-cartpole-s2", "td3-cartpole-s1",
                "dagger-mpc_mismatched_strong-cartpole-mismatch0.15-s0"}
    table = progress_table(points, finished, "`make repro-degrade`")
    assert table[0].startswith("| cell | Ours | DAgger | JSRL | IBRL | Residual")
    assert table[2] == "| clean | 2/3 | 0/3 | 0/3 | 0/3 | 0/3 | 1/3 | 0/3 |"
    assert table[3] == "| bias 0.25 | 0/3 | 0/3 | 0/3 | 0/3 | 0/3 | – | – |"  # no reference there
    assert table[-3] == "| mismatch 0.15 | 0/3 | 1/3 | 0/3 | 0/3 | 0/3 | – | – |"
    assert table[-1].startswith("4 of the grid's 111 seed-trials have finished.")
    assert "`make repro-degrade` runs the other 107" in table[-1]
    every = progress_table(points, {p.name for p in points}, "`make repro-degrade`")
    assert every[-1] == "All 111 seed-trials of the grid have finished."


def test_the_time_left_shares_a_packs_wall_time_among_its_seeds():
    from dataclasses import replace

    from tte.platform.report.degrade_progress import progress_table, seconds_per_seed, time_left
    from tte.sweeps.definitions import load

    def timed(method, cell, seed, wall, started, pack="3"):
        run = _run(method, cell, seed, [0.0, 1.0])
        run.params["seeds_per_trial"] = pack
        return replace(run, wall_s=wall, parent_run="run-a", provenance={"started": started})

    runs = [timed("ours", None, 0, 1000.0, "t0", pack="1"),       # alone: 1000 s a seed
            timed("ours", ("bias", 0.5), 1, 3000.0, "t1"),        # one pack of two (its members'
            timed("ours", ("bias", 0.5), 2, 3000.0, "t1+1s"),     # runs open a second apart):
            timed("dagger", ("bias", 0.5), 0, 600.0, "t1")]       # 1500 s a seed; other method
    per_seed = seconds_per_seed(runs)
    assert per_seed == {"ours": pytest.approx((1000 + 1500 + 1500) / 3), "dagger": 600.0}

    points = load("degrade", "paper").points()
    finished = {"ours-mpc-cartpole-s0", "ours-mpc-cartpole-bias0.5-s1"}
    seconds, untimed = time_left(points, finished, per_seed)
    rest = [p.method for p in points if p.name not in finished]
    assert rest.count("ours") == 19 and rest.count("dagger") == 21
    assert seconds == pytest.approx(19 * 4000 / 3 + 21 * 600)
    assert untimed == ["jsrl", "ibrl", "residual", "td3", "temporl"]
    table = progress_table(points, finished, "`make repro-degrade`", per_seed)
    assert f"about {seconds / 3600:.0f} h of trial time" in table[-1]
    assert "Ours 0.37 h" in table[-1] and "not counted: JSRL" in table[-1]


def test_the_time_left_counts_only_the_trials_hosted_as_the_rest_will_be():
    from dataclasses import replace

    from tte.platform.report.degrade_progress import seconds_per_seed

    def timed(method, seed, wall, started, hosting=None):
        run = _run(method, ("bias", 0.5), seed, [0.0, 1.0])
        run.params["seeds_per_trial"] = "3"
        prov = {"started": started} | ({"expert_hosting": hosting} if hosting else {})
        return replace(run, wall_s=wall, parent_run="run-a", provenance=prov)

    runs = [timed("ours", 0, 1000.0, "t0"),                       # before the tag: not known
            timed("ours", 1, 900.0, "t1", "service"),
            timed("ours", 2, 1600.0, "t2", "in_process"),         # a pack of two,
            timed("ours", 3, 1600.0, "t2", "in_process"),         # 800 s a seed
            timed("ibrl", 0, 2000.0, "t3", "service"),            # no in-process trial:
            timed("ibrl", 1, 1000.0, "t4")]                       # all of its trials count
    assert seconds_per_seed(runs) == {"ours": 800.0, "ibrl": 1500.0}
    assert seconds_per_seed(runs, "service") == {"ours": 900.0, "ibrl": 2000.0}


def test_the_rest_of_the_grid_runs_with_the_target_that_continues_where_it_stopped():
    from tte.platform.report.degrade_report import NOT_RUN, rest_command

    assert rest_command("paper") == ("`make repro-degrade` (`tte sweep degrade --scale paper "
                                     "--resume-or-start --in-process-experts`)")
    assert rest_command("smoke") == "`tte sweep degrade --scale smoke --resume-or-start`"
    assert "`make repro-degrade`" in NOT_RUN


def test_every_axis_degrades_rightwards_with_or_without_its_clean_cell():
    from tte.platform.report.degrade_figures import drawn_right_to_left

    assert drawn_right_to_left("mismatch", [0.15, 0.3, 0.5])
    assert drawn_right_to_left("mismatch", [0.15, 0.3])  # no clean cell run yet
    assert not drawn_right_to_left("bias", [0.0, 0.25, 0.5])
    assert not drawn_right_to_left("obs_noise", [0.15, 0.3])


def test_the_answer_names_one_method_once_when_it_alone_has_a_drop():
    from tte.platform.report import degrade_report

    runs = [_run("td3", CLEAN, 0, [0, 400]), _run("ours", CLEAN, 0, [0, 420]),
            _run("ours", ("bias", 0.5), 0, [0, 460])]
    report = degrade_report.Report(runs, {(k, s, 0): 200.0 for k, s in (CLEAN, ("bias", 0.5))})
    (line,) = degrade_report.answer_text(report, "paper", all_ran=True)
    assert line.endswith("final return from the clean cell to this one: Ours 420.0 → 460.0.")
