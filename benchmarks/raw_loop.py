"""The learner's updates in a plain PyTorch loop (CleanRL style), for benchmarking.

Same networks (``TTETorchRLModule``), same losses (``tte.algorithms.losses``), same buffer
and skip env as the RLlib algorithm, without RLlib.  ``run(method, env, steps)`` returns the
real env steps per second measured after ``learning_starts``.
"""

from __future__ import annotations

import time

import torch

from tte.algorithms.buffer import SkipReplayBuffer
from tte.algorithms.config import METHODS, default_max_skip, make_base_env
from tte.algorithms.losses import actor_loss, critic_loss, polyak_update, skip_loss
from tte.algorithms.rl_module import TTETorchRLModule
from tte.algorithms.schedules import make_beta_schedule
from tte.algorithms.skip_env import SkipMDPWrapper


def run(method: str, env_name: str, steps: int, expert=None, *, learning_starts: int = 1000,
        batch_size: int = 256, seed: int = 0, total_steps: int = 100_000,
        fused: bool = True) -> dict:
    """Train ``method`` for ``learning_starts + steps`` real steps; time the last ``steps``."""
    torch.manual_seed(seed)
    spec = METHODS[method]
    J = 1 if spec["mode"] in ("none", "dagger") else default_max_skip(env_name)
    beta = make_beta_schedule(spec.get("beta_schedule", "constant"), total_steps, **spec.get("beta_kwargs", {}))
    env = SkipMDPWrapper(make_base_env(env_name), expert=expert, mode=spec["mode"], max_skip=J,
                         beta=beta, random_steps=learning_starts, seed=seed)
    m = TTETorchRLModule(observation_space=env.observation_space, action_space=env.action_space,
                         model_config={"hidden": (400, 300)})
    m.make_target_networks()
    opt_pi = torch.optim.Adam(m.pi.parameters(), lr=3e-4, fused=fused)
    opt_q = torch.optim.Adam(m.q.parameters(), lr=3e-4, fused=fused)
    opt_skip = torch.optim.Adam(m.skip_q.parameters(), lr=3e-4, fused=fused) if m.skip_q is not None else None
    buf = SkipReplayBuffer(1_000_000, env.observation_space.shape[0], env.action_space[0].shape[0],
                           J, 0.99, seed=seed)
    obs, _ = env.reset(seed=seed)
    n_updates, t0 = 0, None
    while env.real_steps < learning_starts + steps:
        if t0 is None and env.real_steps >= learning_starts:
            t0, s0 = time.perf_counter(), env.real_steps
        with torch.no_grad():
            out = m._forward_exploration({"obs": torch.as_tensor(obs[None], dtype=torch.float32)})
        a, j = out["actions"]
        obs, _, term, trunc, info = env.step((a[0].numpy(), int(j[0])))
        o, act, r, o2, d, _, labels = info["tte_inner"]
        n = buf.add_skip(o, act, r, o2, d, labels)
        if term or trunc:
            obs, _ = env.reset()
        if env.real_steps < learning_starts:
            continue
        for _ in range(n):
            batch = {k: torch.from_numpy(v) for k, v in buf.sample(batch_size).items()}
            n_updates += 1
            loss = critic_loss(m, batch, 0.99, 0.2, 0.5)
            opt_q.zero_grad(set_to_none=True)
            loss.backward()
            opt_q.step()
            if opt_skip is not None and "skip_obs" in batch:
                loss = skip_loss(m, batch, spec.get("skip_target", "eq4"), 0.2, 0.5)
                opt_skip.zero_grad(set_to_none=True)
                loss.backward()
                opt_skip.step()
            if n_updates % 2 == 0:
                loss = actor_loss(m, batch)
                opt_pi.zero_grad(set_to_none=True)
                loss.backward()  # also fills Q's grads; they are zeroed before Q's next step
                opt_pi.step()
                for main, target in m.get_target_network_pairs():
                    polyak_update(main, target, 0.005)
    dt = time.perf_counter() - t0
    return {"steps": env.real_steps - s0, "seconds": dt, "steps_per_s": (env.real_steps - s0) / dt}
