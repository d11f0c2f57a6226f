"""The seed population (``algorithms/population*.py``) against the single-seed learner.

(a) K = 1 reproduces the RLlib learner exactly; (b) member i of K = 3 matches the single-seed
run with seed i; (c) one member's data never reaches another member; in both actor-critic
layouts, with DAgger's imitation loss, IBRL's target and residual RL's losses too.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch

from tte.algorithms.faults import NonFiniteLossError
from tte.algorithms.population import Population
from tte.algorithms.population_update import MemberLossError, PopulationLearner, UpdateSettings

from conftest import small_config

N_UPDATES = 6  # three actor steps at policy_delay 2: every branch of the update runs
#: skip; separate + skip critic; no skips; imitation; IBRL's target and residual RL's losses,
#: both on the expert's recorded actions
LAYOUTS = ["ours", "temporl", "td3", "dagger", "ibrl", "residual"]


def filled_algo(method: str, seed: int, **settings):
    """A single-seed algorithm whose buffer holds 300 real steps and that has not learned."""
    algo = small_config(method, seed=seed, learning_starts=10**6, steps_per_iteration=300,
                        **settings).build_algo()
    algo.train()
    return algo


def learner_module(algo):
    return algo.learner_group._learner.module[DEFAULT_MODULE_ID].unwrapped()


def minibatches(algo, n: int, batch_size: int) -> list[dict[str, np.ndarray]]:
    return [algo.buffer.sample(batch_size) for _ in range(n)]


def single_seed_updates(algo, batches: list[dict[str, np.ndarray]]) -> None:
    """The algorithm's own path (``TTE._learn``): the learner group, one minibatch a call."""
    for cols in batches:
        batch = MultiAgentBatch({DEFAULT_MODULE_ID: SampleBatch(dict(cols))}, env_steps=len(cols["obs"]))
        algo.learner_group.update(batch=batch)


def stacked(per_member: list[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.stack([b[k] for b in per_member])) for k in per_member[0]}


def population_of(algos, generators=None, group_size=None) -> PopulationLearner:
    mods = [learner_module(a) for a in algos]
    pop = Population(mods, [a.config.seed for a in algos], generators=generators)
    return PopulationLearner(pop, UpdateSettings.of(algos[0].config), group_size)


def max_diff(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> float:
    assert a.keys() == b.keys()
    return max(float((a[k] - b[k]).abs().max()) for k in a)


@pytest.mark.parametrize("method,settings", [(m, {}) for m in LAYOUTS] + [
    ("ours", {"actor_preact_penalty": 0.01}), ("td3", {"actor_preact_penalty": 0.01})])
def test_one_member_reproduces_the_single_seed_learner_exactly(ray_local, method, settings):
    algo = filled_algo(method, seed=3, **settings)
    B = algo.config.train_batch_size_per_learner
    batches = minibatches(algo, N_UPDATES, B)
    # The single-seed learner draws its target noise from torch's global RNG: a generator in
    # the same state gives the same stream for the same draw shapes.
    gen = torch.Generator()
    gen.set_state(torch.get_rng_state())
    learner = population_of([algo], [gen])
    assert max_diff(learner.pop.member_state_dict(0), learner_module(algo).state_dict()) == 0.0
    single_seed_updates(algo, batches)
    for cols in batches:
        learner.update(stacked([cols]))
    single = learner_module(algo).state_dict()
    member = learner.pop.member_state_dict(0)
    assert max_diff(member, single) == 0.0
    assert any(not torch.equal(member[k], v) for k, v in  # the updates did change the weights
               population_of([filled_algo(method, seed=3, **settings)]).pop.member_state_dict(0).items())
    assert learner.num_updates == [N_UPDATES]
    algo.stop()


# Tolerance of (b): every layer of a member is the same gemm as its single-seed layer, batched
# over members, but a BLAS may block a batched gemm differently and so change the summation
# order.  Measured on an AMD EPYC (fp32, torch 2.13): max abs diff over all weights after 6
# updates 7e-9 .. 3e-8 (members of K = 3 against their single-seed runs, every layout), i.e. a
# few fp32 rounding units (6e-8 relative) of weights of size ~0.1-1.  Adam normalises each
# step to ~lr = 3e-4, so a wrong member, a mixed gradient or a missed step moves weights by
# ~3e-4; 1e-5 sits 300x above the measured rounding and 30x below one step.
TOLERANCE = 1e-5


def run_population(algos, batches, data_seeds, group_size=None) -> PopulationLearner:
    """A population of ``algos``' fresh modules after N updates on ``batches[k]`` per member,
    member k's target noise seeded with ``data_seeds[k]``."""
    learner = population_of(algos, [torch.Generator().manual_seed(s) for s in data_seeds], group_size)
    for step in range(N_UPDATES):
        learner.update(stacked([b[step] for b in batches]))
    return learner


@pytest.mark.parametrize("method,group_size", [(m, None) for m in LAYOUTS] + [("ours", 1), ("temporl", 2)])
def test_each_member_of_three_matches_its_single_seed_run(ray_local, method, group_size):
    algos = [filled_algo(method, seed=s) for s in (0, 1, 2)]
    B = algos[0].config.train_batch_size_per_learner
    batches = [minibatches(a, N_UPDATES, B) for a in algos]
    learner = run_population(algos, batches, data_seeds=[100, 101, 102], group_size=group_size)
    for k, algo in enumerate(algos):
        torch.manual_seed(100 + k)  # the single-seed learner's noise: the global RNG
        single_seed_updates(algo, batches[k])
        diff = max_diff(learner.pop.member_state_dict(k), learner_module(algo).state_dict())
        assert diff <= TOLERANCE, (k, diff)
        algo.stop()


@pytest.mark.parametrize("method", LAYOUTS)
def test_one_members_data_leaves_the_others_bit_unchanged(ray_local, method):
    algos = [filled_algo(method, seed=s) for s in (0, 1, 2)]
    B = algos[0].config.train_batch_size_per_learner
    batches = [minibatches(a, N_UPDATES, B) for a in algos]
    base = run_population(algos, batches, data_seeds=[0, 1, 2])
    changed = [list(batches[0]), [{k: v[::-1].copy() for k, v in b.items()} for b in batches[1]],
               list(batches[2])]
    other = run_population(algos, changed, data_seeds=[0, 7, 2])  # member 1: other data and noise
    for k in (0, 2):
        assert max_diff(base.pop.member_state_dict(k), other.pop.member_state_dict(k)) == 0.0
    assert max_diff(base.pop.member_state_dict(1), other.pop.member_state_dict(1)) > 0.0
    for a in algos:
        a.stop()


def test_a_masked_or_failed_member_is_frozen_and_named(ray_local):
    algos = [filled_algo("ours", seed=s) for s in (0, 1)]
    B = algos[0].config.train_batch_size_per_learner
    batches = [minibatches(a, 2, B) for a in algos]
    learner = population_of(algos)
    before = learner.pop.member_state_dict(1)
    adam_before = [t.clone() for t in learner.optimizers["actor"].state_dict()["state"].get(0, {}).values()]
    placeholder = {k: np.zeros_like(v) for k, v in batches[1][0].items()}  # not skips at all
    learner.update(stacked([batches[0][0], placeholder]), mask=torch.tensor([True, False]))
    assert learner.num_updates == [1, 0]
    assert max_diff(before, learner.pop.member_state_dict(1)) == 0.0
    assert adam_before == []  # no Adam state before the first step
    bad = stacked([batches[0][1], batches[1][1]])
    bad["skip_ret"][1, 0] = float("nan")
    with pytest.raises(MemberLossError, match=r"member 1 \(seed 1\): skip_loss is nan") as err:
        learner.update(bad)
    assert err.value.member == 1 and isinstance(err.value, NonFiniteLossError)
    assert learner.num_updates == [1, 0]  # nothing stepped
    learner.pop.active[1] = False  # the member is ended: the others go on
    learner.update(bad)
    assert learner.num_updates == [2, 0]
    for a in algos:
        a.stop()


def test_acting_matches_the_single_seed_module(ray_local):
    algo = filled_algo("ours", seed=0)
    module = learner_module(algo)
    pop = Population([module, module], [5, 5])
    obs = torch.randn(2, 7, module.pi.net[0].in_features)
    single = []
    for k in range(2):
        torch.manual_seed(5)
        single.append(module._forward_exploration({"obs": obs[k]})["actions"])
    a, j = pop.act(obs)
    # A gemm of a few rows may take another kernel than the batched one (measured: up to
    # 3e-8 apart in fp32); the noise draws themselves are the same stream.
    close = dict(rtol=0.0, atol=1e-6)
    for k, (a_single, j_single) in enumerate(single):  # each its own generator, seeded 5
        torch.testing.assert_close(a[k], a_single, **close)
        assert torch.equal(j[k], j_single)
    a_det, j_det = pop.act(obs, explore=False)
    torch.testing.assert_close(a_det[0], module.pi(obs[0]), **close)
    assert torch.equal(j_det[0], module.skip_q.pessimistic(obs[0], a_det[0]).argmax(-1))
    algo.stop()


def test_the_preact_penalty_changes_only_the_actors_step(ray_local):
    """Two updates (the second steps the actor, ``policy_delay`` 2) on the same minibatches
    with and without ``actor_preact_penalty``: the critics' steps are equal, the actors'
    differ (the penalty reaches the learner's loss)."""
    plain, penalised = filled_algo("ours", seed=3), filled_algo("ours", seed=3, actor_preact_penalty=0.5)
    batch = minibatches(plain, 2, plain.config.train_batch_size_per_learner)
    for algo in (plain, penalised):
        torch.manual_seed(7)  # the target noise
        single_seed_updates(algo, batch)
    a, b = learner_module(plain).state_dict(), learner_module(penalised).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a if k.startswith("skip_q."))
    assert any(not torch.equal(a[k], b[k]) for k in a if k.startswith("pi."))
    for algo in (plain, penalised):
        algo.stop()
