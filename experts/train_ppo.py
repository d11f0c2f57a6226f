"""Train the LunarLander PPO expert with RLlib (new API stack) and export it for torch-only use.

``python -m tte.experts.train_ppo --exp lunarlander`` trains on the NO-WIND env (paper §4.1)
and writes ``experts/weights/ppo_lunarlander.pt`` (state dict of plain tensors: observation
mean/std and the actor MLP) and ``ppo_lunarlander.json`` (training metadata).

Hyperparameters follow rl-zoo's PPO for LunarLanderContinuous (gamma 0.999, lambda 0.98,
entropy 0.01, 4 epochs of minibatches of 64, 16 parallel envs x 1024 steps per iteration),
with RLlib's MeanStdFilter for observation normalisation; the filter's running mean/std are
baked into the exported weights.  Training stops at ``--max-steps`` env steps or once the deterministic
mean return over ``--eval-episodes`` seeded episodes reaches ``--target``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

EXPERIMENTS: dict[str, str] = {"lunarlander": "tte/LunarLander-nowind-v0"}
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"

#: PPO hyperparameters (rl-zoo LunarLanderContinuous, adapted to RLlib's names).
HPARAMS: dict[str, Any] = {
    "gamma": 0.999,
    "lambda_": 0.98,
    "entropy_coeff": 0.01,
    "num_epochs": 4,
    "lr": 3e-4,
    "clip_param": 0.2,
    "vf_loss_coeff": 0.5,
    "vf_clip_param": 1e6,  # RLlib's default (10) clips the value loss of ~100-scale returns
    "use_kl_loss": False,
    "grad_clip": 0.5,
    "num_envs": 16,
    "rollout_fragment_length": 1024,
    "minibatch_size": 64,
    "fcnet_hiddens": [64, 64],
    "fcnet_activation": "tanh",
    "obs_norm": True,
    "obs_clip": 10.0,
}


def export_policy(module: Any, obs_filter: dict[str, Any] | None, obs_dim: int) -> dict:
    """Plain-tensor state dict of the actor: ``obs_mean/obs_std [obs_dim]`` + ``net.{i}.*``.

    The mean action is the first ``act_dim`` outputs of the last layer (RLlib's DiagGaussian
    head outputs ``[mean, log_std]``).
    """
    import torch

    linears = [m for m in module.encoder.actor_encoder.modules() if isinstance(m, torch.nn.Linear)]
    linears += [m for m in module.pi.modules() if isinstance(m, torch.nn.Linear)]
    state: dict[str, torch.Tensor] = {}
    for i, layer in enumerate(linears):
        state[f"net.{i}.weight"] = layer.weight.detach().cpu().clone().float()
        state[f"net.{i}.bias"] = layer.bias.detach().cpu().clone().float()
    if obs_filter is None:
        mean, std = np.zeros(obs_dim), np.ones(obs_dim)
    else:
        mean, std = obs_filter["mean"], obs_filter["std"]
    state["obs_mean"] = torch.as_tensor(np.asarray(mean), dtype=torch.float32)
    state["obs_std"] = torch.as_tensor(np.asarray(std), dtype=torch.float32)
    return state


def check_export(module: Any, state: dict, obs_clip: float | None) -> float:
    """Max |difference| between RLlib's action-dist inputs and the exported MLP on random obs."""
    import torch

    from tte.experts.ppo import PPOExpert

    obs = np.random.default_rng(0).normal(size=(64, state["obs_mean"].numel())) * 2.0
    expert = PPOExpert(state, obs_clip=obs_clip)
    mean, log_std = expert._forward(obs)
    x = (obs - state["obs_mean"].numpy()) / state["obs_std"].numpy()
    if obs_clip is not None:
        x = np.clip(x, -obs_clip, obs_clip)
    with torch.no_grad():
        out = module.forward_inference({"obs": torch.as_tensor(x, dtype=torch.float32)})
    ref = out["action_dist_inputs"].numpy()
    return float(np.abs(np.concatenate([mean, log_std], axis=1) - ref).max())


def filter_stats(algo: Any) -> dict[str, Any] | None:
    """Running mean/std of the local env runner's MeanStdFilter, or None if there is none."""
    from ray.rllib.connectors.env_to_module import MeanStdFilter

    pipeline = algo.env_runner._env_to_module
    for conn in pipeline.connectors:
        if isinstance(conn, MeanStdFilter):
            filt = next(iter(conn._filters.values()))
            rs = filt.running_stats
            return {"mean": np.array(rs.mean), "std": np.array(rs.std) + 1e-8, "n": int(rs.n)}
    return None


def build_config(env_id: str, seed: int, hp: dict[str, Any]) -> Any:
    """RLlib PPOConfig for a 2-core machine: sampling in the driver (0 env runners)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.connectors.env_to_module import MeanStdFilter
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    import tte.envs  # noqa: F401  (registers the env ids)

    runners: dict[str, Any] = dict(
        num_env_runners=0,
        num_envs_per_env_runner=hp["num_envs"],
        rollout_fragment_length=hp["rollout_fragment_length"],
        gym_env_vectorize_mode="sync",
    )
    if hp["obs_norm"]:
        runners["env_to_module_connector"] = lambda env, spaces, device: MeanStdFilter(
            clip_by_value=hp["obs_clip"]
        )
    return (
        PPOConfig()
        .environment(env_id)
        .env_runners(**runners)
        .learners(num_learners=0)
        .training(
            gamma=hp["gamma"],
            lambda_=hp["lambda_"],
            entropy_coeff=hp["entropy_coeff"],
            num_epochs=hp["num_epochs"],
            lr=hp["lr"],
            clip_param=hp["clip_param"],
            vf_loss_coeff=hp["vf_loss_coeff"],
            vf_clip_param=hp["vf_clip_param"],
            use_kl_loss=hp["use_kl_loss"],
            grad_clip=hp["grad_clip"],
            grad_clip_by="global_norm",
            train_batch_size_per_learner=hp["num_envs"] * hp["rollout_fragment_length"],
            minibatch_size=hp["minibatch_size"],
        )
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=hp["fcnet_hiddens"],
                fcnet_activation=hp["fcnet_activation"],
                vf_share_layers=False,
            )
        )
        .debugging(seed=seed, log_level="ERROR")
        .reporting(metrics_num_episodes_for_smoothing=50)
    )


def save(out_dir: Path, exp: str, best: dict[str, Any], hp: dict[str, Any], info: dict) -> None:
    """Write ``ppo_<exp>.pt`` (plain tensors) and ``ppo_<exp>.json`` (training metadata)."""
    import torch

    out_dir.mkdir(parents=True, exist_ok=True)
    torch.save(best["state"], out_dir / f"ppo_{exp}.pt")
    meta = {
        "exp": exp,
        "env_id": EXPERIMENTS[exp],
        "algorithm": "RLlib PPO (new API stack), ray 2.61",
        **info,
        "env_steps_at_export": best["steps"],
        "eval_mean_return": round(best["score"], 2),
        "hyperparameters": hp,
        "architecture": {
            "layers": [8, *hp["fcnet_hiddens"], 4],
            "activation": hp["fcnet_activation"],
            "output": "first 2 outputs = action mean (rest: log_std), clipped to [-1, 1]",
            "obs_normalisation": "clip((obs - obs_mean) / obs_std, -obs_clip, obs_clip)",
            "obs_clip": hp["obs_clip"] if hp["obs_norm"] else None,
        },
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    }
    (out_dir / f"ppo_{exp}.json").write_text(json.dumps(meta, indent=2) + "\n")


def train(args: argparse.Namespace) -> dict[str, Any]:
    """Train, evaluate periodically with the exported torch policy, keep the best export.

    The best export so far is written after every improving eval, so an interrupted run
    still leaves usable weights.
    """
    import ray
    import torch

    from tte.experts.ppo import PPOExpert
    from tte.experts.table import run_episodes

    torch.set_num_threads(args.threads)
    env_id = EXPERIMENTS[args.exp]
    hp = dict(HPARAMS)
    hp["obs_norm"] = not args.no_obs_norm
    for key in ("lr", "minibatch_size", "entropy_coeff"):
        if getattr(args, key) is not None:
            hp[key] = getattr(args, key)
    obs_clip = hp["obs_clip"] if hp["obs_norm"] else None
    out_dir = Path(args.out_dir)
    eval_seeds = list(range(10_000, 10_000 + args.eval_episodes))
    print(f"PPO on {env_id}: {json.dumps(hp)}", flush=True)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    try:
        algo = build_config(env_id, args.seed, hp).build_algo()
        t0 = time.time()
        steps, it, best = 0, 0, {"score": -np.inf, "steps": 0}
        while steps < args.max_steps:
            res = algo.train()
            it += 1
            er = res["env_runners"]
            steps = int(er.get("num_env_steps_sampled_lifetime", steps))
            ret = er.get("episode_return_mean", float("nan"))
            wall = time.time() - t0
            print(
                f"iter {it:3d}  steps {steps:8d}  return {ret:8.1f}  "
                f"steps/s {steps / wall:6.0f}  wall {wall:6.0f}s",
                flush=True,
            )
            if it % args.eval_every == 0 or steps >= args.max_steps:
                module = algo.get_module()
                state = export_policy(module, filter_stats(algo), obs_dim=8)
                err = check_export(module, state, obs_clip)
                if err > 1e-4:
                    raise RuntimeError(f"exported policy differs from RLlib's by {err:.2e}")
                rets = run_episodes(PPOExpert(state, obs_clip=obs_clip), env_id, eval_seeds)
                score = float(np.mean(rets))
                print(f"  eval  mean {score:7.1f}  std {np.std(rets):6.1f}  (n={len(rets)})", flush=True)
                info = {
                    "env_steps_total": steps,
                    "iterations": it,
                    "wall_time_s": round(time.time() - t0, 1),
                    "eval_episodes": args.eval_episodes,
                    "eval_seeds": f"{eval_seeds[0]}..{eval_seeds[-1]}",
                    "seed": args.seed,
                }
                if score > best["score"]:
                    best = {"score": score, "state": state, "steps": steps}
                    save(out_dir, args.exp, best, hp, info)
                if score >= args.target:
                    break
        algo.stop()
    finally:
        ray.shutdown()
    wall = time.time() - t0
    info.update(env_steps_total=steps, iterations=it, wall_time_s=round(wall, 1))
    save(out_dir, args.exp, best, hp, info)
    print(f"saved {out_dir}/ppo_{args.exp}.pt  eval mean {best['score']:.1f}  "
          f"(at {best['steps']} steps)  total {steps} steps  wall {wall:.0f}s", flush=True)
    return info


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--exp", default="lunarlander", help=f"one of: {', '.join(EXPERIMENTS)}")
    p.add_argument("--max-steps", type=int, default=1_500_000, help="env-step budget")
    p.add_argument("--target", type=float, default=260.0, help="stop at this eval mean")
    p.add_argument("--eval-every", type=int, default=5, help="iterations between evals")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--lr", type=float, help=f"override lr ({HPARAMS['lr']})")
    p.add_argument("--minibatch-size", type=int, help=f"override ({HPARAMS['minibatch_size']})")
    p.add_argument("--entropy-coeff", type=float, help=f"override ({HPARAMS['entropy_coeff']})")
    p.add_argument("--no-obs-norm", action="store_true", help="disable MeanStdFilter")
    p.add_argument("--out-dir", default=str(WEIGHTS_DIR))
    args = p.parse_args(argv)
    if args.exp not in EXPERIMENTS:
        print(f"error: unknown --exp {args.exp!r}; known: {', '.join(EXPERIMENTS)}", file=sys.stderr)
        return 2
    if args.max_steps <= 0 or args.eval_episodes <= 0 or args.eval_every <= 0:
        print("error: --max-steps, --eval-episodes and --eval-every must be positive", file=sys.stderr)
        return 2
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    train(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
