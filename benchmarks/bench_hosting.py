"""The MPC as a shared Ray service against inside each trial (``--in-process-experts``),
as a user runs the degradation grid (``python benchmarks/bench_hosting.py``).

Each repeat runs one short sweep both ways, one after the other: ``tte sweep degrade
--scale paper --cells obs_noise:0.3 --methods ibrl --seeds 2 --steps 3000`` (an IBRL pack
of seeds 0-1, an expert query every real step and every hybrid-evaluation step), each in
its own archive and runs directory under a temporary folder. It reports each trial's
``wall_s`` (Tune's time_total_s, s), the sweep's wall time (Ray start, expert returns,
held-out episodes included, s) and whether the two hostings archived the same curves and
held-out returns.

Prints JSON with its provenance (commit, date, CPU); ``--out PATH`` also writes it
(``make bench-hosting``: ``results/bench_hosting.json``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from tte.platform import provenance

SWEEP = ["degrade", "--scale", "paper", "--cells", "obs_noise:0.3", "--methods", "ibrl",
         "--seeds", "2", "--no-dashboard", "--max-concurrent", "1"]
CURVES = ("eval", "train", "eval_noisy", "eval_hybrid")


def one_sweep(root: Path, steps: int, in_process: bool) -> dict[str, Any]:
    """Run the sweep once in ``root``; its wall time, its trials' ``wall_s`` and records."""
    env = {**os.environ, "TTE_ARCHIVE_DIR": str(root / "results"), "TTE_RUNS_DIR": str(root / "runs")}
    argv = [sys.executable, "-m", "tte.platform.cli", "sweep", *SWEEP, "--steps", str(steps)]
    argv += ["--in-process-experts"] if in_process else []
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    trials = root / "results" / "degrade" / "trials" / "paper"
    records = {p.name: json.loads(p.read_text()) for p in sorted(trials.glob("*steps-*.json"))}
    held = json.loads((root / "results" / "degrade" / "evaluation.json").read_text())
    return {"sweep_wall_s": wall,
            "trial_wall_s": sorted({r["wall_s"] for r in records.values()}),
            "curves": {n: {k: r.get(k) for k in CURVES} for n, r in records.items()},
            "held_out": {k: v.get("returns") for k, v in held.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    rows = []
    for i in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            service = one_sweep(Path(tmp) / "service", args.steps, in_process=False)
            inside = one_sweep(Path(tmp) / "inside", args.steps, in_process=True)
        rows.append({"service_trial_wall_s": service["trial_wall_s"],
                     "in_process_trial_wall_s": inside["trial_wall_s"],
                     "service_sweep_wall_s": round(service["sweep_wall_s"], 1),
                     "in_process_sweep_wall_s": round(inside["sweep_wall_s"], 1),
                     "trial_speedup": service["trial_wall_s"][0] / inside["trial_wall_s"][0],
                     "same_curves": service["curves"] == inside["curves"],
                     "same_held_out_returns": service["held_out"] == inside["held_out"]})
        print(json.dumps({"repeat": i, **rows[-1]}), flush=True)
    out = {**provenance.stamp(), "command": "make bench-hosting  (python benchmarks/bench_hosting.py)",
           "sweep": "tte sweep " + " ".join(SWEEP) + f" --steps {args.steps}",
           "load_avg_at_end": list(os.getloadavg()), "repeats": rows}
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
