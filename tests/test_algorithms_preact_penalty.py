"""The actor's pre-tanh penalty ``λ E[‖u‖²]`` (``actor_preact_penalty``): its value on hand
inputs, the gradient it gives a saturated actor that the critic cannot, and where it is
refused."""

from __future__ import annotations

import types

import pytest
import torch

from tte.algorithms import build_config, methods
from tte.algorithms.losses import actor_loss, preact_penalty, skip_actor_loss
from tte.algorithms.networks import Actor, TwinCritic, TwinSkipCritic
from tte.algorithms.settings import check_preact_penalty

from conftest import small_config


def test_penalty_is_the_batch_mean_of_the_squared_norm():
    u = torch.tensor([[1.0, 2.0], [3.0, 0.0]])
    assert preact_penalty(u).item() == pytest.approx((1 + 4 + 9 + 0) / 2)


def saturated_module(bias: float = 20.0) -> types.SimpleNamespace:
    """A one-action actor whose output bias drives ``u`` to about ``bias``: ``tanh(u)`` is 1
    in fp32, so ``tanh'(u)`` is exactly 0; and both critics."""
    torch.manual_seed(0)
    pi = Actor(3, 1, (8,))
    with torch.no_grad():
        pi.net[-2].bias.fill_(bias)
    return types.SimpleNamespace(pi=pi, q=TwinCritic(3, 1, (8,)), skip_q=TwinSkipCritic(3, 1, 4, (8,)))


@pytest.mark.parametrize("loss", [actor_loss, skip_actor_loss])
def test_zero_weight_is_the_plain_loss_and_a_weight_adds_exactly_the_penalty(loss):
    m = saturated_module(bias=0.3)
    batch = {"obs": torch.randn(16, 3)}
    plain = loss(m, batch)
    q = m.q.q1 if loss is actor_loss else (lambda o, a: m.skip_q.q1(o, a)[:, 0])
    assert plain.item() == -q(batch["obs"], m.pi(batch["obs"])).mean().item()
    assert loss(m, batch, preact_weight=0.0).item() == plain.item()
    u = m.pi.pre_tanh(batch["obs"])
    assert torch.equal(torch.tanh(u), m.pi(batch["obs"]))
    penalised = loss(m, batch, preact_weight=0.01)
    assert penalised.item() == pytest.approx(plain.item() + 0.01 * u.pow(2).sum(-1).mean().item(), rel=1e-6)


@pytest.mark.parametrize("loss", [actor_loss, skip_actor_loss])
def test_a_saturated_actor_gets_gradient_only_from_the_penalty(loss):
    m = saturated_module()
    batch = {"obs": torch.randn(32, 3)}
    bias = m.pi.net[-2].bias
    (grad,) = torch.autograd.grad(loss(m, batch), bias)
    assert grad.abs().max().item() == 0.0  # the critic's gradient dies in tanh'(u) = 0
    u = m.pi.pre_tanh(batch["obs"]).detach()
    (grad,) = torch.autograd.grad(loss(m, batch, preact_weight=0.01), bias)
    # d/db of λ mean_s u(s)², with du/db = 1: 2λ mean_s u(s); it points back towards u = 0
    assert grad.item() == pytest.approx(2 * 0.01 * u.mean().item(), rel=1e-5)
    assert grad.item() > 0


def test_refused_where_the_actor_has_no_such_loss():
    for name in ("dagger", "residual"):
        with pytest.raises(ValueError, match=f"not to {name}'s actor"):
            check_preact_penalty(methods.get(name), 0.01)
        check_preact_penalty(methods.get(name), 0.0)
    for name in ("ours", "td3", "temporl", "ibrl"):
        check_preact_penalty(methods.get(name), 0.01)
    with pytest.raises(ValueError, match="actor_preact_penalty must be >= 0"):
        small_config("ours", actor_preact_penalty=-0.1)
    with pytest.raises(ValueError, match="not to dagger's actor"):
        small_config("dagger", actor_preact_penalty=0.01)


def test_the_learner_takes_the_weight_from_its_config():
    assert build_config("td3", "cartpole").actor_preact_penalty == 0.0
    assert small_config("ours", actor_preact_penalty=0.01).actor_preact_penalty == 0.01
