"""Skip envs in lockstep with batched expert asks (``tte.algorithms.lockstep``): the same
transitions as each env alone, one expert call per round, per-row faults per env."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tte.algorithms.lockstep import Lockstep, group_by_expert, pack_experts, split_rows
from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper
from tte.envs.point_reach import PointReachExpert, make_point_reach

SEEDS = [3, 7, 11, 19]
J = 4


class Counting(PointReachExpert):
    """PointReach's expert, counting its calls (``act`` and ``act_batch``) and rows; NaN
    in the rows ``nan_rows`` of its first call; ``fail``: every call raises."""

    def __init__(self, nan_rows=(), fail=False, enforces_timeout=False):
        self.calls, self.rows, self.nan_rows, self.fail = 0, 0, set(nan_rows), fail
        self.enforces_timeout = enforces_timeout  # as the service client: called inline
        self.timeout_s = 1.0

    def act(self, obs):
        return self.act_batch(np.asarray(obs)[None])[0]

    def act_batch(self, obs):
        self.calls += 1
        self.rows += len(obs)
        if self.fail:
            raise RuntimeError("solver crashed")
        out = super().act_batch(obs)
        for i in self.nan_rows if self.calls == 1 else ():  # rows of the first call
                out[i] = np.nan
        return out


def make_env(seed, expert, mode="expert", make=make_point_reach):
    env = SkipMDPWrapper(make(), expert=expert, mode=mode, max_skip=J,
                         random_steps=6, seed=seed, beta=lambda t: 0.8)
    env.reset(seed=seed)
    return env


def decisions(n, seed=0):
    """``n`` fixed decisions per member ``(a, j - 1)``."""
    rng = np.random.default_rng(seed)
    return [[(rng.uniform(-1, 1, 1).astype(np.float32), int(rng.integers(J))) for _ in SEEDS]
            for _ in range(n)]


def run_alone(expert_of, mode, plan, make=make_point_reach):
    """Each member's env stepped alone, through ``step``: its transitions per decision."""
    out = []
    for k, seed in enumerate(SEEDS):
        env, rows = make_env(seed, expert_of(k), mode, make), []
        for step in plan:
            _, _, term, trunc, info = env.step(step[k])
            rows.append(info)
            if term or trunc:
                env.reset()
        out.append(rows)
    return out


def run_lockstep(expert_of, mode, plan, make=make_point_reach):
    envs = [make_env(seed, expert_of(k), mode, make) for k, seed in enumerate(SEEDS)]
    lock, out = Lockstep(envs), [[] for _ in SEEDS]
    for step in plan:
        res = lock.step(dict(enumerate(step)))
        for k, (_, _, term, trunc, info) in res.items():
            out[k].append(info)
            if term or trunc:
                envs[k].reset()
    return out, lock, envs


def assert_same(a, b):
    for ka, kb in zip(a, b, strict=True):
        for ia, ib in zip(ka, kb, strict=True):
            sa, sb = ia[SKIP_INFO_KEY], ib[SKIP_INFO_KEY]
            for f in dataclasses.fields(sa):
                x, y = getattr(sa, f.name), getattr(sb, f.name)
                assert (x is None) == (y is None), f.name
                if x is not None:
                    np.testing.assert_array_equal(x, y, err_msg=f.name)
            assert ia.get("tte_fallbacks") == ib.get("tte_fallbacks")


@pytest.mark.parametrize("mode", ["expert", "mix", "add_to_expert"])
@pytest.mark.parametrize("shared", [False, True])
def test_lockstep_takes_the_steps_each_env_takes_alone(mode, shared):
    plan = decisions(60)
    one = PointReachExpert()
    expert_of = (lambda k: one) if shared else (lambda k: PointReachExpert())
    alone = run_alone(expert_of, mode, plan)
    together, lock, _ = run_lockstep(expert_of, mode, plan)
    assert_same(alone, together)
    asked = sum(int(i[SKIP_INFO_KEY].by_expert.sum()) for m in together for i in m)
    assert asked > 50  # the expert acted: the test compares expert steps
    if shared:
        assert lock.expert_calls < lock.expert_rows / 2  # members batched together
    else:
        assert lock.expert_calls == lock.expert_rows  # own experts: one row per call


def test_lockstep_with_each_member_its_own_mpc_takes_the_steps_each_takes_alone():
    import tte.envs
    from tte.experts import make

    plan = decisions(12)

    def cartpole():
        return tte.envs.make("cartpole")

    alone = run_alone(lambda k: make("mpc"), "expert", plan, cartpole)
    together, lock, _ = run_lockstep(lambda k: make("mpc"), "expert", plan, cartpole)
    assert_same(alone, together)
    assert lock.expert_rows > 20


@pytest.mark.parametrize("inline", [False, True])
def test_a_shared_expert_answers_one_call_per_inner_step(inline):
    """One call per round of asks (the longest expert run of the decision), not per member;
    ``inline``: an expert that bounds its own calls, as the service client."""
    expert = Counting(enforces_timeout=inline)
    envs = [make_env(seed, expert) for seed in SEEDS]
    for env in envs:
        env.beta = lambda t: 1.0
    lock = Lockstep(envs)
    rounds = rows = 0
    for step in decisions(40):
        step = [(a, J - 1) for a, _ in step]  # every member asks j - 1 = 3 times
        res = lock.step(dict(enumerate(step)))
        per_member = [int(r[4][SKIP_INFO_KEY].by_expert.sum()) for r in res.values()]
        rounds += max(per_member)
        rows += sum(per_member)
        for k, r in res.items():
            if r[2] or r[3]:
                envs[k].reset()
    assert expert.calls == lock.expert_calls == rounds
    assert expert.rows == rows > 2 * rounds  # members were batched together


def test_a_nan_row_falls_back_for_its_member_only():
    plan = [[(a, J - 1) for a, _ in step] for step in decisions(1)]
    expert = Counting(nan_rows=[1])  # the second row of the first batch: member 1's
    envs = [make_env(seed, expert) for seed in SEEDS]
    for env in envs:
        env.beta, env.random_steps = (lambda t: 1.0), 0
    res = Lockstep(envs).step(dict(enumerate(plan[0])))
    infos = [res[k][4] for k in range(len(SEEDS))]
    assert len(infos[1][SKIP_INFO_KEY]) == 1  # its skip ended at the first ask (j = 1)
    assert infos[1]["tte_fallbacks"] == 1 and infos[1]["tte_fallback_reasons"] == {"invalid": 1}
    assert envs[1].expert_stats()["fallback_rate"] == 1.0
    for k in (0, 2, 3):  # the others took their whole skips, no fallback
        assert len(infos[k][SKIP_INFO_KEY]) == J and infos[k]["tte_fallbacks"] == 0
        assert envs[k].expert_fallbacks == 0
    assert expert.calls == J - 1  # a round per inner step, member 1 out after the first


def test_a_failed_batch_falls_back_for_every_member_of_its_group():
    expert = Counting(fail=True)
    own = PointReachExpert()
    envs = [make_env(seed, expert if k < 3 else own) for k, seed in enumerate(SEEDS)]
    for env in envs:
        env.beta, env.random_steps = (lambda t: 1.0), 0
    res = Lockstep(envs).step({k: (np.zeros(1, np.float32), J - 1) for k in range(len(SEEDS))})
    for k in range(3):
        assert res[k][4]["tte_fallback_reasons"] == {"error": 1}
        assert len(res[k][4][SKIP_INFO_KEY]) == 1
    assert res[3][4]["tte_fallbacks"] == 0 and len(res[3][4][SKIP_INFO_KEY]) == J
    assert expert.calls == 1  # one call for the three members that share it


def test_a_member_whose_env_raises_ends_alone():
    expert = Counting()
    envs = [make_env(seed, expert) for seed in SEEDS]
    for env in envs:
        env.beta, env.random_steps = (lambda t: 1.0), 0
    calls = {"n": 0}
    inner = envs[2].env.step

    def broken(a):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("simulator diverged")
        return inner(a)

    envs[2].env.step = broken
    res = Lockstep(envs).step({k: (np.zeros(1, np.float32), J - 1) for k in range(len(SEEDS))})
    assert isinstance(res[2], RuntimeError)
    assert all(len(res[k][4][SKIP_INFO_KEY]) == J for k in (0, 1, 3))


def test_grouping_and_rows():
    a, b = object(), object()
    assert group_by_expert([0, 1, 2, 3], {0: a, 1: b, 2: a, 3: b}) == [[0, 2], [1, 3]]
    assert split_rows(np.ones((3, 1)), 3)[2].shape == (1,)
    bad = np.ones((2, 1))
    assert all(r is bad for r in split_rows(bad, 3))  # every member finds it invalid


class Factory:
    """A picklable expert factory; ``shareable`` as given."""

    def __init__(self, shareable):
        self.shareable, self.built = shareable, 0

    def __call__(self):
        self.built += 1
        return PointReachExpert()


def test_which_members_share_an_expert():
    one = PointReachExpert()
    assert pack_experts(one, 3, "never") == [one] * 3  # one object is one object
    own = Factory(shareable=False)
    assert pack_experts(own, 3) == [own] * 3 and own.built == 0  # each member builds its own
    shared = pack_experts(Factory(shareable=True), 3)
    assert shared[0] is shared[2] and isinstance(shared[0], PointReachExpert)
    assert len({id(e) for e in pack_experts(Factory(shareable=False), 3, "always")}) == 1
    assert pack_experts(Factory(shareable=True), 2, "never")[0].__class__ is Factory
    with pytest.raises(ValueError, match="share_expert"):
        pack_experts(own, 2, "sometimes")


def test_through_the_service_one_client_makes_one_round_trip_per_inner_step(ray_local):
    from tte.platform.run.services import (
        ServiceExpertFactory,
        service_stats,
        start_service,
        stop_service,
    )

    name = "lockstep-test"
    start_service(name, PointReachExpert, num_cpus=0)
    try:
        experts = pack_experts(ServiceExpertFactory(name, timeout_s=30.0), len(SEEDS))
        assert experts[0] is experts[-1]  # the client is shareable: one for the pack
        plan = [[(a, J - 1) for a, _ in step] for step in decisions(10)]
        alone = run_alone(lambda k: PointReachExpert(), "expert", plan)
        before = service_stats(name)["calls"]
        together, lock, _ = run_lockstep(lambda k: experts[k], "expert", plan)
        assert_same(alone, together)  # the service answers as the expert in process
        calls = service_stats(name)["calls"] - before
        assert calls == lock.expert_calls == experts[0].calls
        assert lock.expert_rows > 2.5 * calls  # rows of several members per round trip
    finally:
        stop_service(name)


class Resettable(PointReachExpert):
    def __init__(self):
        self.resets = 0

    def reset(self):
        self.resets += 1


def test_a_shared_expert_is_not_reset_by_each_members_new_episode():
    shared, own = Resettable(), Resettable()
    envs = [make_env(seed, shared if k < 3 else own) for k, seed in enumerate(SEEDS)]
    Lockstep(envs).step({k: (np.zeros(1, np.float32), J - 1) for k in range(len(SEEDS))})
    before = (shared.resets, own.resets)
    for env in envs:
        env.reset()
    assert (shared.resets, own.resets) == (before[0], before[1] + 1)
