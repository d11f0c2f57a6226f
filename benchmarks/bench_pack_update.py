"""Does a pack's update itself run faster per member than a single seed's, on this CPU?

``make bench-pack-update`` (``results/bench_pack_update.json``).  Times
:meth:`tte.algorithms.population_update.PopulationLearner.update` alone (LunarLander's
Ours shapes, as ``bench_gpu.py``: obs 8, act 2, J = 10, 400-300 nets, minibatches of 256,
synthetic replay) for four variants, in interleaved rounds on one core so that every
variant sees the same machine load:

- ``single``: one member (the single-seed update's kernels, :class:`StackedNet` with K = 1),
- ``pack_groups_of_one``: K = 10, each member's forward and backward alone (a pack's
  default on CPU, ``member_group_size=1``),
- ``pack_one_batch``: K = 10 in one batched forward and backward,
- ``pack_one_batch_compiled``: the same under ``torch.compile``.

It reports member-updates/s and each variant's ratio to ``single``: the part of the
pack's speed-up (``pack_speedup`` in ``results/bench.json``) that the update can give; the
rest of a trial (env, expert, acting, RLlib's loop) is not run here.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))

from bench_gpu import device_name, ours_population, sample, synthetic_replay  # noqa: E402

from tte.platform import provenance  # noqa: E402

K = 10
VARIANTS = {  # name: (members, members per batched forward/backward, compiled)
    "single": (1, 1, False),
    "pack_groups_of_one": (K, 1, False),
    "pack_one_batch": (K, K, False),
    "pack_one_batch_compiled": (K, K, True),
}


def build(members: int, group: int, compiled: bool):
    """The learner's update function for one variant, and its member count."""
    learner = ours_population("cpu", members)
    learner.groups = [(k0, learner.pop.group(k0, min(k0 + group, members)))
                      for k0 in range(0, members, group)]
    return (torch.compile(learner.update) if compiled else learner.update), members


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--member-updates", type=int, default=100,
                   help="member-updates per variant and round (K = 10: 10 updates)")
    p.add_argument("--variants", default=",".join(VARIANTS),
                   help=f"comma-separated of {', '.join(VARIANTS)} (single is always run)")
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "results" / "bench_pack_update.json")
    a = p.parse_args(argv)
    chosen = ["single", *(v for v in a.variants.split(",") if v != "single")]
    unknown = [v for v in chosen if v not in VARIANTS]
    if a.rounds <= 0 or a.member_updates < K or unknown:
        sys.exit(f"bench_pack_update: --rounds must be positive, --member-updates at least {K} "
                 f"and --variants of {', '.join(VARIANTS)}" + (f" (not {unknown[0]!r})" if unknown else ""))
    cores, threads = os.sched_getaffinity(0), torch.get_num_threads()
    os.sched_setaffinity(0, {min(cores)})
    torch.set_num_threads(1)
    try:
        return _run(a, chosen)
    finally:  # a caller (a test) keeps its own cores and threads
        os.sched_setaffinity(0, cores)
        torch.set_num_threads(threads)


def _run(a: argparse.Namespace, chosen: list[str]) -> dict:
    replay, gen = synthetic_replay(20_000), torch.Generator().manual_seed(1)
    variants = {}
    for name in chosen:
        spec = VARIANTS[name]
        print(f"[bench] {name}: building and warming up", flush=True)
        update, members = build(*spec)
        for _ in range(3):  # torch.compile compiles here
            update(sample(replay, members, 256, gen))
        variants[name] = (update, members)
    done = {name: [0, 0.0] for name in variants}
    for r in range(a.rounds):
        for name, (update, members) in variants.items():
            n = a.member_updates // members
            t0 = time.perf_counter()
            for _ in range(n):
                update(sample(replay, members, 256, gen))
            done[name][0] += n * members
            done[name][1] += time.perf_counter() - t0
        print(f"[bench] round {r + 1}/{a.rounds}", flush=True)
    rates = {name: u / s for name, (u, s) in done.items()}
    out = {**provenance.stamp(), "device_name": device_name("cpu"), "torch": torch.__version__,
           "threads": 1, "members": K, "rounds": a.rounds, "load_avg_at_end": os.getloadavg(),
           "member_updates_per_s": rates,
           "vs_single": {name: rate / rates["single"] for name, rate in rates.items()},
           "note": "update alone (no env, expert or acting), synthetic replay, one core"}
    for name, rate in rates.items():
        print(f"{name:26s} {rate:7.1f} member-updates/s   x{out['vs_single'][name]:.2f} vs single")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"-> {a.out}")
    return out


if __name__ == "__main__":
    main()
