"""How a trial used its skips (tte.platform.report.skip_use): hand-computed windows, the
records that keep the curves, and the report's table."""

from __future__ import annotations

import pytest

from tte.platform.report import archive
from tte.platform.report.data import RunData, SweepData
from tte.platform.report.skip_use import (
    SkipUse,
    expert_phase_end,
    skip_use,
    skip_use_table,
    windows,
)
from tte.platform.report.summary import LineStats

# four iterations of 1000 real steps: 250, 500, 1000 and 1000 decisions
STEPS = [1000, 2000, 3000, 4000]
LENGTH = (STEPS, [4.0, 2.0, 1.0, 1.0])
EXPERT = (STEPS, [0.75, 0.5, 0.0, 0.0])


def test_a_window_weighs_each_iteration_by_its_real_steps():
    first = skip_use(LENGTH, EXPERT, end=2000)
    assert first == pytest.approx(SkipUse(2000 / 750, 1250 / 2000))
    assert skip_use(LENGTH, EXPERT, start=2000) == SkipUse(1.0, 0.0)
    whole = skip_use(LENGTH, EXPERT)
    assert whole.steps_per_decision == pytest.approx(4000 / 2750)
    assert whole.expert_share == pytest.approx(1250 / 4000)
    # iterations of unequal length: 1000 steps in 500 decisions, then 2003 in 2003
    uneven = skip_use(([1000, 3003], [2.0, 1.0]), ([1000, 3003], [0.5, 0.1]))
    assert uneven.steps_per_decision == pytest.approx(3003 / 2503)
    assert uneven.expert_share == pytest.approx((500 + 200.3) / 3003)


def test_an_iteration_across_the_split_is_in_neither_window_and_bad_curves_give_none():
    before, after = windows(LENGTH, EXPERT, split=1500)
    assert before == SkipUse(4.0, 0.75)  # (0, 1000] only: (1000, 2000] straddles 1500
    assert after == SkipUse(1.0, 0.0)  # (2000, 4000]
    assert skip_use(LENGTH, EXPERT, start=5000) is None  # no iteration in the window
    assert skip_use(LENGTH, ([1000, 2000, 3000, 4001], EXPERT[1])) is None  # other steps
    assert skip_use(((), ()), ((), ())) is None


def test_the_expert_phase_ends_at_t_over_20_of_the_horizon_or_of_the_runs_own_steps():
    assert expert_phase_end({"beta_horizon": "100000", "steps": "3000"}, 0.05) == 5000
    assert expert_phase_end({"steps": "60000"}, 0.05) == 3000  # β over the run's own steps
    assert expert_phase_end({}, 0.05) is None


def _run(method: str, seed: int, length: list[float] | None, expert: list[float] | None):
    params = {"method": method, "expert": "mpc" if method == "ours" else "none",
              "env": "cartpole", "seed": str(seed), "steps": "4000", "beta_horizon": "20000",
              "beta_schedule": "default"}
    return RunData(params, (STEPS, [10.0, 20.0, 30.0, 40.0]), (STEPS, [1.0] * 4),
                   steps_done=4000.0, name=f"{method}-s{seed}", parent_run="smoke-1",
                   skip_length=(STEPS, length) if length else ((), ()),
                   expert_fraction=(STEPS, expert) if expert else ((), ()))


def test_the_skip_curves_are_archived_where_a_trial_logged_them(tmp_path):
    logged = _run("ours", 0, LENGTH[1], EXPERT[1])
    bare = _run("td3", 1, None, None)
    archive.save(SweepData("s", "p", "smoke-1", "smoke", [logged, bare]), root=tmp_path)
    back = {r.name: r for r in archive.load("s", "smoke", tmp_path)}
    assert back["ours-s0"].skip_length == LENGTH and back["ours-s0"].expert_fraction == EXPERT
    assert back["td3-s1"].skip_length == ([], [])
    assert not {"skip_length", "expert_fraction"} & set(archive.to_record(bare))


def test_the_tracked_skip_curves_are_read_from_mlflow(tmp_path):
    from mlflow.entities import Metric

    from tte.platform.report.load import load_sweep
    from tte.platform.track import store

    from test_platform_plots import _log_sweep

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log_sweep(uri)
    c = store.client(uri)
    run = next(r for r in c.search_runs(c.get_experiment_by_name("tiny").experiment_id)
               if r.info.run_name == "ours-mpc-s0")
    c.log_batch(run.info.run_id, metrics=[
        Metric(key, v, 0, step) for key, values in
        (("tte/mean_skip_length", [3.0, 1.5, 1.0]), ("tte/expert_fraction", [0.6, 0.2, 0.0]))
        for step, v in zip([1000, 2000, 3000], values, strict=True)])
    runs = {r.name: r for r in load_sweep("tiny", tracking_uri=uri).runs}
    assert runs["ours-mpc-s0"].skip_length == ([1000, 2000, 3000], [3.0, 1.5, 1.0])
    assert runs["ours-mpc-s0"].expert_fraction == ([1000, 2000, 3000], [0.6, 0.2, 0.0])
    assert runs["td3-none-s0"].skip_length == ((), ())


def test_the_table_has_a_row_per_line_that_skips_with_its_median_and_range():
    ours = LineStats("cartpole", "Ours", [_run("ours", 0, [4.0, 2.0, 1.0, 1.0], EXPERT[1]),
                                          _run("ours", 1, [2.0, 2.0, 1.0, 3.0],
                                               [0.5, 0.55, 0.0, 0.5]),
                                          _run("ours", 2, None, None)],  # did not log them
                     500.0, 1000.0)
    td3 = LineStats("cartpole", "TD3", [_run("td3", 0, [1.0] * 4, [0.0] * 4)], 500.0, 1000.0)
    lines = skip_use_table([ours, td3], fraction=0.1)  # T/10 of 20000: the first 2000 steps
    assert "in the first 2k steps" in lines[0] and "| after |" in lines[2]
    assert len(lines) == 5  # the lead, a blank, the head, its rule, one row: TD3 does not skip
    # seed 0: first 2000 steps 2000/750, after 1.0; seed 1: 2.0, then 2000 / (1000 + 333.3)
    assert lines[4] == ("| Ours | 2 | 2.33 (range 2.00–2.67) | 1.25 (range 1.00–1.50) | "
                        "57.5 % (range 52.5 %–62.5 %) | 12.5 % (range 0.0 %–25.0 %) |")
    assert skip_use_table([td3], fraction=0.1) == []
    same = LineStats("cartpole", "TempoRL", [_run("temporl", s, [2.0] * 4, [0.0] * 4)
                                             for s in (0, 1)], 500.0, 1000.0)
    assert skip_use_table([same], 0.1)[4] == "| TempoRL | 2 | 2.00 | 2.00 | 0.0 % | 0.0 % |"
