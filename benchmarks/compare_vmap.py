"""K = 10 forward + backward of the actor and the twin skip critic (LunarLander: obs 8, act 2,
J = 10, 400-300 nets, batch 256): the stacked weights of ``tte.algorithms.population`` against
``torch.func.stack_module_state`` + ``vmap``, alternating, median of 15 each, one thread.
``python benchmarks/compare_vmap.py``.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable

import torch
from torch.func import functional_call, stack_module_state, vmap

from tte.algorithms.networks import Actor, TwinSkipCritic
from tte.algorithms.population import StackedNet, critic_input

K, B = 10, 256


def median_ms(fn: Callable[[], None], n: int = 15) -> float:
    fn()
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return sorted(times)[n // 2] * 1e3


def main() -> None:
    torch.set_num_threads(1)
    actors = [Actor(8, 2) for _ in range(K)]
    critics = [TwinSkipCritic(8, 2, 10) for _ in range(K)]
    obs = torch.randn(K, B, 8)
    pi_s, q_s = StackedNet.from_modules(actors), StackedNet.from_modules(critics)

    def stacked() -> None:
        loss = q_s(critic_input(obs, pi_s(obs))).sum()
        torch.autograd.grad(loss, pi_s.parameters() + q_s.parameters())

    pa, _ = stack_module_state(actors)
    pq, _ = stack_module_state(critics)
    base_a, base_q = copy.deepcopy(actors[0]).to("meta"), copy.deepcopy(critics[0]).to("meta")

    def one(p_a: dict, p_q: dict, o: torch.Tensor) -> torch.Tensor:
        a = functional_call(base_a, (p_a,), (o,))
        return functional_call(base_q, (p_q,), (o, a)).sum()

    def vmapped() -> None:
        loss = vmap(one)(pa, pq, obs).sum()
        torch.autograd.grad(loss, [*pa.values(), *pq.values()])

    for name, fn in (("stacked", stacked), ("vmap", vmapped)) * 2:
        print(f"{name:8s} median {median_ms(fn):7.1f} ms")


if __name__ == "__main__":
    main()
