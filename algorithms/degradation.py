"""One trial's degraded expert: which degradation, how strong, and the one function that
applies it (:func:`degrade`).

The degradation sweep (``sweeps/degrade.yaml``) asks how bad an expert may be before it
stops helping.  A cell of its ``degrade:`` axis is a :class:`Degradation`:

- ``none``: the clean expert (σ = 0).
- ``bias``: the expert's actions become ``clip(a* + b, low, high)``, ``b ~ U(-σ, σ)^d``
  drawn from the trial's seed and held fixed (:class:`~tte.experts.degrade.BiasedExpert`).
- ``obs_noise``: the training env returns ``o + σ · std_o ⊙ N(0, I)``, so the agent and the
  expert (which acts on what the env returns) both see it
  (:class:`~tte.experts.degrade.NoisyObservation`); ``std_o`` is measured by a warm-up pass
  of the clean expert on the clean env (:func:`~tte.experts.degrade.observation_std`).
- ``mismatch``: the MPC's model pole half-length is σ metres instead of the env's 0.5; it is
  an expert of its own (:data:`MISMATCH_EXPERTS`), chosen when the sweep's grid is expanded,
  so :func:`degrade` leaves the expert as it is.

The degradation touches the training env only: the evaluation env is built from the clean
settings, and a method that needs the expert at deployment (residual RL) is evaluated with
the clean expert (:func:`clean_expert`: for a ``mismatch`` cell, the MPC of the env's own
model).

Pure: importing it needs neither Ray nor torch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

#: The kinds of degradation, in the order the report lists its axes.
KINDS = ("none", "bias", "obs_noise", "mismatch")

#: Model mismatch: the MPC whose model pole half-length is σ metres (the env's is 0.5).
MISMATCH_EXPERTS: dict[float, str] = {0.5: "mpc", 0.3: "mpc_mismatched",
                                      0.15: "mpc_mismatched_strong"}

#: The level at which each kind leaves the expert clean (a cell there is the clean cell).
CLEAN_LEVEL: dict[str, float] = {"none": 0.0, "bias": 0.0, "obs_noise": 0.0, "mismatch": 0.5}

#: Real env steps of the clean expert's warm-up pass that measures ``std_o``.
WARMUP_STEPS = 2000


@dataclass(frozen=True)
class Degradation:
    """A degradation of the expert during training: ``kind`` (one of :data:`KINDS`) at level
    ``sigma``; ``seed`` draws the bias and the observation noise (the trial's seed)."""

    kind: str = "none"
    sigma: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        check(self.kind, self.sigma)

    @property
    def label(self) -> str:
        """``bias0.25``: the part of a trial's name that names it ("" for ``none``)."""
        return "" if self.kind == "none" else f"{self.kind}{self.sigma:g}"


def check(kind: Any, sigma: Any) -> None:
    """``ValueError`` (one line) unless ``kind`` is known and ``sigma`` a number ≥ 0 that suits
    it (``none``: 0; ``mismatch``: a pole length of :data:`MISMATCH_EXPERTS`)."""
    if kind not in KINDS:
        raise ValueError(f"unknown degradation kind {kind!r}; known: {', '.join(KINDS)}")
    if isinstance(sigma, bool) or not isinstance(sigma, int | float) \
            or not math.isfinite(sigma) or sigma < 0:
        raise ValueError(f"degradation {kind!r}: sigma must be a number >= 0, got {sigma!r}")
    if kind == "none" and sigma != 0:
        raise ValueError(f"degradation 'none' takes sigma 0, got {sigma!r}")
    if kind == "mismatch" and float(sigma) not in MISMATCH_EXPERTS:
        raise ValueError(f"degradation 'mismatch': sigma is the MPC's model pole half-length, "
                         f"one of {', '.join(f'{s:g}' for s in MISMATCH_EXPERTS)}; got {sigma!r}")


def mismatch_expert(sigma: float) -> str:
    """The registered MPC whose model pole half-length is ``sigma`` metres."""
    check("mismatch", sigma)
    return MISMATCH_EXPERTS[float(sigma)]


def resolve(expert: Any) -> Any:
    """The expert object: ``expert`` itself if it has ``act``, a registered name's expert, else
    its zero-arg factory's."""
    if expert is None or hasattr(expert, "act"):
        return expert
    if isinstance(expert, str):
        import tte.experts

        return tte.experts.make(expert)
    return expert()


def clean_expert(expert: Any, degradation: Degradation | None) -> Any:
    """The clean expert of a trial that trains with ``expert`` under ``degradation``: the one a
    method that needs the expert at deployment is evaluated with.  A ``mismatch`` cell trains
    with a mismatched MPC and deploys the MPC of the env's own model (its registered name);
    any other trial's ``expert`` is clean already (bias and noise live in the training env)."""
    if degradation is not None and degradation.kind == "mismatch":
        return MISMATCH_EXPERTS[0.5]
    return expert


def degrade(expert: Any, env: gym.Env, degradation: Degradation | None) -> tuple[Any, gym.Env]:
    """``(expert, env)`` of one trial's training, degraded by ``degradation``.

    ``expert``: an object with ``act`` or a zero-arg factory, acting in ``env``'s own action
    space; ``env``: the clean base env.  ``none``, ``mismatch`` and None return both as given.
    """
    from tte.experts.degrade import BiasedExpert, NoisyObservation, observation_std

    if degradation is None or degradation.kind in ("none", "mismatch") or expert is None:
        return expert, env
    d = degradation
    if d.kind == "bias":
        box = env.action_space
        return (BiasedExpert(resolve(expert), d.sigma, act_dim=box.shape[0], seed=d.seed,
                             low=float(box.low.min()), high=float(box.high.max())), env)
    clean = resolve(expert)  # obs_noise: std_o from the clean expert on the clean env
    std = observation_std(env, clean, steps=WARMUP_STEPS, seed=d.seed)
    if hasattr(clean, "reset"):
        clean.reset()
    return clean, NoisyObservation(env, d.sigma, std, seed=d.seed)
