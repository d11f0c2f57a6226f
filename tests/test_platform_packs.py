"""Seed packs (``--pack-seeds K``): the grid groups each configuration's seeds into packs of
K consecutive seeds, and every member is tracked (its own MLflow run) and archived (its
own record) as the single-seed trial it stands for; a failing member ends alone; a
``--resume-or-start`` runs only the members the archive lacks.  The Tune → MLflow →
archive path runs with the synthetic trainable (``--dry-run``), which reports packs as
the learner does (docs/interfaces.md)."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

import tte.sweeps as sweeps
from tte.platform.run.grid import param_space, point_config
from tte.platform.track import read
from tte.platform.track.callback import MLflowTrackingCallback
from tte.platform.track.store import client
from tte.sweeps import SweepError
from tte.sweeps.packs import describe, packs, seeds_label

REPO = Path(__file__).resolve().parents[1]


def _configs(spec) -> list[dict]:
    return param_space(spec)["tte"]["grid_search"]


# ------------------------------------------------------------------------------- the grid

def test_packs_cut_each_configurations_seeds_into_consecutive_groups():
    spec = sweeps.load("cartpole", "smoke", seeds=5, seeds_per_trial=2)
    single = sweeps.load("cartpole", "smoke", seeds=5)
    ours = [c for c in _configs(spec) if c["params"]["method"] == "ours"
            and c["params"]["expert"] == "mpc"]
    assert [c["name"] for c in ours] == ["ours-mpc-cartpole-s0-s1", "ours-mpc-cartpole-s2-s3",
                                         "ours-mpc-cartpole-s4"]  # the last pack is smaller
    assert [[m["seed"] for m in c["members"]] for c in ours] == [[0, 1], [2, 3], [4]]
    by_name = {p.name: p for p in single.points()}
    for config in _configs(spec):
        for m in config["members"]:  # a member is the single-seed trial, plus the pack size
            assert m["params"] == {**by_name[m["name"]].params(), "seeds_per_trial": "2"}
            assert config["seed"] == config["members"][0]["seed"]
    members = sorted(m["name"] for c in _configs(spec) for m in c["members"])
    assert members == sorted(by_name)  # every grid point in exactly one pack
    assert len(_configs(spec)) == 18 and "30 trials in 18 packs of up to 2 seeds" in describe(spec)


def test_one_seed_per_trial_is_the_grid_without_packs():
    spec = sweeps.load("cartpole", "smoke", seeds=3)
    assert spec.seeds_per_trial == 1
    assert sweeps.load("cartpole", "smoke", seeds=3, seeds_per_trial=1) == spec
    services = set(spec.service_expert_names())
    expected = [point_config(p, services) for p in spec.points()]
    got = _configs(spec)
    assert [c["name"] for c in got] == [c["name"] for c in expected]
    assert [c["params"] for c in got] == [c["params"] for c in expected]
    assert not any("members" in c or "seeds_per_trial" in c["params"] for c in got)


def test_every_method_of_the_table_packs():
    """The degradation sweep's paper scale packs each cell's 3 seeds of every method, the
    guided ones (JSRL, IBRL, residual RL) too."""
    spec = sweeps.load("degrade", "paper")
    assert spec.seeds_per_trial == 3
    assert all(p.packed and p.seeds == [0, 1, 2] for p in packs(spec))
    assert len(packs(spec)) == 5 * 7 + 2  # td3, temporl: the clean cell only
    assert "one seed per trial" not in describe(spec)


def test_a_method_that_cannot_pack_keeps_one_seed_per_trial(monkeypatch):
    """A row with ``packable=False``: in a packed sweep each of its seeds is its own trial,
    with the single-seed params, and the other methods are packed."""
    from tte.algorithms import methods

    monkeypatch.setitem(methods.METHODS, "jsrl", replace(methods.METHODS["jsrl"], packable=False))
    spec = sweeps.load("degrade", "paper")
    by_method: dict[str, list] = {}
    for pack in packs(spec):
        by_method.setdefault(pack.lead.method, []).append(pack)
    jsrl = by_method["jsrl"]
    assert all(not p.packed and len(p.members) == 1 for p in jsrl)
    assert len(jsrl) == 7 * 3  # every cell, every seed
    assert all("seeds_per_trial" not in p.lead.params() for p in jsrl)
    assert all("members" not in c for c in _configs(spec) if c["params"]["method"] == "jsrl")
    for method in ("ours", "dagger", "ibrl", "residual", "td3", "temporl"):
        assert all(p.packed and p.seeds == [0, 1, 2] for p in by_method[method])
    assert len(packs(spec)) == 6 * 7 - 2 * 6 + 7 * 3  # td3, temporl: one cell
    assert "(jsrl: one seed per trial)" in describe(spec)
    assert spec.single_seed_methods == ("jsrl",)  # saved with the spec: a resume keeps it


def _saved_by_an_older_version(spec, exp_dir: Path, single_seed: tuple[str, ...], **legacy) -> None:
    """``exp_dir`` as a version before ``single_seed_methods`` saved ``spec``: its pickle
    without the field (``legacy`` fields instead) and the trial names of its packing."""
    import pickle

    from tte.platform.locations import SPEC_FILE, SPEC_JSON

    names = [p.name for p in packs(replace(spec, single_seed_methods=single_seed))]
    old = replace(spec)
    del old.__dict__["single_seed_methods"]
    old.__dict__.update(legacy)
    exp_dir.mkdir(parents=True)
    (exp_dir / SPEC_FILE).write_bytes(pickle.dumps(old))
    (exp_dir / SPEC_JSON).write_text(json.dumps({"trial_names": names}))


@pytest.mark.parametrize("single_seed", [("jsrl", "ibrl", "residual"), ("jsrl", "ibrl"), ()])
def test_a_spec_saved_by_an_older_version_resumes_with_the_packs_it_ran(tmp_path, single_seed):
    """Runs saved before the spec kept ``single_seed_methods`` kept some methods at one seed
    per trial (JSRL, IBRL and residual RL under the first rule; fewer later): resumed, a run
    keeps its trial list (``param_space`` with the saved order), read off its trial names."""
    from tte.platform.run.resume import load_saved_spec, saved_trial_order

    spec = sweeps.load("degrade", "paper")
    _saved_by_an_older_version(spec, tmp_path / "run", single_seed, split_unpackable=True)
    saved = load_saved_spec(tmp_path / "run")
    assert "split_unpackable" not in saved.__dict__
    assert saved.single_seed_methods == single_seed
    order = saved_trial_order(tmp_path / "run")
    assert [c["name"] for c in param_space(saved, order)["tte"]["grid_search"]] == order
    assert replace(saved, skip=()).single_seed_methods == single_seed
    assert len(order) == (7 * 5 + 2) - 7 * len(single_seed) + 7 * 3 * len(single_seed)


def test_only_the_members_that_did_not_fail_are_evaluated_as_a_pack_finishes():
    from types import SimpleNamespace

    from tte.platform.run.runner import ArchiveFinishedCallback

    members = [{"seed": s, "name": f"ours-s{s}"} for s in (0, 1, 2)]
    trial = SimpleNamespace(config={"tte": {"members": members}}, last_result={"tte_pack": [
        {"seed": 0, "status": "running"}, {"seed": 1, "status": "failed"},
        {"seed": 2, "status": "running"}]})
    assert ArchiveFinishedCallback.finished_agents(trial) == ["ours-s0", "ours-s2"]
    single = SimpleNamespace(config={"tte": {"name": "ours-s0"}}, last_result={})
    assert ArchiveFinishedCallback.finished_agents(single) is None


def test_pack_names_say_their_seeds():
    assert seeds_label([3]) == "s3"
    assert seeds_label([0, 1, 2]) == "s0-s2"
    assert seeds_label([0, 5, 7]) == "s0+s5+s7"
    spec = sweeps.custom("listed", env="cartpole", methods=["td3"], seeds=[0, 5, 7, 8],
                         steps=100, seeds_per_trial=3)
    assert [p.name for p in packs(spec)] == ["td3-cartpole-s0+s5+s7", "td3-cartpole-s8"]


def test_finished_members_leave_their_pack_and_the_other_packs_keep_theirs():
    spec = sweeps.custom("left", env="cartpole", methods=["td3"], seeds=6, steps=100,
                         seeds_per_trial=3)
    done = replace(spec, skip=("td3-cartpole-s0", "td3-cartpole-s1", "td3-cartpole-s2",
                               "td3-cartpole-s4"))
    assert [(p.name, p.seeds) for p in packs(done)] == [("td3-cartpole-s3+s5", [3, 5])]


@pytest.mark.parametrize("bad", [0, -2, 2.5, "3", True])
def test_a_bad_pack_size_is_one_clear_error(bad, tmp_path):
    with pytest.raises(SweepError, match="seeds_per_trial must be a positive integer"):
        sweeps.custom("bad", env="cartpole", methods=["td3"], seeds=2, steps=100,
                      seeds_per_trial=bad)
    path = tmp_path / "bad.yaml"
    path.write_text("grid: {method: [td3], env: [cartpole]}\n"
                    f"scales: {{smoke: {{steps: 100, seeds_per_trial: {json.dumps(bad)}}}}}\n")
    with pytest.raises(SweepError, match="seeds_per_trial must be a positive integer"):
        sweeps.load(str(path), "smoke")


def test_pack_seeds_on_the_command_line(tmp_path):
    """Bad ``--pack-seeds``: one line on stderr, exit 2, Ray never started; a good one
    reaches the spec and the resume hint, as a ``make`` variable too."""
    script = ("import contextlib, io, json, sys\n"
              "from tte.platform.cli import main\n"
              "out = []\n"
              "for k in ['0', '-1', '2.5', 'two']:\n"
              "    err = io.StringIO()\n"
              "    with contextlib.redirect_stderr(err):\n"
              "        rc = main(['sweep', 'cartpole', '--pack-seeds', k])\n"
              "    ray = sys.modules.get('ray')\n"
              "    out.append([rc, err.getvalue(), bool(ray and ray.is_initialized())])\n"
              "print(json.dumps(out))\n")
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         cwd=tmp_path, check=True, timeout=120)
    for (rc, err, ray_started), k in zip(json.loads(res.stdout), ["0", "-1", "2.5", "two"],
                                         strict=True):
        assert rc == 2 and not ray_started
        assert err == f"tte: error: argument --pack-seeds: must be a positive integer, got '{k}'\n"

    from tte.platform.cli import build_parser, resume_command, sweep_spec

    args = build_parser().parse_args(["sweep", "cartpole", "--scale", "paper", "--pack-seeds", "5"])
    assert sweep_spec(args).seeds_per_trial == 5
    make, tte = resume_command(args).removesuffix(")").split(" (or ")
    assert "PACK=5" in make.split() and "--pack-seeds 5" in tte
    make_n = subprocess.run(["make", "-n", *make.split()[1:]], cwd=REPO, capture_output=True,
                            text=True, check=True).stdout
    assert "--pack-seeds 5" in make_n and "--resume" in make_n


# ------------------------------------------------------- tracking: one run per member

class _PackTrial:
    """What the callback sees of a Tune trial of a pack of seeds 0 and 1."""

    trial_id = "p1"
    config = {"tte": {"name": "td3-x-s0-s1", "params": {"seed": "s0-s1"}, "members": [
        {"seed": s, "name": f"td3-x-s{s}", "params": {"seed": str(s), "seeds_per_trial": "2"}}
        for s in (0, 1)]}}

    def __str__(self) -> str:
        return "td3-x-s0-s1"


def _pack_result(steps: int, restored_at: int, failed_seed: int | None = None) -> dict:
    def member(seed: int) -> dict:
        failed = seed == failed_seed
        at = min(steps, 500) if failed else steps  # the failed member stopped at 500
        return {"seed": seed, "status": "failed" if failed else "running",
                "error": "ValueError: boom" if failed else None, "real_env_steps": at,
                "eval_return_mean": at / 10.0 + seed, "eval_at_steps": at,
                "attempt": float(restored_at), "restored_at_steps": restored_at}

    pack = [member(0), member(1)]
    return {"tte": dict(pack[0]), "tte_pack": pack}


def test_each_member_is_its_own_run_logged_only_once_checkpointed(tmp_path):
    """The callback's hooks in Tune's order for a pack: results, a checkpoint, more, a crash
    (retried from the checkpoint), member 1 failing at 500, the end."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    cb = MLflowTrackingCallback("packs", "/exp/packs", tracking_uri=uri, checkpointed_only=True)
    cb.setup()
    trial = _PackTrial()
    cb.on_trial_start(0, [trial], trial)
    for steps in (250, 500):
        cb.on_trial_result(0, [trial], trial, _pack_result(steps, 0))
    cb.on_checkpoint(0, [trial], trial, checkpoint=None)
    cb.on_trial_result(0, [trial], trial, _pack_result(750, 0))
    cb.on_trial_recover(0, [trial], trial)  # crashed: retried from 500
    for steps in (750, 1000):
        cb.on_trial_result(0, [trial], trial, _pack_result(steps, 500, failed_seed=1))
    (parent,) = read.parent_runs("packs", uri)
    runs = {r.info.run_name: r for r in read.child_runs(parent.info.run_id,
                                                        parent.info.experiment_id, uri)}
    assert sorted(runs) == ["td3-x-s0", "td3-x-s1"]  # no run for the pack itself
    assert all(r.info.status == "RUNNING" for r in runs.values())  # 750 not checkpointed
    cb.on_trial_complete(0, [trial], trial)
    c = client(uri)
    runs = {r.info.run_name: c.get_run(r.info.run_id) for r in runs.values()}
    assert runs["td3-x-s0"].data.params == {"seed": "0", "seeds_per_trial": "2"}
    assert runs["td3-x-s0"].info.status == "FINISHED"
    assert runs["td3-x-s1"].info.status == "FAILED"
    assert runs["td3-x-s1"].data.tags["tte.error"] == "ValueError: boom"
    for name, seed, steps in (("td3-x-s0", 0, [250, 500, 750, 1000]), ("td3-x-s1", 1, [250, 500])):
        run_id = runs[name].info.run_id
        assert read.metric_curve(run_id, "tte/real_env_steps", uri)[0] == steps
        assert read.metric_curve(run_id, "tte/eval_return_mean", uri) == (
            steps, [s / 10.0 + seed for s in steps])  # its own dict, not the pack's "tte"
        stored = [m.step for m in c.get_metric_history(run_id, "tte/real_env_steps")]
        assert sorted(stored) == steps  # each point once: nothing from the abandoned attempt
        assert not any(k.startswith(("tte/seed", "tte/status", "tte_member"))
                       for k in runs[name].data.metrics)


# ------------------------------------------------ the whole path, with the dry-run learner

DEFINITION = """
grid: {method: [td3], env: [cartpole]}
seeds: 3
scales:
  smoke: {steps: 1000, eval_interval: 250, steps_per_iteration: 250, checkpoint_every: 2,
          overrides: {synthetic_fail_seed: 1, synthetic_fail_seed_at: 3,
                      synthetic_fail_marker: %s}}
"""


@pytest.fixture
def dry_runs(tmp_path, monkeypatch, ray_local):
    """``tte sweep <def> --dry-run`` in this process, with its own runs dir, store and
    archive; ``fail=True``: seed 1 of a pack fails in its third iteration (once)."""
    from tte.platform import cli

    monkeypatch.setenv("TTE_RUNS_DIR", str(tmp_path / "runs"))
    monkeypatch.setenv("TTE_ARCHIVE_DIR", str(tmp_path / "archive"))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    marker = tmp_path / "failed-once"
    path = tmp_path / "packed.yaml"
    path.write_text(DEFINITION % json.dumps(str(marker)))

    def run(*flags: str, fail: bool = False) -> int:
        if fail:
            marker.unlink(missing_ok=True)
        else:
            marker.write_text("no failure")
        return cli.main(["sweep", str(path), "--dry-run", "--no-dashboard", *flags])

    run.uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    run.exp_root = tmp_path / "runs" / "ray_results" / "packed-dry-run"
    return run


def _children(uri: str) -> dict:
    parent = read.parent_runs("packed-dry-run", uri)[0]
    return {r.info.run_name: r for r in read.child_runs(parent.info.run_id,
                                                        parent.info.experiment_id, uri)}


def _tune_trials(exp_root: Path) -> list[list[str]]:
    """Each experiment's Tune trial names, oldest experiment first."""
    return [sorted(d.name.rsplit("_", 2)[0] for d in exp.iterdir() if d.is_dir())
            for exp in sorted(exp_root.iterdir())]


@pytest.mark.slow
def test_a_pack_fans_out_to_runs_and_records_like_single_seed_trials(dry_runs, capsys):
    """Seeds 0-1 as one pack and seed 2 alone, against the same sweep unpacked: the same
    trials, params (plus the pack size), curves and records; a failing member's run is
    FAILED while the others finish; ``--resume-or-start`` runs only the failed member."""
    from tte.platform.report import archive

    assert dry_runs("--seeds", "1") == 0  # seed 0 alone: the reference
    single = _children(dry_runs.uri)["td3-cartpole-s0"]
    (reference,) = archive.load("packed-dry-run", "smoke")
    ref_file = archive.record_path(reference, "packed-dry-run", "smoke")

    assert dry_runs("--pack-seeds", "2", fail=True) == 1  # a member failed: not all finished
    out = capsys.readouterr()
    assert "trial td3-cartpole-s1 failed: RuntimeError: synthetic failure of seed 1" in out.err
    assert "1 error, 2 terminated" in out.out
    assert _tune_trials(dry_runs.exp_root)[-1] == ["td3-cartpole-s0-s1", "td3-cartpole-s2"]
    runs = _children(dry_runs.uri)
    assert sorted(runs) == ["td3-cartpole-s0", "td3-cartpole-s1", "td3-cartpole-s2"]
    assert {n: r.info.status for n, r in runs.items()} == {
        "td3-cartpole-s0": "FINISHED", "td3-cartpole-s1": "FAILED", "td3-cartpole-s2": "FINISHED"}
    assert runs["td3-cartpole-s1"].data.tags["tte.error"] == "RuntimeError: synthetic failure of seed 1"
    packed = runs["td3-cartpole-s0"]
    assert packed.data.params == {**single.data.params, "seeds_per_trial": "2"}
    for key in ("tte/eval_return_mean", "tte/real_env_steps", "tte/train_return_mean"):
        assert read.metric_curve(packed.info.run_id, key, dry_runs.uri) == \
            read.metric_curve(single.info.run_id, key, dry_runs.uri)
    assert set(packed.data.metrics) == set(single.data.metrics)
    assert read.metric_curve(runs["td3-cartpole-s1"].info.run_id, "tte/real_env_steps",
                             dry_runs.uri)[0] == [250, 500]  # failed in iteration 3
    assert read.metric_curve(runs["td3-cartpole-s2"].info.run_id, "tte/eval_return_mean",
                             dry_runs.uri)[1] != read.metric_curve(
        packed.info.run_id, "tte/eval_return_mean", dry_runs.uri)[1]  # its own seed's curve

    records = {r.name: r for r in archive.load("packed-dry-run", "smoke")}
    assert sorted(records) == ["td3-cartpole-s0", "td3-cartpole-s2"]  # the failed one: none
    s0 = records["td3-cartpole-s0"]
    assert (s0.eval, s0.train) == (reference.eval, reference.train)
    assert s0.params["seeds_per_trial"] == "2"
    assert archive.record_path(s0, "packed-dry-run", "smoke") == ref_file  # one experiment
    record = json.loads(ref_file.read_text())
    assert set(record) == set(archive.to_record(reference))  # the single-seed format
    assert record["params"] == {**reference.params, "seeds_per_trial": "2"}

    assert dry_runs("--pack-seeds", "2", "--resume-or-start") == 0  # the fault is gone
    out = capsys.readouterr().out
    assert "ran every trial to its end: starting a new run for the 1 trial(s)" in out
    assert _tune_trials(dry_runs.exp_root)[-1] == ["td3-cartpole-s1"]
    assert sorted(r.name for r in archive.load("packed-dry-run", "smoke")) == [
        "td3-cartpole-s0", "td3-cartpole-s1", "td3-cartpole-s2"]


@pytest.mark.slow
def test_resume_or_start_runs_only_the_members_the_archive_lacks(dry_runs, capsys):
    """Seeds 0-2 finished as one pack; five seeds in packs of two then run seed 3 (its pack
    lost seed 2) and seed 4, and a pack all archived (0-1) not at all; packed seeds count
    as finished for an unpacked sweep too."""
    from tte.platform.report import archive

    assert dry_runs("--pack-seeds", "3") == 0
    assert _tune_trials(dry_runs.exp_root) == [["td3-cartpole-s0-s2"]]
    assert dry_runs("--seeds", "5", "--pack-seeds", "2", "--resume-or-start") == 0
    assert "(3 finished earlier, not run again) in 2 packs" in capsys.readouterr().out
    assert _tune_trials(dry_runs.exp_root)[-1] == ["td3-cartpole-s3", "td3-cartpole-s4"]
    assert len(archive.load("packed-dry-run", "smoke")) == 5
    assert dry_runs("--seeds", "5", "--resume-or-start") == 0  # unpacked: all done
    assert "all 5 trials of packed-dry-run [smoke] finished earlier" in capsys.readouterr().out


@pytest.mark.slow
def test_a_pack_retried_from_its_checkpoint_leaves_each_member_one_history(
        tmp_path, ray_local, monkeypatch):
    """Checkpoints every 2 iterations of 250 steps; the pack crashes in iteration 3 and Tune
    retries it from step 500: each member's run holds each point once, in order."""
    from tte.platform.run.trainables import SyntheticTrainable

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("TTE_RUNS_DIR", str(tmp_path / "runs"))
    spec = sweeps.custom("retried", env="cartpole", methods=["td3"], seeds=2, steps=1000,
                         eval_interval=250, steps_per_iteration=250, checkpoint_every=2,
                         seeds_per_trial=2, overrides={
                             "synthetic_fail_at": 3,
                             "synthetic_fail_marker": str(tmp_path / "crashed")})
    sweeps.run(spec, trainable=SyntheticTrainable, dashboard=False, tracking_uri=uri)
    assert (tmp_path / "crashed").read_text() == "500"  # it did crash, after step 500
    (parent,) = read.parent_runs("retried", uri)
    runs = read.child_runs(parent.info.run_id, parent.info.experiment_id, uri)
    assert sorted(r.info.run_name for r in runs) == ["td3-cartpole-s0", "td3-cartpole-s1"]
    c = client(uri)
    for run in runs:
        assert run.info.status == "FINISHED"
        points = sorted(c.get_metric_history(run.info.run_id, "tte/real_env_steps"),
                        key=lambda m: (m.timestamp, m.step))
        assert [m.step for m in points] == [250, 500, 750, 1000]
        restored = {m.step: m.value for m in
                    c.get_metric_history(run.info.run_id, "tte/restored_at_steps")}
        assert restored == {250: 0, 500: 0, 750: 500, 1000: 500}


# ----------------------------------------------------------- what refuses or reads a pack

def test_a_learner_without_packs_or_gpus_is_refused_before_ray_starts(monkeypatch):
    from tte.platform.run import runner

    spec = sweeps.custom("packed", env="cartpole", methods=["td3"], seeds=2, steps=100,
                         seeds_per_trial=2, gpus_per_trial=0.5)
    monkeypatch.setattr(runner, "learner_takes", lambda keyword: keyword != "member_seeds")
    with pytest.raises(SweepError, match=r"seed packs \(--pack-seeds\) needs build_config"):
        runner.check_inputs(spec)
    monkeypatch.setattr(runner, "learner_takes", lambda keyword: keyword != "device")
    with pytest.raises(SweepError, match="--gpus-per-trial needs build_config"):
        runner.check_inputs(spec)
    monkeypatch.setattr(runner, "learner_takes", lambda keyword: True)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setattr(runner, "cuda_available", lambda: False)
    with pytest.raises(SweepError, match="--gpus-per-trial needs a CUDA device") as refused:
        runner.check_inputs(spec)
    assert "\n" not in str(refused.value)
    monkeypatch.setattr(runner, "cuda_available", lambda: True)
    runner.check_inputs(spec)
    monkeypatch.undo()
    assert not runner.learner_takes("no_such_keyword") and runner.learner_takes("batch_size")


def test_gpus_per_trial_reaches_each_trials_config():
    spec = sweeps.custom("gpu", env="cartpole", methods=["td3"], seeds=2, steps=100)
    assert not any("device" in c for c in _configs(spec))
    gpu = replace(spec, gpus_per_trial=1.0)
    assert [c["device"] for c in _configs(gpu)] == ["cuda", "cuda"]
    with pytest.raises(SweepError, match="gpus_per_trial must be a number >= 0"):
        replace(spec, gpus_per_trial=-1)
    from tte.platform.cli import UsageError, build_parser

    with pytest.raises(UsageError, match="must be a positive number, got '0'"):
        build_parser().parse_args(["sweep", "cartpole", "--gpus-per-trial", "0"])


def test_evaluate_reads_each_member_of_a_pack(monkeypatch, tmp_path):
    from tte.platform.report import trials
    from tte.platform.report.data import PlotError

    config = {"name": "td3-cartpole-s0-s1", "members": [
        {"seed": 0, "name": "td3-cartpole-s0"}, {"seed": 1, "name": "td3-cartpole-s1"}]}
    assert trials.agents(config, "dir") == [("td3-cartpole-s0", 0), ("td3-cartpole-s1", 1)]
    assert trials.agents({"name": "td3-cartpole-s0"}, "dir") == [("td3-cartpole-s0", None)]
    one = {"name": "td3-cartpole-s4", "members": [{"seed": 4, "name": "td3-cartpole-s4"}]}
    assert trials.agents(one, "dir") == [("td3-cartpole-s4", None)]  # trained alone
    ckpt = tmp_path / "checkpoint_000001"
    monkeypatch.setattr(trials, "load_policy", lambda checkpoint, member=0: (checkpoint, member))
    assert trials.newest_policy([ckpt], member=1) == ((ckpt, 1), ckpt)
    monkeypatch.setattr(trials, "load_policy", lambda checkpoint: checkpoint)
    with pytest.raises(PlotError, match="holds a seed pack"):
        trials.newest_policy([ckpt], member=1)
    assert trials.newest_policy([ckpt]) == (ckpt, ckpt)


def _use_fake_learner(monkeypatch, algo: object, calls: list[dict] | None = None) -> None:
    """``tte.algorithms.build_config`` builds ``algo`` (its kwargs appended to ``calls``)."""
    import tte.algorithms

    class FakeConfig:
        @staticmethod
        def algo_class(config, storage):
            return algo

    def build_config(method, env, expert=None, **kwargs):
        if calls is not None:
            calls.append(kwargs)
        return FakeConfig()

    monkeypatch.setattr(tte.algorithms, "build_config", build_config, raising=False)


class _StoppableAlgo:
    def stop(self):
        pass


def test_the_learner_trainable_passes_the_members_and_follows_the_slowest(monkeypatch):
    """``TTETrainable`` with a stand-in learner: ``member_seeds`` reaches ``build_config``;
    ``result["tte"]`` is the running member with the fewest steps; done once every running
    member has run its budget (a failed member no longer counts)."""
    from tte.platform.run.trainables import TTETrainable

    calls: list[dict] = []
    results = iter([
        [(0, "running", 500), (1, "running", 250)],
        [(0, "running", 1000), (1, "failed", 250)],
    ])

    class FakeAlgo(_StoppableAlgo):
        real_steps = [1000, 250]

        def train(self):
            pack = [{"seed": s, "status": st, "error": None if st == "running" else "boom",
                     "real_env_steps": n} for s, st, n in next(results)]
            return {"tte": dict(pack[0]), "tte_pack": pack}

    _use_fake_learner(monkeypatch, FakeAlgo(), calls)
    spec = sweeps.custom("fake", env="cartpole", methods=["td3"], seeds=2, steps=1000,
                         seeds_per_trial=2)
    (config,) = _configs(spec)
    trainable = TTETrainable(config={"tte": config})
    assert calls[0]["member_seeds"] == [0, 1] and calls[0]["seed"] == 0
    first = trainable.step()
    assert first["tte"]["seed"] == 1 and not first["done"]  # the slowest running member
    assert all("attempt" in m and "restored_at_steps" in m for m in first["tte_pack"])
    second = trainable.step()
    assert second["tte"]["seed"] == 0 and second["done"]  # seed 1 failed: seed 0 is done
    single = TTETrainable(config={"tte": point_config(
        replace(spec, seeds_per_trial=1).points()[0], set())})
    assert "member_seeds" not in calls[-1] and single.member_seeds is None


def test_a_pack_left_with_one_seed_reports_it_as_its_only_member(monkeypatch):
    """A pack of one (the last of a cut, or the one left after the archive took the others)
    trains as a single-seed trial (``build_config`` with one member seed): the trainable
    still reports it as the pack's one member, as the tracking of a pack expects."""
    from tte.platform.run.trainables import TTETrainable

    class SingleAlgo(_StoppableAlgo):  # what build_config gives for member_seeds=[4]: no "tte_pack"
        def train(self):
            return {"tte": {"real_env_steps": 1000, "eval_return_mean": 7.0}}

    _use_fake_learner(monkeypatch, SingleAlgo())
    spec = sweeps.custom("fake", env="cartpole", methods=["td3"], seeds=5, steps=1000,
                         seeds_per_trial=2)
    last = _configs(spec)[-1]
    assert [m["seed"] for m in last["members"]] == [4]
    result = TTETrainable(config={"tte": last}).step()
    (member,) = result["tte_pack"]
    assert (member["seed"], member["status"], member["eval_return_mean"]) == (4, "running", 7.0)
    assert result["tte"]["real_env_steps"] == 1000 and result["done"]
