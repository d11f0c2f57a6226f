"""Update throughput of a K = 10 Ours population on one device (``make bench-gpu``).

What it times: :meth:`tte.algorithms.population_update.PopulationLearner.update` of ten Ours
members (the twin skip critic of eq. (4) and the actor, ``actor_critic="skip"``) with
LunarLander's shapes (obs 8, act 2, J = 10, the LunarLander sweep's default ``max_skip``),
400-300 nets and minibatches of 256, on synthetic replay data: each update samples every
member's minibatch from a replay held on the CPU (``--buffer-device``) and the update moves
it to the device once, as a pack's update does.  Nothing else of a trial runs: no env, no
expert, no acting, no evaluation.

It reports member-updates/s: at Table 2's one update per real env step that is the members'
real env steps/s, an upper bound on a trial's rate since env stepping is left out.  Each
variant runs in eager mode, with ``torch.compile`` of the update and with
``torch.compile(mode="reduce-overhead")`` (CUDA graphs, on CUDA only) where torch allows;
a variant torch refuses is recorded with its error.  From the best rate it gives the time
the paper's LunarLander grid (100 trials × 1e6 real steps) would take, one pack after
another on one such device.

Only torch and the Ray-free modules of ``tte.algorithms`` (population, population_update,
networks) are needed: ``python benchmarks/bench_gpu.py [--device cuda] [--updates 200]``
runs from a clone without installing the project.  Results: ``results/bench_gpu.json`` on a
GPU, ``results/bench_gpu_cpu.json`` otherwise (with provenance: device, torch, date).
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import sys
import time
import types
from pathlib import Path
from typing import Any

import torch

REPO = Path(__file__).resolve().parents[1]


def _import_tte() -> None:
    """``tte.algorithms`` importable from this clone when the project is not installed (a GPU
    machine with torch alone): ``tte`` is the repository's root, as pyproject.toml maps it."""
    try:
        import tte.algorithms  # noqa: F401
    except ModuleNotFoundError:
        package = types.ModuleType("tte")
        package.__path__ = [str(REPO)]
        sys.modules["tte"] = package


_import_tte()

from tte.algorithms.networks import Actor, TwinSkipCritic  # noqa: E402
from tte.algorithms.population import Population  # noqa: E402
from tte.algorithms.population_update import PopulationLearner, UpdateSettings  # noqa: E402

K, OBS, ACT, J, HIDDEN, BATCH = 10, 8, 2, 10, (400, 300), 256
GRID_TRIALS, GRID_STEPS = 100, 1_000_000  # the paper's LunarLander grid
MODES = ("eager", "compile", "reduce-overhead")


class _Member(types.SimpleNamespace):
    """What :class:`Population` reads of a learner module: ``pi`` and ``skip_q`` (Ours)."""


def ours_population(device: str, k: int = K, hidden: tuple[int, ...] = HIDDEN) -> PopulationLearner:
    """K Ours members (actor and twin skip critic, member ``i`` built after ``manual_seed(i)``)
    on ``device``, with Table 2's update settings."""
    members = []
    for seed in range(k):
        torch.manual_seed(seed)
        members.append(_Member(pi=Actor(OBS, ACT, hidden), skip_q=TwinSkipCritic(OBS, ACT, J, hidden)))
    pop = Population(members, list(range(k)), device=device)
    return PopulationLearner(pop, UpdateSettings(actor_critic="skip"), group_size=k)


def synthetic_replay(rows: int, device: str = "cpu", seed: int = 0) -> dict[str, torch.Tensor]:
    """``rows`` replay rows of the skip ring's columns (the batch keys of Ours' update)."""
    g = torch.Generator().manual_seed(seed)
    length = torch.randint(1, J + 1, (rows,), generator=g)
    replay = {"obs": torch.randn(rows, OBS, generator=g),
              "actions": torch.rand(rows, ACT, generator=g) * 2 - 1,
              "skip_obs": torch.randn(rows, OBS, generator=g),
              "skip_act": torch.rand(rows, ACT, generator=g) * 2 - 1,
              "skip_len": length,
              "skip_ret": torch.randn(rows, generator=g),
              "skip_discount": 0.99 ** length.float(),
              "skip_next_obs": torch.randn(rows, OBS, generator=g),
              "skip_term": (torch.rand(rows, generator=g) < 0.01).float()}
    return {c: v.to(device) for c, v in replay.items()}


def sample(replay: dict[str, torch.Tensor], k: int, batch: int, g: torch.Generator) -> dict[str, torch.Tensor]:
    """Every member's minibatch, ``{column: [K, B, ...]}``, drawn on the replay's device."""
    rows = len(replay["obs"])
    idx = torch.randint(0, rows, (k, batch), generator=g).to(replay["obs"].device)
    return {c: v[idx] for c, v in replay.items()}


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def measure(device: str, mode: str = "eager", updates: int = 50, warmup: int = 5, k: int = K,
            hidden: tuple[int, ...] = HIDDEN, batch: int = BATCH, buffer_device: str = "cpu",
            replay_rows: int = 100_000) -> dict[str, Any]:
    """Member-updates/s of ``updates`` timed updates (after ``warmup``) in ``mode``
    (``eager``, ``compile`` or ``reduce-overhead``); ``{"error": ...}`` where torch refuses."""
    learner = ours_population(device, k, hidden)
    replay = synthetic_replay(replay_rows, buffer_device)
    gen = torch.Generator(replay["obs"].device).manual_seed(1)
    update = learner.update
    if mode != "eager":
        update = torch.compile(learner.update, mode=None if mode == "compile" else mode)
    try:
        t0 = time.perf_counter()
        for _ in range(warmup):
            update(sample(replay, k, batch, gen))
        _sync(device)
        warm_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(updates):
            losses = update(sample(replay, k, batch, gen))
        _sync(device)
        seconds = time.perf_counter() - t0
    except Exception as exc:  # noqa: BLE001 - a mode this torch cannot run is a result too
        return {"mode": mode, "error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:300]}"}
    finite = all(bool(torch.isfinite(v).all()) for v in losses.values())
    return {"mode": mode, "updates": updates, "seconds": seconds, "warmup_seconds": warm_s,
            "member_updates_per_s": k * updates / seconds, "losses_finite": finite,
            "num_updates_per_member": learner.num_updates[0]}


def device_name(device: str) -> str:
    """The GPU's name, or the CPU's model name (``/proc/cpuinfo`` where there is one)."""
    if device.startswith("cuda"):
        return torch.cuda.get_device_name(torch.device(device))
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def grid_hours(member_updates_per_s: float) -> float:
    """Hours of the LunarLander grid's updates (one per real step) at that rate."""
    return GRID_TRIALS * GRID_STEPS / member_updates_per_s / 3600


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--buffer-device", default="cpu", help="where the synthetic replay lives")
    p.add_argument("--updates", type=int, default=200)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--modes", default=",".join(MODES), help=f"comma-separated of {', '.join(MODES)}")
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    p.add_argument("--out", type=Path, help="default results/bench_gpu.json (cuda) or bench_gpu_cpu.json")
    a = p.parse_args(argv)
    if a.threads:
        torch.set_num_threads(a.threads)
    on_gpu = a.device.startswith("cuda")
    runs = []
    for mode in a.modes.split(","):
        if mode == "reduce-overhead" and not on_gpu:
            runs.append({"mode": mode, "error": "CUDA graphs need a CUDA device"})
        else:
            runs.append(measure(a.device, mode, a.updates, a.warmup, buffer_device=a.buffer_device))
        r = runs[-1]
        line = (f"{r['member_updates_per_s']:9.1f} member-updates/s ({r['updates']} updates of K = {K} in "
                f"{r['seconds']:.2f} s; warm-up {r['warmup_seconds']:.1f} s)" if "error" not in r
                else f"not run: {r['error']}")
        print(f"{a.device} {mode:16s} {line}", flush=True)
    rates = [r["member_updates_per_s"] for r in runs if "error" not in r]
    out = {"device": a.device, "device_name": device_name(a.device), "torch": torch.__version__,
           "python": platform.python_version(), "threads": torch.get_num_threads(),
           "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
           "shapes": {"K": K, "obs": OBS, "act": ACT, "J": J, "hidden": list(HIDDEN), "batch": BATCH},
           "buffer_device": a.buffer_device, "runs": runs,
           "note": "member-updates/s = member real steps/s at one update per real step (Table 2); "
                   "an upper bound: env stepping, acting and evaluation are not run"}
    if rates:
        best = max(rates)
        out["lunarlander_grid"] = {"trials": GRID_TRIALS, "real_steps": GRID_STEPS,
                                   "hours_at_best_rate": grid_hours(best)}
        print(f"LunarLander grid ({GRID_TRIALS} trials x {GRID_STEPS:.0e} steps) at {best:.1f} "
              f"member-updates/s: {grid_hours(best):.1f} h of updates on one {out['device_name']} "
              f"(env stepping not included)")
    path = a.out or REPO / "results" / ("bench_gpu.json" if on_gpu else "bench_gpu_cpu.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"-> {path}")
    return out


if __name__ == "__main__":
    main()
