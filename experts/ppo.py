"""The LunarLander PPO expert (paper §4.1): an MLP trained with RLlib, loaded with torch only.

Weights: ``experts/weights/ppo_lunarlander.pt`` (written by :mod:`tte.experts.train_ppo`), a
state dict of plain tensors: ``obs_mean, obs_std [8]`` and ``net.{i}.weight/bias`` of a tanh
MLP whose last layer outputs ``[mean(2), log_std(2)]``.  The deterministic action is the
mean, clipped to ``[-1, 1]``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from tte.experts.base import BaseExpert

WEIGHTS = Path(__file__).resolve().parent / "weights" / "ppo_lunarlander.pt"
_ACTIVATIONS = {"tanh": torch.tanh, "relu": torch.relu}


class PPOExpert(BaseExpert):
    """Deterministic (or sampled) Gaussian PPO policy; ``act(obs[8]) -> action[2]`` in [-1, 1]."""

    name = "ppo"

    def __init__(
        self,
        state: dict[str, torch.Tensor],
        deterministic: bool = True,
        activation: str = "tanh",
        obs_clip: float | None = 10.0,
        seed: int | None = None,
    ) -> None:
        n_layers = len([k for k in state if k.startswith("net.") and k.endswith(".weight")])
        self.weights = [state[f"net.{i}.weight"].double() for i in range(n_layers)]
        self.biases = [state[f"net.{i}.bias"].double() for i in range(n_layers)]
        self.obs_mean = state["obs_mean"].double()
        self.obs_std = state["obs_std"].double()
        self.act_dim = self.weights[-1].shape[0] // 2
        self.deterministic = deterministic
        self.obs_clip = obs_clip
        self._act = _ACTIVATIONS[activation]
        self._rng = np.random.default_rng(seed)

    @torch.no_grad()
    def _forward(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``obs [N, 8] -> (mean [N, 2], log_std [N, 2])``."""
        x = (torch.as_tensor(obs, dtype=torch.float64) - self.obs_mean) / self.obs_std
        if self.obs_clip is not None:
            x = x.clamp(-self.obs_clip, self.obs_clip)
        for w, b in zip(self.weights[:-1], self.biases[:-1], strict=True):
            x = self._act(x @ w.T + b)
        out = (x @ self.weights[-1].T + self.biases[-1]).numpy()
        return out[:, : self.act_dim], out[:, self.act_dim :]

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        mean, log_std = self._forward(np.atleast_2d(np.asarray(obs, dtype=np.float64)))
        if not self.deterministic:
            mean = mean + np.exp(log_std) * self._rng.standard_normal(mean.shape)
        return np.clip(mean, -1.0, 1.0).astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.act_batch(np.asarray(obs)[None])[0]


def make_ppo(
    weights: str | Path | None = None, deterministic: bool = True, seed: int | None = None
) -> PPOExpert:
    """Load the committed LunarLander PPO expert (or ``weights``, a ``.pt`` from train_ppo)."""
    path = Path(weights) if weights is not None else WEIGHTS
    if not path.exists():
        raise FileNotFoundError(
            f"PPO weights not found at {path}; train them with `make expert`"
        )
    state = torch.load(path, map_location="cpu", weights_only=True)
    meta_path = path.with_suffix(".json")
    activation, obs_clip = "tanh", 10.0
    if meta_path.exists():
        arch = json.loads(meta_path.read_text()).get("architecture", {})
        activation = arch.get("activation", activation)
        obs_clip = arch.get("obs_clip", obs_clip)
    return PPOExpert(state, deterministic, activation, obs_clip, seed)
