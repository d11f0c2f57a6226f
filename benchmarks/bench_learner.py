"""Learner throughput: real env steps/s of one 1-CPU trial on LunarLander (no wind).

Side by side in one run, pinned to one core with one torch thread:
- the RLlib algorithm (``tte.algorithms``) for ``td3`` and ``ours``: the default (fp32, the
  project's ``TTEEnvRunner``, chunks of 8 decisions), the same with one decision per chunk
  (``sample_chunk=1``: no update lags its step by more than one skip), with RLlib's stock
  ``SingleAgentEnvRunner``, and with bf16 autocast (+ ``torch.compile`` of the losses),
- the project's raw-PyTorch loop doing the same updates (``benchmarks/raw_loop.py``), in fp32
  and with bf16 + compile,
- Stable-Baselines3 TD3 with the same nets and Table 2 settings,
- a pack of K = 10 seeds in one trial (``build_config(..., member_seeds=range(10))``) for
  ``td3`` and ``ours`` (and ``ours`` with all 10 members in one batched forward/backward
  instead of the default groups of ``member_group_size``): its steps/s is per member
  (each member's mean real steps over the time),
  and ``pack_speedup`` is the pack's member-steps/s (K × per member) over the single-seed
  trial's steps/s on the same core: how many more seeds a core trains per second,
- the roofline fraction of one update, single-seed and pack (``pack_measures.py``), and the
  resident memory of a K = 10 pack with full 1e6 replay buffers (``pack_memory_gib``).
After a warm-up of 1000 steps without updates and 200 with (compiled entries compile
there), the entries run round-robin in segments of
``--segment`` real steps (one update per step) until each has run ``--steps``, so all of them
see the same machine load; each entry's steps/s is its steps over its own time.
Writes results/bench.json (with ``--only``, the rows it runs replace those already there and
the others stay).  ``make bench-learner``; ``make bench-pack`` runs the pack rows alone.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from tte.platform import provenance

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))
ENV = "lunarlander-nowind"
LEARNING_STARTS = 1000  # Table 2's
WARMUP = LEARNING_STARTS + 200  # the last 200 with updates: torch.compile compiles here


def lunar_expert():
    import tte.experts

    try:
        return tte.experts.make("ppo"), "ppo"
    except Exception:  # weights not trained yet
        return tte.experts.make("heuristic"), "heuristic"


class SB3Entry:
    """Stable-Baselines3 TD3 with the paper's nets and Table 2 settings, run in segments."""

    def __init__(self) -> None:
        from stable_baselines3 import TD3
        from stable_baselines3.common.noise import NormalActionNoise

        import tte.envs
        from tte.algorithms.defaults import TABLE2

        hp = TABLE2
        self.model = TD3("MlpPolicy", tte.envs.make(ENV), learning_rate=hp.actor_lr,
                         buffer_size=hp.buffer_capacity, learning_starts=LEARNING_STARTS,
                         batch_size=hp.batch_size, tau=hp.tau, gamma=hp.gamma, train_freq=1,
                         gradient_steps=1,
                         action_noise=NormalActionNoise(np.zeros(2), hp.exploration_noise * np.ones(2)),
                         policy_delay=hp.policy_delay, target_policy_noise=hp.target_noise,
                         target_noise_clip=hp.noise_clip,
                         policy_kwargs={"net_arch": list(hp.hidden)}, seed=0, device="cpu")

    @property
    def real_steps(self) -> int:
        return self.model.num_timesteps

    def advance(self, n: int) -> None:
        self.model.learn(n, reset_num_timesteps=False)


class RawEntry:
    def __init__(self, method: str, expert, fast: bool = False) -> None:
        from raw_loop import RawLoop

        self.loop = RawLoop(method, ENV, expert, learning_starts=LEARNING_STARTS, bf16=fast, compile_losses=fast)
        self.advance = self.loop.advance

    @property
    def real_steps(self) -> int:
        return self.loop.real_steps


PACK = 10  # members of the pack rows


class RLlibEntry:
    """The RLlib algorithm; one ``train()`` call per segment."""

    def __init__(self, method: str, expert, chunk: int = 8, bf16: bool = False, compile_losses: bool = False,
                 stock_runner: bool = False, segment: int = 100, member_seeds=None) -> None:
        from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

        from tte.algorithms import build_config

        config = build_config(method, ENV, expert, steps_per_iteration=segment, eval_interval=10**9,
                              eval_episodes=1, sample_chunk=chunk, learning_starts=LEARNING_STARTS,
                              bf16_autocast=bf16, compile_losses=compile_losses, member_seeds=member_seeds)
        if stock_runner:
            config.env_runners(env_runner_cls=SingleAgentEnvRunner)
        self.algo = config.build_algo()

    @property
    def real_steps(self) -> int:
        return self.algo.real_steps

    def advance(self, n: int) -> None:
        target = self.real_steps + n
        while self.real_steps < target:
            self.algo.train()

    def update(self) -> None:
        """Two gradient updates as the trial runs them (minibatch sampled, then the update):
        one with the delayed actor step and one without (policy_delay 2)."""
        self.algo._learn(2)


class PackEntry(RLlibEntry):
    """A pack of ``PACK`` seeds in one trial; ``real_steps`` is the members' mean."""

    def __init__(self, method: str, expert, segment: int = 100, group_size: int | None = None) -> None:
        super().__init__(method, expert, segment=segment, member_seeds=list(range(PACK)))
        if group_size is not None:  # members per batched forward/backward (default: the config's)
            learner = self.algo.pack.learner
            learner.groups = [(k0, learner.pop.group(k0, min(k0 + group_size, PACK)))
                              for k0 in range(0, PACK, group_size)]

    @property
    def real_steps(self) -> float:
        return float(np.mean([m.real_steps for m in self.algo.pack.members]))

    def update(self) -> None:
        for _ in range(2):  # with and without the delayed actor step, as RLlibEntry.update
            self.algo.pack._update(torch.ones(PACK, dtype=torch.bool))


def pack_figures(results: dict, entries: dict) -> dict:
    """``pack_speedup`` and ``roofline_fraction`` (with the details) from the pack rows."""
    from pack_measures import roofline

    out: dict = {"pack_members": PACK}
    speed = {}
    for method in ("ours", "td3"):
        single, pack = results.get(f"rllib_{method}"), results.get(f"pack{PACK}_{method}")
        if single and pack:
            speed[method] = PACK * pack["steps_per_s"] / single["steps_per_s"]
    if speed:
        out["pack_speedup"] = speed
    roof = {}
    for method in ("ours", "td3"):
        for kind, name in (("single", f"rllib_{method}"), ("pack", f"pack{PACK}_{method}"),
                           ("pack_one_batch", f"pack{PACK}_{method}_one_batch")):
            if name in entries:
                roof[f"{kind}_{method}"] = roofline(entries[name].update)
    if roof:
        out["roofline"] = roof
        method = "ours" if "single_ours" in roof or "pack_ours" in roof else "td3"
        out["roofline_fraction"] = {k: roof[f"{k}_{method}"]["fraction"]
                                    for k in ("single", "pack", "pack_one_batch") if f"{k}_{method}" in roof}
        out["roofline_fraction_method"] = method
    return out


def raw_counterpart(name: str) -> str | None:
    """The raw loop with the same method and precision (``rllib_ours_bf16_compile`` ->
    ``raw_ours_bf16_compile``); None for SB3 and the raw entries themselves."""
    if not name.startswith("rllib_"):
        return None
    method = "ours" if "_ours" in name else "td3"
    if name.endswith("bf16_compile"):
        return f"raw_{method}_bf16_compile"
    return None if "bf16" in name else f"raw_{method}"


def add_ratios(results: dict) -> None:
    """``vs_sb3`` and ``vs_raw`` (steps/s ratios) for every entry, in place."""
    sb3 = results.get("sb3_td3", {}).get("steps_per_s")
    for name, r in results.items():
        raw = results.get(raw_counterpart(name) or "", {}).get("steps_per_s")
        r["vs_sb3"] = r["steps_per_s"] / sb3 if sb3 else None
        r["vs_raw"] = r["steps_per_s"] / raw if raw else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000, help="timed real env steps per entry")
    ap.add_argument("--segment", type=int, default=100, help="real env steps per entry and round")
    ap.add_argument("--only", nargs="*", help="subset of entries to run")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench.json"))
    ap.add_argument("--no-memory", action="store_true", help="skip the pack's memory measurement")
    args = ap.parse_args()
    if args.steps <= 0:
        sys.exit("bench_learner: --steps must be positive")

    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    torch.set_num_threads(1)
    import ray

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, configure_logging=False)
    expert, expert_name = lunar_expert()
    seg = args.segment
    makers = {
        "sb3_td3": lambda: SB3Entry(),
        "raw_td3": lambda: RawEntry("td3", None),
        "rllib_td3": lambda: RLlibEntry("td3", None, segment=seg),
        "rllib_td3_chunk1": lambda: RLlibEntry("td3", None, chunk=1, segment=seg),
        "rllib_td3_stock_runner": lambda: RLlibEntry("td3", None, stock_runner=True, segment=seg),
        "rllib_td3_bf16": lambda: RLlibEntry("td3", None, bf16=True, segment=seg),
        "raw_td3_bf16_compile": lambda: RawEntry("td3", None, fast=True),
        "rllib_td3_bf16_compile": lambda: RLlibEntry("td3", None, bf16=True, compile_losses=True, segment=seg),
        "raw_ours": lambda: RawEntry("ours", expert),
        "rllib_ours": lambda: RLlibEntry("ours", expert, segment=seg),
        "rllib_ours_chunk1": lambda: RLlibEntry("ours", expert, chunk=1, segment=seg),
        "rllib_ours_bf16": lambda: RLlibEntry("ours", expert, bf16=True, segment=seg),
        "raw_ours_bf16_compile": lambda: RawEntry("ours", expert, fast=True),
        "rllib_ours_bf16_compile": lambda: RLlibEntry("ours", expert, bf16=True, compile_losses=True, segment=seg),
        f"pack{PACK}_td3": lambda: PackEntry("td3", None, segment=seg),
        f"pack{PACK}_ours": lambda: PackEntry("ours", expert, segment=seg),
        f"pack{PACK}_ours_one_batch": lambda: PackEntry("ours", expert, segment=seg, group_size=PACK),
    }
    entries = {}
    for name, make in makers.items():
        if args.only and name not in args.only:
            continue
        print(f"[bench] {name}: building and warming up ({WARMUP} steps)", flush=True)
        entries[name] = make()
        while entries[name].real_steps < WARMUP:
            entries[name].advance(WARMUP - entries[name].real_steps)
    # Round-robin: every entry runs one segment per round, so all see the same machine load.
    timing = {name: {"steps": 0, "seconds": 0.0} for name in entries}
    rounds = max(args.steps // args.segment, 1)
    for k in range(rounds):
        for name, entry in entries.items():
            s0, t0 = entry.real_steps, time.perf_counter()
            entry.advance(args.segment)
            timing[name]["seconds"] += time.perf_counter() - t0
            timing[name]["steps"] += entry.real_steps - s0
        if (k + 1) % max(rounds // 5, 1) == 0:
            print(f"[bench] round {k + 1}/{rounds}", flush=True)
    results = {name: {**t, "steps_per_s": t["steps"] / t["seconds"]} for name, t in timing.items()}
    for name in results:
        if name.startswith("pack"):
            results[name]["per"] = f"member (mean of {PACK} members' real steps)"
    print("[bench] roofline of one update", flush=True)
    figures = pack_figures(results, entries)
    for e in entries.values():
        if isinstance(e, RLlibEntry):
            e.algo.stop()
    ray.shutdown()

    add_ratios(results)
    print(f"\n{'entry':<26} {'steps/s':>9} {'× SB3':>7} {'× raw':>7}   (raw: same method and precision)")
    fmt = lambda x: f"{x:7.2f}" if x else "      -"  # noqa: E731
    for name, r in results.items():
        print(f"{name:<26} {r['steps_per_s']:9.1f} {fmt(r['vs_sb3'])} {fmt(r['vs_raw'])}")
    if not args.no_memory:
        from pack_measures import pack_memory

        print(f"[bench] memory of a {PACK}-member pack with full buffers", flush=True)
        figures["pack_memory"] = pack_memory(PACK)
        figures["pack_memory_gib"] = figures["pack_memory"]["process_rss_gib"]
    for key in ("pack_speedup", "roofline_fraction", "pack_memory_gib"):
        if key in figures:
            print(f"{key}: {figures[key]}")
    out = {"env": ENV, "expert": expert_name, "timed_steps": args.steps, "segment": args.segment,
           "method": "round-robin segments after warm-up", "learning_starts": LEARNING_STARTS, "warmup_steps": WARMUP,
           **provenance.stamp(), "torch": torch.__version__, "load_avg_at_end": os.getloadavg(), "results": results}
    out |= figures
    previous = json.loads(Path(args.out).read_text()) if args.only and Path(args.out).exists() else {}
    if previous:  # --only: the rows run now replace theirs; the rest are the earlier run's
        out["results"] = previous.get("results", {}) | results
        out = previous | out
        out["rows_of_this_run"] = sorted(results)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
