"""The results report: the verdict rule on small archives, the claims file, and
docs/results.md regenerated from the committed results."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
import yaml

from tte.platform.report import archive
from tte.platform.report.claims import (
    CLAIMS_FILE,
    DIRECTION,
    NOT_REPRODUCED,
    NOT_TESTED,
    REPRODUCED,
    judge,
    load_claims,
    run_tests,
)
from tte.platform.report.data import RunData
from tte.platform.report.document import DOC, fill, render
from tte.platform.report.evidence import gather

RUN = "paper-20260101-000000"


def _trial(root: Path, sweep: str, method: str, seed: int, values: list[float],
           expert: str = "none", env: str = "cartpole", steps: int = 100_000) -> RunData:
    name = f"{method}-{expert}-{env}-s{seed}"
    params = {"sweep": sweep, "method": method, "expert": expert, "env": env,
              "seed": str(seed), "steps": str(steps), "beta_schedule": "default",
              "eval_interval": "5000", "scale": "paper"}
    grid = [5000 * i for i in range(len(values))]
    run = RunData(params, (grid, values), (grid, values), steps_done=float(steps), wall_s=100.0,
                  name=name, parent_run=RUN)
    path = archive.record_path(run, sweep, "paper", root)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(archive.to_record(run)))
    (path.parent / archive.PLOT_FILE).write_text(json.dumps(
        {"panels": ["env", "expert"], "lines": ["method"], "labels": {}, "threshold": 500,
         "method_labels": {"ours": "Ours", "td3": "TD3"}}))
    return run


def _claim(kind: str, **test) -> dict:
    return {"id": "x", "sweep": "cartpole", "tests": [{"kind": kind, "name": kind,
            "subject": {"method": "ours", "expert": "mpc"}, **test}]}


def _curve(reach_at: int, n: int = 21) -> list[float]:
    return [500.0 if i >= reach_at else 100.0 for i in range(n)]


def test_the_verdict_rule():
    assert judge(False, True) == NOT_REPRODUCED
    assert judge(True, False) == DIRECTION
    assert judge(True, True) == REPRODUCED


@pytest.mark.parametrize("seeds, ours_at, td3_at, verdict", [
    (3, 4, 12, DIRECTION),       # the paper's way, but 3 seeds: no interval
    (6, 4, 12, REPRODUCED),      # every Ours seed before every TD3 seed, 6 seeds: CI above 1/2
    (6, 12, 4, NOT_REPRODUCED),  # the other way
    (3, 30, 30, NOT_REPRODUCED),  # Ours never holds 500 within the paper's full budget
])
def test_sooner(tmp_path, seeds, ours_at, td3_at, verdict):
    for s in range(seeds):
        _trial(tmp_path, "cartpole", "ours", s, _curve(ours_at + s % 2), expert="mpc")
        _trial(tmp_path, "cartpole", "td3", s, _curve(td3_at + s % 2))
    claim = _claim("sooner", reference={"method": "td3"})
    (outcome,) = run_tests(gather([claim], tmp_path), claim)
    assert outcome.verdict == verdict, outcome.measured
    missed = "Ours does not hold 500 within the paper's budget" in outcome.measured
    assert missed == (ours_at == 30)


@pytest.mark.parametrize("seeds, ours_at, td3_at, verdict", [
    (6, [4], [4], REPRODUCED),           # every pairing ties: P = 1/2 on every resample
    (3, [4], [4], DIRECTION),            # the same with 3 seeds: no interval
    (6, [4, 5], [4], NOT_REPRODUCED),    # half the seeds one evaluation later: P = 1/4
    (6, [12], [4], NOT_REPRODUCED),      # always later: P = 0
    (6, [3], [4], REPRODUCED),           # sooner is not slower
])
def test_not_hurt_is_a_non_inferiority_test(tmp_path, seeds, ours_at, td3_at, verdict):
    for s in range(seeds):
        _trial(tmp_path, "cartpole", "ours", s, _curve(ours_at[s % len(ours_at)]), expert="mpc")
        _trial(tmp_path, "cartpole", "td3", s, _curve(td3_at[s % len(td3_at)]))
    claim = _claim("not_hurt", reference={"method": "td3"})
    (outcome,) = run_tests(gather([claim], tmp_path), claim)
    assert outcome.verdict == verdict, outcome.measured
    assert "not slower: P(sooner)'s CI above 0.25" in outcome.measured


def test_a_short_budget_or_an_unconverged_baseline_is_not_tested(tmp_path):
    for s in range(3):  # 20k of the paper's 100k: neither holds 500
        _trial(tmp_path, "cartpole", "ours", s, _curve(30, 5), expert="mpc", steps=20_000)
        _trial(tmp_path, "cartpole", "td3", s, _curve(30, 5), steps=20_000)
    claim = _claim("sooner", reference={"method": "td3"})
    (outcome,) = run_tests(gather([claim], tmp_path), claim)
    assert outcome.verdict == NOT_TESTED and "the claim needs 100k" in outcome.measured
    hurt = _claim("hurt", reference={"method": "td3"})
    (outcome,) = run_tests(gather([hurt], tmp_path), hurt)
    assert outcome.verdict == NOT_TESTED and "does not converge" in outcome.measured


def _evaluation(root: Path, runs: list[RunData], agent: list[float], expert: list[float]) -> None:
    doc = {r.name: {"checkpoint": f"runs/ray_results/cartpole/{RUN}/{r.name}_0/checkpoint_000009",
                    "env": "cartpole", "episodes": len(agent), "first_seed": 10_000,
                    "returns": agent} for r in runs}
    doc["expert mpc on cartpole"] = {"env": "cartpole", "episodes": len(expert),
                                     "first_seed": 10_000, "returns": expert}
    (root / "cartpole" / "evaluation.json").write_text(json.dumps(doc))


def test_beating_an_expert_that_scores_the_maximum_is_not_tested(tmp_path):
    runs = [_trial(tmp_path, "cartpole", "ours", s, _curve(4), expert="mpc") for s in range(3)]
    claim = _claim("above_expert")
    _evaluation(tmp_path, runs, [500.0, 400.0, 500.0], [500.0, 500.0, 500.0])
    (outcome,) = run_tests(gather([claim], tmp_path), claim)
    assert outcome.verdict == NOT_TESTED and "the maximum on every" in outcome.measured
    assert "per seed: -33.3 / -33.3 / -33.3" in outcome.measured
    _evaluation(tmp_path, runs, [500.0, 400.0, 500.0], [450.0, 300.0, 450.0])
    (outcome,) = run_tests(gather([claim], tmp_path), claim)
    assert outcome.verdict == DIRECTION  # +66.7 on every seed, but 3 seeds


def test_an_evaluation_of_another_run_of_the_trial_is_not_joined(tmp_path):
    runs = [_trial(tmp_path, "cartpole", "ours", s, _curve(4), expert="mpc") for s in range(3)]
    _evaluation(tmp_path, runs, [500.0], [450.0])
    path = tmp_path / "cartpole" / "evaluation.json"
    path.write_text(path.read_text().replace(RUN, "paper-20250101-000000"))
    claim = _claim("above_expert")
    (outcome,) = run_tests(gather([claim], tmp_path), claim)
    assert outcome.verdict == NOT_TESTED and "no seed ran" in outcome.measured


def test_a_seed_without_shared_episodes_is_left_out_and_counted(tmp_path):
    from tte.platform.report.document_parts import lines_table

    runs = [_trial(tmp_path, "cartpole", "ours", s, _curve(4), expert="mpc") for s in range(3)]
    _evaluation(tmp_path, runs[1:], [480.0, 490.0], [450.0, 450.0])  # seed 0 has none
    claim = _claim("above_expert")
    ev = gather([claim], tmp_path)
    (outcome,) = run_tests(ev, claim)
    assert outcome.verdict == DIRECTION, outcome.measured  # +35 on both seeds, but 2 of 3
    assert "per seed: – / +35.0 / +35.0" in outcome.measured
    assert "(2 of 3 seeds: the others have no run on them)" in outcome.measured
    table = lines_table(ev, [outcome.subject], "mpc")
    assert "| 3 | – / 485 / 485 | – / +35 / +35 |" in table[2]
    assert table[0].endswith("| failed (last 3 evaluations below 50) |")
    assert table[2].endswith("| 0 of 3 |") and len(table[1].split("|")) == len(table[2].split("|"))


def test_the_lines_table_counts_the_seeds_that_ended_failed(tmp_path):
    from tte.platform.report.document_parts import lines_table

    collapsed = [36.4] + [8.7] * 20  # at the floor from the second evaluation to the end
    dipped = _curve(4)[:-2] + [8.7, 8.7]  # two low evaluations at the end: not three
    runs = [_trial(tmp_path, "cartpole", "ours", s, v, expert="mpc")
            for s, v in enumerate([collapsed, dipped, _curve(4)])]
    _evaluation(tmp_path, runs, [480.0, 490.0], [500.0, 500.0])
    claim = _claim("above_expert")
    ev = gather([claim], tmp_path)
    (outcome,) = run_tests(ev, claim)
    assert lines_table(ev, [outcome.subject], "mpc")[2].endswith("| 1 of 3 |")


def test_a_reference_of_the_subjects_learner_comes_before_one_with_more_seeds(tmp_path):
    options = {"actor_critic": "skip", "beta_horizon": "100000", "beta_floor": "0.05",
               "terminal_subskips": "True", "sample_chunk": "1"}

    def trial(method: str, seed: int, reach_at: int, recorded: bool, **kw) -> None:
        run = _trial(tmp_path, "cartpole", method, seed, _curve(reach_at), **kw)
        if recorded:  # the current learner's options in the record
            run.params.update({**options, "actor_critic": "separate" if method == "td3" else "skip"})
            path = archive.record_path(run, "cartpole", "paper", tmp_path)
            path.write_text(json.dumps(archive.to_record(run)))

    for s in range(2):
        trial("ours", s, 4, True, expert="mpc")
        trial("td3", s, 12, True)  # the subject's learner, 2 seeds
    for s in range(3):
        trial("td3", s, 2, False)  # the earlier learner, 3 seeds: faster than Ours
    claim = _claim("sooner", reference={"method": "td3"})
    (outcome,) = run_tests(gather([claim], tmp_path), claim)
    assert outcome.reference.n == 2 and outcome.verdict == DIRECTION, outcome.measured


def test_the_claims_file_is_complete_and_its_notes_carry_no_numbers():
    """Every number of the report is computed: the project's prose in claims.yaml has none."""
    from tte.algorithms import methods

    claims = load_claims()
    assert [c["id"] for c in claims] == [str(i) for i in range(1, 8)]
    ablations = yaml.safe_load(CLAIMS_FILE.read_text())["ablations"]
    assert all(a["question"] and "paper" not in a for a in ablations)
    for c in [*claims, *ablations]:
        prose = c["note"]
        for label in methods.labels().values():  # "TD3" is a name, not a number
            prose = prose.replace(label, "")
        assert not re.search(r"\d", prose), c["note"]
        assert c["tests"] and c["command"] and (c.get("paper") or c.get("question"))
        assert c.get("key", c["tests"][0]["name"]) in [t["name"] for t in c["tests"]]


@pytest.mark.parametrize("temporl_at, td3_at, verdict", [
    ((5,) * 5, (5,) * 5, REPRODUCED),                 # the same curves: P = 1/2, its CI too
    ((6, 4, 5, 7, 6), (4, 5, 6, 7, 6), DIRECTION),  # about level, but 5 seeds: a wide CI
    ((2,) * 5, (4, 5, 6, 7, 6), NOT_REPRODUCED),     # TempoRL ahead of every TD3 seed
])
def test_level_is_an_equivalence_test(tmp_path, temporl_at, td3_at, verdict):
    for s, (at, their) in enumerate(zip(temporl_at, td3_at, strict=True)):
        _trial(tmp_path, "cartpole", "temporl", s, _curve(at))
        _trial(tmp_path, "cartpole", "td3", s, _curve(their))
    claim = _claim("level_auc", subject={"method": "temporl"}, reference={"method": "td3"})
    (outcome,) = run_tests(gather([claim], tmp_path), claim)
    assert outcome.verdict == verdict, outcome
    assert "level: P(higher) within 0.25 to 0.75" in outcome.measured


def test_a_claim_says_its_key_test_in_words_and_gives_steps_to_a_second_bar(tmp_path):
    from tte.platform.report.document_parts import claim_section

    for s in range(3):
        _trial(tmp_path, "cartpole", "ours", s, [100.0, 300.0, 320.0, 350.0, 500.0, 500.0, 500.0],
               expert="mpc", steps=30_000)
        _trial(tmp_path, "cartpole", "td3", s, [100.0] * 7, steps=30_000)
    claim = {**_claim("higher_auc", reference={"method": "td3"}), "key": "higher_auc",
             "title": "t", "figure": "f", "paper": "p", "note": "n", "command": "c",
             "also_threshold": 300}
    ev = gather([claim], tmp_path)
    text = claim_section(ev, claim, run_tests(ev, claim))
    assert "**In words.** \"higher_auc\" goes the paper's way here, without the evidence" in text
    assert "| steps to 500, sustained | first crossing | steps to 300, sustained |" in text
    assert "| 20k (range 20k–20k; 3/3) | 20k (range 20k–20k; 3/3) | 5k (range 5k–5k; 3/3) |" in text


@pytest.mark.parametrize("ablation_id, sweep, option, subject, reference, lines, title, test", [
    ("A1", "ablation", "actor_critic", "skip", "separate", ["method", "actor_critic"],
     "the critic the actor maximises", "the skip critic rises faster"),
    ("A2", "ablation_chunk", "sample_chunk", "1", "8", ["method", "sample_chunk"],
     "updates that lag acting", "one decision per chunk rises as fast"),
])
def test_an_ablation_compares_two_learner_options_and_words_its_verdict_without_the_paper(
        tmp_path, ablation_id, sweep, option, subject, reference, lines, title, test):
    """The ablation sweep's Ours (another learner option) against the cartpole sweep's, lent
    by ``include``: two lines told apart by the option."""
    from tte.platform.report.document_parts import claim_section

    def add(sweep: str, seed: int, values: list[float], value: str) -> None:
        run = _trial(tmp_path, sweep, "ours", seed, values, expert="mpc")
        run.params[option] = value
        path = archive.record_path(run, sweep, "paper", tmp_path)
        path.write_text(json.dumps(archive.to_record(run)))
        (path.parent / archive.PLOT_FILE).write_text(json.dumps(
            {"panels": ["env", "expert"], "lines": lines, "labels": {},
             "threshold": 500, "method_labels": {"ours": "Ours"}}))

    for s in range(5):
        add("cartpole", s, _curve(4), subject)
        add(sweep, s, [*_curve(12)[:-1], 400.0], reference)  # later, and ends lower
    (ablation,) = [a for a in yaml.safe_load(CLAIMS_FILE.read_text())["ablations"]
                   if a["id"] == ablation_id]
    ev = gather([ablation], tmp_path)
    outcomes = run_tests(ev, ablation)
    assert [o.verdict for o in outcomes] == [REPRODUCED, REPRODUCED], outcomes
    assert (outcomes[0].subject.n, outcomes[0].reference.n) == (5, 5)
    text = claim_section(ev, ablation, outcomes)
    assert f"#### Ablation {ablation_id}: {title}" in text
    assert f"| {test} | " in text and "| *holds* |" in text
    assert "reproduced" not in text
    assert f"Ours [{option}={reference}]" in text and f"Ours [{option}={subject}]" in text


def test_fill_rewrites_only_the_generated_blocks():
    text = ("keep\n<!-- BEGIN generated: a -->\nold\n<!-- END generated: a -->\nkeep too\n")
    assert fill(text, {"a": "new"}) == text.replace("old", "new")
    with pytest.raises(KeyError, match="'a'"):
        fill(text, {})


def test_docs_results_is_regenerated_from_the_committed_results(tmp_path, report_resamples):
    """Every number of docs/results.md is one the report computes from results/: the page
    equals its regeneration (after new runs land: `make report`)."""
    assert render(out=tmp_path) == DOC.read_text(), "docs/results.md is out of date: make report"
    verdicts = json.loads((tmp_path / "verdicts.json").read_text())
    ablations = yaml.safe_load(CLAIMS_FILE.read_text())["ablations"]
    assert len(verdicts["claims"]) == 7 and len(verdicts["ablations"]) == len(ablations) == 2


def test_a_claim_takes_the_current_learners_trials_once_they_are_as_many(tmp_path):
    new = {"actor_critic": "skip", "beta_horizon": "100000", "beta_floor": "0.05",
           "terminal_subskips": "True", "sample_chunk": "1"}

    def add(seed: int, options: dict) -> None:
        run = _trial(tmp_path, "cartpole", "ours", seed, _curve(4), expert="mpc")
        run.params.update(options)
        path = archive.record_path(run, "cartpole", "paper", tmp_path)
        path.write_text(json.dumps(archive.to_record(run)))

    for s in range(3):
        add(s, {})
    add(0, new)
    claim = _claim("sooner")
    found = gather([claim], tmp_path).find("cartpole", {"method": "ours"})
    assert found.n == 3 and found.label == "Ours [earlier learner]"
    for s in (1, 2):
        add(s, new)
    ev = gather([claim], tmp_path)
    found = ev.find("cartpole", {"method": "ours"})
    assert found.n == 3 and found.label == "Ours"  # as many seeds: the current learner's
    assert [ln.label for ln in ev.siblings(found)] == ["Ours", "Ours [earlier learner]"]


def test_a_seed_packs_wall_time_is_counted_once_and_shared_by_its_members():
    from tte.platform.report.compute import core_seconds, cost_of
    from tte.platform.report.data import SweepData

    def run(seed, wall, pack="2", method="ours", started="t0"):
        params = {"sweep": "demo", "method": method, "seed": str(seed), "steps": "1000"}
        if pack:
            params["seeds_per_trial"] = pack
        return RunData(params, ([1000], [1.0]), ([1000], [1.0]), steps_done=1000.0, wall_s=wall,
                       parent_run="paper-1", provenance={"started": started, "finished": "t1"})

    # one pack of two (same trial), another method's pack started the same second, a lone seed
    runs = [run(0, 400.0), run(1, 400.0), run(0, 300.0, method="td3"), run(1, 300.0, method="td3"),
            run(2, 250.0, pack="")]
    assert core_seconds(runs) == [200.0, 200.0, 150.0, 150.0, 250.0]
    # a pack's members open their tracked runs on their own, a second apart: still one pack
    assert core_seconds([run(0, 400.0, started="t0"), run(1, 400.0, started="t0+1s")]) == [200.0, 200.0]
    cost = cost_of(SweepData("demo", "archive", "paper-1", "paper", runs=runs))
    assert cost.trial_hours == pytest.approx((400 + 300 + 250) / 3600)
    assert cost.steps_per_s == pytest.approx(1000 / 200)  # median of 5, 5, 6.67, 6.67, 4


def test_the_projection_takes_the_current_learners_rate_and_the_repro_targets_grid():
    from tte.platform.report.compute import cost_of, protocol_of, rate_of
    from tte.platform.report.data import SweepData
    from tte.sweeps.spec import LEARNER_OPTIONS

    def run(seed, wall, current):
        params = {"sweep": "demo", "method": "ours", "seed": str(seed), "steps": "1000"}
        if current:
            params.update(dict.fromkeys(LEARNER_OPTIONS, "1"))
        return RunData(params, ([1000], [1.0]), ([1000], [1.0]), steps_done=1000.0, wall_s=wall,
                       parent_run="paper-1")

    old = cost_of(SweepData("demo", "archive", "paper-1", "paper", runs=[run(0, 100.0, False)]))
    assert rate_of(old) == pytest.approx(10.0)  # no current trial: every trial's rate
    both = cost_of(SweepData("demo", "archive", "paper-1", "paper",
                             runs=[run(0, 100.0, False), run(1, 400.0, True)]))
    assert rate_of(both) == pytest.approx(2.5)
    schedules = ["linear", "exponential", "sinusoidal"]
    assert protocol_of("beta", [], {"beta_schedules": schedules}).trials == 30
    assert protocol_of("beta", []).trials == 50


def test_compute_runs_whole_trials_in_waves_of_one_per_core():
    from tte.platform.report.compute import hours_on

    one = 100_000 / 25 / 3600  # a trial of 1e5 real steps at 25 steps/s
    assert hours_on(60, 100_000, 25, 2) == pytest.approx(30 * one)
    assert hours_on(60, 100_000, 25, 16) == pytest.approx(4 * one)  # 16 + 16 + 16 + 12
    assert hours_on(60, 100_000, 25, 128) == pytest.approx(one)  # a trial is never split
    assert math.isnan(hours_on(60, 100_000, math.nan, 2))


def test_bench_rows_mark_a_ratio_not_measured_and_a_pack_row_per_member():
    from tte.platform.report.compute import bench_rows

    rows = bench_rows({"results": {
        "sb3_td3": {"steps_per_s": 50.0, "vs_sb3": 1.0},
        "pack10_ours": {"steps_per_s": 4.62, "vs_sb3": None, "per": "member"}}})
    assert rows[2] == "| sb3_td3 | 50.0 | 1.00 |"
    assert rows[3] == "| pack10_ours | 4.6 per member | — |"
    rows = bench_rows({"rows_of_this_run": ["b"], "timed_steps": 300, "results": {
        "a": {"steps_per_s": 50.0, "vs_sb3": 1.0}, "b": {"steps_per_s": 40.0, "vs_sb3": None}}})
    assert rows[2:4] == ["| a | 50.0 | 1.00 |", "| b ‡ | 40.0 | — |"]
    assert "300 timed steps" in rows[-1]


def test_an_earlier_runs_entry_of_the_same_trial_name_is_kept_and_joined_to_its_own_run(tmp_path):
    from tte.platform.report.evaluate import earlier_entries
    from tte.platform.report.evidence import _read_evaluations

    old_ckpt = "runs/ray_results/cartpole/paper-20250101-000000/ours-mpc-cartpole-s1_a/checkpoint_000009"
    new_ckpt = "runs/ray_results/cartpole/paper-20260101-000000/ours-mpc-cartpole-s1_b/checkpoint_000009"
    entry = {"episodes": 2, "first_seed": 10000, "returns": [500.0, 400.0]}
    path = tmp_path / "evaluation.json"
    path.write_text(json.dumps({"ours-mpc-cartpole-s1": {**entry, "checkpoint": old_ckpt},
                                "td3-cartpole-s1": {**entry, "checkpoint": old_ckpt}}))
    now = {"ours-mpc-cartpole-s1": {**entry, "checkpoint": new_ckpt, "returns": [500.0, 500.0]}}
    kept = earlier_entries(path, now, episodes=2, seed=10000)
    assert set(kept) == {"td3-cartpole-s1", "ours-mpc-cartpole-s1 @ paper-20250101-000000"}
    assert earlier_entries(path, {"ours-mpc-cartpole-s1": {**entry, "checkpoint": old_ckpt}},
                           episodes=2, seed=10000) == {"td3-cartpole-s1": {**entry, "checkpoint": old_ckpt}}
    path.write_text(json.dumps({**kept, **now}))

    class Ev:
        agents: dict = {}
        experts: dict = {}

    _read_evaluations(Ev, path)  # each entry joined to the trial of its own run
    assert Ev.agents[("ours-mpc-cartpole-s1", "paper-20250101-000000")].returns == (500.0, 400.0)
    assert Ev.agents[("ours-mpc-cartpole-s1", "paper-20260101-000000")].returns == (500.0, 500.0)
