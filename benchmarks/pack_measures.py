"""The pack's roofline and memory figures for ``bench_learner.py`` (issue 26, items 4 and 5).

Roofline fraction of an update: its achieved GFLOP/s over the rate this CPU reaches on the
very same matrix products.  One update is run under a dispatch mode that records every matmul
call (``mm``, ``addmm``, ``bmm``, ``baddbmm``: op, shapes, strides, FLOPs); then those calls
alone are replayed, with the recorded operands' layouts, and timed.  ``fraction = (FLOPs /
update time) / (FLOPs / replay time) = replay time / update time``: the share of the update's
time that is useful gemm work at this CPU's own gemm speed on these shapes.

Memory: a K-member pack's resident set with full replay buffers, computed from the buffers'
arrays and measured (RSS of a fresh process that allocates and touches them).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable

import torch
from torch.utils._python_dispatch import TorchDispatchMode

MATMULS = {torch.ops.aten.mm.default, torch.ops.aten.addmm.default, torch.ops.aten.bmm.default,
           torch.ops.aten.baddbmm.default}


def _flops(op, args) -> int:
    a, b = (args[1], args[2]) if op in (torch.ops.aten.addmm.default, torch.ops.aten.baddbmm.default) else args[:2]
    batch = a.shape[0] if a.dim() == 3 else 1
    return 2 * batch * a.shape[-2] * a.shape[-1] * b.shape[-1]


class RecordMatmuls(TorchDispatchMode):
    """Records ``(op, operands' shape/stride, FLOPs)`` of every matmul run inside it."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple] = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if func in MATMULS:
            layout = [(t.shape, t.stride()) if isinstance(t, torch.Tensor) else t for t in args]
            self.calls.append((func, layout, _flops(func, args)))
        return func(*args, **(kwargs or {}))


def _operand(shape, stride) -> torch.Tensor:
    base = torch.randn(max(1, sum((n - 1) * s for n, s in zip(shape, stride, strict=True)) + 1))
    return base.as_strided(shape, stride)


def replay_seconds(calls: list[tuple], repeats: int) -> float:
    """Best time (s) of running the recorded matmuls alone, same shapes and layouts."""
    ops = [(func, [_operand(*x) if isinstance(x, tuple) else x for x in layout]) for func, layout, _ in calls]
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for func, args in ops:
            func(*args)
        best = min(best, time.perf_counter() - t0)
    return best


def roofline(update: Callable[[], None], repeats: int = 10) -> dict[str, float]:
    """``update`` (gradient updates: both kinds, with and without the actor's step) timed,
    its matmuls counted and replayed."""
    update()  # warm
    mode = RecordMatmuls()
    with mode:
        update()
    flops = sum(f for *_, f in mode.calls)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        update()
        times.append(time.perf_counter() - t0)
    t_update = sorted(times)[len(times) // 2]  # median
    t_gemm = replay_seconds(mode.calls, repeats)
    return {"gflop_per_call": flops / 1e9, "call_ms": t_update * 1e3,
            "achieved_gflops": flops / t_update / 1e9, "matmul_gflops_same_shapes": flops / t_gemm / 1e9,
            "fraction": t_gemm / t_update, "matmul_calls": len(mode.calls)}


MEMORY_SCRIPT = r"""
import json, os, sys
import numpy as np, torch
torch.set_num_threads(1)
from tte.algorithms.buffer import SkipReplayBuffer
from tte.algorithms.networks import Actor, TwinSkipCritic
from tte.algorithms.population import Population
from tte.algorithms.population_update import PopulationLearner, UpdateSettings

def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
K, cap, obs, act, J = (int(x) for x in sys.argv[1:6])
base = rss()
buffers = [SkipReplayBuffer(cap, obs, act, J, 0.99, seed=k) for k in range(K)]
computed = sum(a.nbytes for b in buffers for ring in (b.one, b.skip) for a in ring.data.values())
for b in buffers:  # full: every page written
    for ring in (b.one, b.skip):
        for a in ring.data.values():
            a.fill(1)
        ring.size = ring.capacity
after_buffers = rss()

class M:  # one member's networks, the "skip" layout of Ours
    def __init__(self):
        self.pi, self.skip_q = Actor(obs, act), TwinSkipCritic(obs, act, J)
learner = PopulationLearner(Population([M() for _ in range(K)], list(range(K))),
                            UpdateSettings(actor_critic="skip"))
B = 256
batch = {k: torch.from_numpy(np.stack([b.sample(B)[k] for b in buffers])) for k in buffers[0].sample(B)}
learner.update(batch); learner.update(batch)  # Adam state allocated
print(json.dumps({"buffers_computed_bytes": computed, "rss_buffers_bytes": after_buffers - base,
                  "rss_total_bytes": rss(), "rss_before_bytes": base}))
"""


def pack_memory(K: int = 10, capacity: int = 1_000_000, obs_dim: int = 8, act_dim: int = 2,
                max_skip: int = 10) -> dict[str, float]:
    """GiB of a K-member pack with full buffers: computed from the arrays, and measured."""
    out = subprocess.run([sys.executable, "-c", MEMORY_SCRIPT, str(K), str(capacity), str(obs_dim),
                          str(act_dim), str(max_skip)], capture_output=True, text=True, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    gib = 1024 ** 3
    return {"members": K, "buffer_capacity": capacity,
            "buffers_computed_gib": r["buffers_computed_bytes"] / gib,
            "buffers_rss_gib": r["rss_buffers_bytes"] / gib,
            "process_rss_gib": r["rss_total_bytes"] / gib}
