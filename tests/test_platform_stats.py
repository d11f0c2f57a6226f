"""Statistics across seeds (rliable) and the curve maths the reports rest on: exact cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tte.platform.report import stats
from tte.platform.report.metrics import (
    binned,
    on_grid,
    seed_failed,
    sustained_steps_to_threshold,
)


def test_sustained_steps_to_threshold_ignores_a_lucky_spike():
    # LunarLander Ours seed 1's shape: 208 at 20k, then 52; it holds from 70k on
    steps = [0, 10_000, 20_000, 30_000, 40_000, 50_000, 60_000, 70_000, 80_000, 90_000]
    values = [-72, -507, 208, 52, 207, 36, 186, 248, 255, 259]
    assert sustained_steps_to_threshold(steps, values, 200) == 70_000
    assert sustained_steps_to_threshold(steps, values, 200, confirm=0) == 20_000  # first crossing
    # a crossing at one of the last two evaluations has nothing after it to confirm it
    assert sustained_steps_to_threshold([0, 1, 2, 3], [0, 0, 500, 500], 500) is None
    assert sustained_steps_to_threshold([0, 1, 2], [500, 500, 500], 500) == 0
    assert sustained_steps_to_threshold([], [], 1) is None


def test_a_seed_failed_when_its_last_evaluations_all_stay_below_the_bar():
    # the collapsed CartPole shape: pushed one way from 5k steps on, 8.7 to the end
    assert seed_failed([36.4, 8.7, 8.7, 8.7, 8.7], 50)
    # a dip at the end, or a recovery before it, is not a failure
    assert not seed_failed([450, 480, 9.0, 9.0], 50)
    assert not seed_failed([9.0, 9.0, 9.0, 83.0], 50)
    assert not seed_failed([9.0, 9.0, 50.0], 50)  # the bar itself is not below it
    assert seed_failed([9.0, 9.0, 9.0, 9.0], 50, last=4)
    assert seed_failed([9.0], 50) and not seed_failed([], 50)


def test_on_grid_snaps_late_evaluations_so_seeds_share_the_last_point():
    assert on_grid(([0, 5_003, 10_000, 100_001], [1, 2, 3, 4]), 5_000) == (
        [0.0, 5_000.0, 10_000.0, 100_000.0], [1.0, 2.0, 3.0, 4.0])
    # two points on one grid step: the later one stands
    assert on_grid(([9_998, 10_004], [1, 2]), 5_000) == ([10_000.0], [2.0])
    assert on_grid(([3], [1]), 0) == ([3], [1])


def test_binned_averages_training_returns_per_evaluation_interval():
    steps, values = binned(([1_006, 2_011, 5_000, 6_020, 100_463], [10, 20, 30, 100, 7]), 5_000)
    assert steps == [0.0, 5_000.0, 100_000.0] and values == [15.0, 65.0, 7.0]


def test_fewer_than_five_seeds_give_the_range_and_no_interval():
    est = stats.iqm(np.array([326.0, 413.2, 492.2]))
    assert not est.interval and est.n == 3
    # the 25 % cut of 3 runs is int(0.75) = 0 runs from each end: the IQM is the mean
    assert (est.point, est.lo, est.hi) == (pytest.approx(410.4667, abs=1e-4), 326.0, 492.2)
    assert est.cell() == "410.5 (range 326.0 to 492.2)"
    p = stats.probability_of_improvement(np.array([3.0, 4.0]), np.array([1.0, 2.0]))
    assert p.point == 1.0 and not p.interval and p.cell(2) == "1.00 (no interval)"


def test_iqm_median_and_their_stratified_bootstrap_intervals():
    scores = np.arange(1.0, 9.0)  # 8 seeds of one task
    est = stats.iqm(scores, reps=2_000)
    assert est.point == 4.5  # the mean of 3, 4, 5, 6
    assert est.interval and 1.0 <= est.lo < 4.5 < est.hi <= 8.0
    assert stats.iqm(scores, reps=2_000) == est  # kept: the same interval again
    stats._INTERVALS.clear()
    assert stats.iqm(scores, reps=2_000) == est  # seeded: computed afresh, the same interval
    assert est.cell().startswith("4.5 [95 % CI ")
    assert stats.median(scores, reps=2_000).point == 4.5
    flat = stats.median(np.full(6, 500.0), reps=500)
    assert (flat.point, flat.lo, flat.hi) == (500.0, 500.0, 500.0)
    # two tasks are resampled within each task (stratified): the pooled IQM
    two = np.column_stack([np.arange(5.0), np.arange(5.0) + 100])
    assert stats.iqm(two, reps=500).point == pytest.approx(np.mean([2, 3, 4, 100, 101, 102]))


def test_the_global_generator_is_left_as_it_was():
    stats._INTERVALS.clear()
    np.random.seed(123)
    expected = np.random.rand()
    np.random.seed(123)
    stats.iqm(np.arange(6.0), reps=200)
    assert np.random.rand() == expected


def test_probability_of_improvement_counts_ties_as_half():
    x, y = np.array([1.0, 2.0, 3.0, 4.0, 5.0]), np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    assert stats.probability_of_improvement(x, y, reps=500).point == 0.5
    better = stats.probability_of_improvement(x + 10, y, reps=500)
    assert better.point == 1.0 and better.interval and better.lo == 1.0
    mixed = stats.probability_of_improvement(np.array([2.0, 4, 6, 8, 10]),
                                             np.array([1.0, 3, 5, 7, 9]), reps=1_000)
    assert mixed.point == pytest.approx(15 / 25) and mixed.lo < mixed.point < mixed.hi


def test_probability_sooner_treats_not_reached_as_later_than_any_step():
    # X: 10k, never, never; Y: never, never, 20k -> pairs won 3 + 0.5*2 + 0.5*2 = 5 of 9
    assert stats.probability_sooner([10_000, None, None], [None, None, 20_000]).point == \
        pytest.approx(5 / 9)
    assert stats.probability_sooner([None], [None]).point == 0.5


def test_score_matrix_and_performance_profile():
    m = stats.score_matrix([[1.0, 2.0, 3.0], [10.0, 20.0]])
    assert m.shape == (2, 2) and m[:, 1].tolist() == [10.0, 20.0]
    profile = stats.performance_profile({"a": np.array([[0.2, 0.9], [0.6, 1.2]])}, [0.0, 0.5, 1.0])
    curve, band = profile["a"]
    assert curve.tolist() == [1.0, 0.75, 0.25] and band is None  # 2 runs: no band
    five = stats.performance_profile({"b": np.linspace(0, 1, 5)[:, None]}, [0.5], reps=200)
    assert five["b"][0].tolist() == [0.4] and five["b"][1].shape == (2, 1)
    assert math.isnan(stats.iqm(np.zeros((0, 1))).point)
