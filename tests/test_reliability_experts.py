"""A faulty expert never corrupts or hangs a trial: NaN or wrongly shaped answers, exceptions
and slow calls are counted fallbacks (j = 1), too many failures stop the trial with one
line naming the expert, and the time budget holds for in-process experts too."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from tte.algorithms.expert_calls import GuardedExpert, budget_of, check_action
from tte.algorithms.faults import ExpertFailed
from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper
from tte.experts import ExpertUnavailable

from conftest import ChainEnv, ConstantExpert


class NaNExpert(ConstantExpert):
    name = "nan"

    def act(self, obs):
        self.calls += 1
        return np.array([np.nan], np.float32)


class WideExpert(ConstantExpert):
    """Answers 3 numbers for a 1-d action (``cannot reshape array of size 3``)."""

    name = "wide"

    def act(self, obs):
        self.calls += 1
        return np.zeros(3, np.float32)


class EveryTenthRaises(ConstantExpert):
    name = "flaky"

    def act(self, obs):
        self.calls += 1
        if self.calls % 10 == 0:
            raise RuntimeError("solver diverged")
        return np.array([0.5], np.float32)


class SlowExpert(ConstantExpert):
    """Sleeps ``delay_s`` per call; records the threads that call it and any overlap."""

    name = "slow"

    def __init__(self, delay_s: float) -> None:
        super().__init__()
        self.delay_s, self.running, self.overlap = delay_s, 0, False
        self.threads: set[int] = set()

    def act(self, obs):
        self.calls += 1
        self.running += 1
        self.overlap |= self.running > 1
        self.threads.add(threading.get_ident())
        time.sleep(self.delay_s)
        self.running -= 1
        return np.array([0.5], np.float32)


def chain_wrapper(expert, **kw) -> tuple[SkipMDPWrapper, ChainEnv]:
    env = ChainEnv(length=1000, max_steps=1000)
    w = SkipMDPWrapper(env, expert=expert, mode="expert", max_skip=4, seed=0, **kw)
    w.reset(seed=0)
    return w, env


@pytest.mark.parametrize("expert, reason_text", [
    (NaNExpert(), "non-finite action [nan]"),
    (WideExpert(), "shape (3,), expected (1,)"),
])
def test_an_invalid_answer_is_a_counted_fallback_logged_once(expert, reason_text, capsys):
    w, env = chain_wrapper(expert)
    _, _, _, _, info = w.step((np.array([0.1]), 3))  # j = 4: the first expert answer is bad
    assert env.actions == pytest.approx([0.1])  # the skip ended at the agent's action
    assert info["tte_fallbacks"] == 1 and info["tte_fallback_reasons"] == {"invalid": 1}
    assert np.isfinite(info[SKIP_INFO_KEY].act).all()
    for _ in range(5):
        w.step((np.array([0.1]), 3))
    assert w.guarded_expert.counts["invalid"] == 6 and w.expert_fallbacks == 6
    err = capsys.readouterr().err
    assert err.count("[tte] warning: expert") == 1  # the first one, once
    assert f"expert {expert.name!r}" in err and reason_text in err


def test_an_answer_of_the_right_size_in_another_shape_is_reshaped():
    assert check_action([[0.25]], (1,))[0].tolist() == [0.25]
    assert check_action(0.25, (1,))[0].tolist() == [0.25]
    assert check_action("left", (1,))[0] is None
    assert check_action([0.1, np.inf], (2,))[1].startswith("answered a non-finite action")


def test_an_expert_raising_every_tenth_call_falls_back_then_stops_the_trial(capsys):
    expert = EveryTenthRaises()
    guard = GuardedExpert(expert, (1,), failure_fraction=0.05, window=1000)
    obs = np.zeros(1, np.float32)
    answers = [guard.act(obs) for _ in range(100)]
    assert sum(a is None for a in answers) == 10 == guard.counts["error"]
    err = capsys.readouterr().err
    assert err.count("Traceback") == 1 and "RuntimeError: solver diverged" in err
    assert "expert 'flaky' raised RuntimeError: solver diverged" in err
    with pytest.raises(ExpertFailed) as raised:  # 10 % > 5 %: more than 50 of the last 1000
        for _ in range(1000):
            guard.act(obs)
    message = str(raised.value)
    assert "\n" not in message and "expert 'flaky'" in message and "RuntimeError" in message
    assert guard.counts["error"] == 51 and expert.calls == 510


def test_a_failing_expert_stops_a_real_trial_with_one_line(ray_local):
    """Through build_config and algo.train(): an expert that always raises stops the trial
    after more than 5 % of 1000 calls failed; before that every one was a fallback."""
    from tte.algorithms import build_config
    from tte.envs.point_reach import make_point_reach

    class Broken(ConstantExpert):
        name = "broken"

        def act(self, obs):
            raise ValueError("cannot reshape array of size 3 into shape (1,)")

    config = build_config("ours", make_point_reach, Broken(), seed=0, beta_horizon=100_000,
                          max_skip=3, hidden=(16, 16), batch_size=16, learning_starts=100,
                          eval_interval=10_000, eval_episodes=1, steps_per_iteration=2000)
    algo = config.build_algo()
    try:
        with pytest.raises(ExpertFailed, match=r"^expert 'broken' failed 51 of its last 51 "
                                               r"calls.*ValueError: cannot reshape"):
            algo.train()
    finally:
        algo.stop()


def test_an_unavailable_service_is_ridden_out_never_a_failure():
    class Down(ConstantExpert):
        def act(self, obs):
            raise ExpertUnavailable("expert service 'mpc' (tte): no answer within 2.0 s")

    guard = GuardedExpert(Down(), (1,), failure_fraction=0.0, window=10)
    assert all(guard.act(np.zeros(1)) is None for _ in range(50))
    assert guard.counts == {"unavailable": 50, "timeout": 0, "error": 0, "invalid": 0}
    assert guard.stats()["fallback_rate"] == 1.0


def test_a_slow_in_process_expert_never_blocks_past_its_budget():
    expert = SlowExpert(delay_s=0.5)
    guard = GuardedExpert(expert, (1,), timeout_s=0.1)
    obs = np.zeros(1, np.float32)
    t0 = time.perf_counter()
    assert guard.act(obs) is None  # over budget: a fallback after 0.1 s
    first = time.perf_counter() - t0
    assert guard.act(obs) is None  # the late call still runs: fallback at once
    second = time.perf_counter() - t0 - first
    assert 0.09 < first < 0.4 and second < 0.05
    time.sleep(0.6)  # the late call returns; its answer is discarded, its duration kept
    assert guard.act(obs) is None and guard.counts["timeout"] == 3
    assert expert.calls == 2 and not expert.overlap  # never two calls at once
    assert threading.get_ident() not in expert.threads  # it ran on the worker thread
    assert guard.stats()["latency_ms"] >= 450 and guard.stats()["fallback_rate"] == 1.0
    guard.close()


def test_the_skip_env_ends_a_skip_at_a_late_expert_and_shows_its_latency(capsys):
    w, env = chain_wrapper(SlowExpert(delay_s=0.3), expert_timeout_s=0.05)
    t0 = time.perf_counter()
    _, _, _, _, info = w.step((np.array([0.1]), 3))
    assert time.perf_counter() - t0 < 0.25 and len(env.actions) == 1
    assert info["tte_fallback_reasons"] == {"timeout": 1}
    assert "expert 'slow' gave no answer within 0.05 s (expert_timeout_s)" in capsys.readouterr().err
    time.sleep(0.4)
    w.step((np.array([0.1]), 0))  # j = 1: no expert call
    w.reset()  # collects the late call; reset runs here, the worker being idle
    assert w.expert_stats()["latency_ms"] >= 250


def test_an_expert_that_bounds_its_own_calls_is_called_inline_with_the_budget():
    class Client(ConstantExpert):
        enforces_timeout, timeout_s = True, 2.0

        def act(self, obs):
            self.thread = threading.get_ident()
            return super().act(obs)

    client = Client()
    assert GuardedExpert(client, (1,)).timeout_s == 2.0  # its own, by default
    guard = GuardedExpert(client, (1,), timeout_s=0.3)
    assert client.timeout_s == 0.3  # the trial's budget, set on the client
    guard.act(np.zeros(1))
    assert client.thread == threading.get_ident()
    assert budget_of(ConstantExpert(), None) == 1.0 and budget_of(client, 5) == 5.0


def test_the_common_path_costs_little(capsys):
    """A trivial expert through the guard (worker thread, checks, counting) against a
    direct call: the overhead per call stays far below one learner update (~1 ms)."""
    expert, obs = ConstantExpert(), np.zeros(4, np.float32)
    guard = GuardedExpert(expert, (1,))
    guard.act(obs)  # the worker thread starts

    def per_call(fn, n=2000) -> float:
        best = np.inf
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n):
                fn(obs)
            best = min(best, (time.perf_counter() - t0) / n)
        return best

    overhead_us = (per_call(guard.act) - per_call(expert.act)) * 1e6
    with capsys.disabled():
        print(f"\n[expert call overhead] {overhead_us:.1f} us per call (worker thread)")
    assert overhead_us < 250
    inline = GuardedExpert(expert, (1,), timeout_s=float("inf"))
    assert (per_call(inline.act) - per_call(expert.act)) * 1e6 < 50  # no budget: inline


def test_a_nan_expert_never_reaches_the_learner(ray_local):
    """A NaN-answering expert (fraction 1: never stopped) in a real run: every call falls
    back and is counted, the losses and evaluations stay finite."""
    class NaNSometimes(ConstantExpert):
        name = "nan-sometimes"

        def act(self, obs):
            self.calls += 1
            return np.array([np.nan if self.calls % 3 == 0 else 0.5], np.float32)

    from tte.algorithms import build_config
    from tte.envs.point_reach import make_point_reach

    config = build_config("ours", make_point_reach, NaNSometimes(), seed=0, beta_horizon=100_000,
                          max_skip=3, hidden=(16, 16), batch_size=16, learning_starts=100,
                          eval_interval=500, eval_episodes=2, steps_per_iteration=500,
                          expert_failure_fraction=1.0)
    algo = config.build_algo()
    try:
        r = algo.train()["tte"]
    finally:
        algo.stop()
    assert r["expert_invalid_actions"] > 0 and r["expert_fallbacks"] == r["expert_invalid_actions"]
    assert np.isfinite(r["skip_loss"]) and np.isfinite(r["eval_return_mean"])
    assert 0 < r["expert_fallback_rate"] < 1 and np.isfinite(r["expert_latency_ms"])


def test_an_expert_that_cannot_be_built_is_one_line_naming_it():
    from tte.experts import ExpertFactory

    w = SkipMDPWrapper(ChainEnv(), expert=ExpertFactory("mpc", {"horizon": "long"}),
                       mode="expert", max_skip=4, seed=0)
    w.reset(seed=0)
    with pytest.raises(ExpertFailed, match=r"^expert 'mpc' could not be built: \w+Error: ") \
            as raised:
        w.step((np.array([0.0]), 3))
    assert "\n" not in str(raised.value)
