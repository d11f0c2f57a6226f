"""Eq. (4) vs TempoRL's skip target for Ours on constrained CartPole (nominal MPC).

Runs ``ours`` with ``skip_target="eq4"`` (bootstrap on γ^j max_j' Q̄(s', π(s'), j')) and
``skip_target="critic"`` (bootstrap on γ^j Q(s', π(s'))) for ``--seeds`` seeds and
``--steps`` real env steps each (β schedule over the same horizon), with Ray Tune on the local
cores, and writes the evaluation curves and a summary to results/skip_targets.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--eval-interval", type=int, default=1000)
    ap.add_argument("--out", default=str(ROOT / "results" / "skip_targets.json"))
    args = ap.parse_args()

    import ray
    from ray import tune

    from tte.algorithms import build_config

    ray.init(address="local", include_dashboard=False, log_to_driver=False)
    config = build_config("ours", "cartpole", "mpc", seed=tune.grid_search(list(range(args.seeds))),
                          beta_horizon=args.steps, eval_interval=args.eval_interval, eval_episodes=5,
                          skip_target=tune.grid_search(["eq4", "critic"]), sample_chunk=8)
    t0 = time.time()
    grid = tune.Tuner(config.algo_class, param_space=config, run_config=tune.RunConfig(
        stop={"tte/real_env_steps": args.steps}, verbose=1,
        storage_path=str(ROOT / "runs" / "ray_results"), name="skip_targets")).fit()
    curves: dict[str, list] = {"eq4": [], "critic": []}
    for r in grid:
        df = r.metrics_dataframe
        evals = {}
        for rows in df["tte/evaluations"]:
            for e in rows:
                evals[int(e["eval_at_steps"])] = e["eval_return_mean"]
        curves[r.config["skip_target"]].append(sorted(evals.items()))
    summary = {}
    for name, runs in curves.items():
        finals = [run[-1][1] for run in runs]
        aucs = [float(np.mean([v for _, v in run])) for run in runs]
        summary[name] = {"final_eval_median": float(np.median(finals)), "final_evals": finals,
                         "mean_eval_over_training": aucs, "mean_eval_median": float(np.median(aucs))}
        print(f"{name:>6}: final eval {finals}  mean eval over training {np.round(aucs, 1).tolist()}")
    out = {"steps": args.steps, "seeds": args.seeds, "wall_s": time.time() - t0, "summary": summary,
           "curves": curves, "date": time.strftime("%Y-%m-%d %H:%M")}
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
