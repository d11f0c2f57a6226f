"""Table 2 of the paper, and the learner's other settings, as one dataclass: the only place
the learner's defaults are written down (CleanRL's ``Args`` is the model).

``TABLE2`` is the instance everything imports: ``build_config``, the sweep spec, the CLI's
``--override`` and the benchmarks.  :func:`check_overrides` validates a mapping of settings
before anything starts.  Pure Python: importing it needs neither Ray nor torch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from tte.algorithms.methods import ACTOR_CRITICS, SKIP_TARGETS

#: How a pack's members get their expert (``share_expert``; :mod:`tte.algorithms.lockstep`).
SHARE_EXPERT = ("auto", "always", "never")


@dataclass(frozen=True)
class Hyperparameters:
    """The learner's settings; units are real env steps unless a field says otherwise."""

    hidden: tuple[int, ...] = (400, 300)
    """Hidden widths of every MLP (actor, twin critic, skip critic), ReLU."""
    gamma: float = 0.99
    """Discount factor γ per real env step."""
    tau: float = 0.005
    """Polyak rate of the target networks."""
    actor_lr: float = 3e-4
    """Adam learning rate of the actor π."""
    critic_lr: float = 3e-4
    """Adam learning rate of the critics (twin Q and skip critic Q̄)."""
    adam_betas: tuple[float, float] = (0.9, 0.999)
    """Adam's (β1, β2)."""
    batch_size: int = 256
    """Minibatch rows per gradient update."""
    exploration_noise: float = 0.1
    """σ of the Gaussian noise on the actor's action, in units of the [-1, 1] action box."""
    skip_epsilon: float = 0.1
    """ε of the ε-greedy choice of the skip length (the paper leaves it open)."""
    target_noise: float = 0.2
    """σ of TD3's target-policy smoothing noise."""
    noise_clip: float = 0.5
    """Clip of that noise."""
    policy_delay: int = 2
    """Critic updates per actor (and target) update."""
    learning_starts: int = 1000
    """Real env steps of uniform random actions before the first update."""
    buffer_capacity: int = 1_000_000
    """Rows per replay ring (1-step and skip)."""
    updates_per_step: float = 1.0
    """Gradient updates per real env step."""
    skip_target: str | None = None
    """Skip-critic target, ``eq4`` or ``critic``; None: the method's (``methods.py``)."""
    actor_critic: str | None = None
    """The critic the actor maximises, ``skip`` or ``separate``; None: the method's."""
    actor_preact_penalty: float = 0.0
    """λ of ``λ E[‖u‖²]`` on the actor's outputs before tanh (``losses.preact_penalty``);
    0: none, as in TD3 and the paper."""
    terminal_subskips: bool = True
    """A skip ended by termination also teaches the longer skips it cut short."""
    eval_interval: int = 5000
    """Real env steps between evaluations of the policy alone."""
    eval_episodes: int = 5
    """Episodes per evaluation."""
    steps_per_iteration: int = 1000
    """Real env steps per ``algo.train()`` call (one Tune iteration)."""
    sample_chunk: int = 8
    """Skip decisions sampled per round of updates (amortises RLlib's per-call overhead)."""
    torch_num_threads: int = 1
    """Torch intra-op threads per trial (one CPU per trial)."""
    fused_adam: bool = True
    """One fused kernel per optimizer step (the same maths as Adam)."""
    bf16_autocast: bool = False
    """bf16 hidden layers in the losses (CPUs with AMX); off: fp32, as the paper."""
    compile_losses: bool = False
    """``torch.compile`` the losses (30-60 s at start)."""
    expert_timeout_s: float | None = None
    """Time budget of one expert call, s (past it: j = 1); None: the expert's own, else 1."""
    expert_failure_fraction: float = 0.05
    """Share of the last 1000 expert calls that may fail before the trial stops; 1: never."""
    drop_nonfinite_episodes: bool = False
    """A non-finite observation or reward ends its episode (counted), not the trial."""
    residual_scale: float = 0.3
    """Residual RL: executed action ``clip(expert(s) + residual_scale · π(s), -1, 1)``."""
    share_expert: str = "auto"
    """Pack members share one expert: ``auto`` (if it is ``shareable``), ``always``, ``never``."""
    jsrl_stages: int = 10
    """JSRL: stages ``n`` of the curriculum ``h ∈ linspace(H0, 0, n)`` (real env steps)."""
    jsrl_window: int = 5
    """JSRL: evaluations of the combined policy averaged for the advancement rule."""
    jsrl_eval_interval: int = 1000
    """JSRL: real env steps between evaluations of the combined policy (its own cadence:
    reaching ``h = 0`` takes at least ``(jsrl_stages - 1) · jsrl_window`` of them, 45 000
    real steps at these defaults)."""
    jsrl_eval_episodes: int = 5
    """JSRL: episodes of each evaluation of the combined policy."""
    jsrl_tolerance: float = 0.05
    """JSRL: advance when that mean is within this share of the best mean so far."""
    jsrl_expert_episodes: int = 5
    """JSRL: expert episodes run at start to measure H0, its mean episode length."""

    def validate(self) -> None:
        """Raise ``ValueError`` (one line naming the setting) unless every value is usable."""
        for name in ("batch_size", "policy_delay", "buffer_capacity", "eval_interval",
                     "eval_episodes", "steps_per_iteration", "sample_chunk", "torch_num_threads"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts!r}")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise ValueError(f"hidden must be positive widths, got {self.hidden!r}")
        for name, low, high in (("gamma", 0.0, 1.0), ("tau", 0.0, 1.0)):
            if not low < getattr(self, name) <= high:
                raise ValueError(f"{name} must be in ({low}, {high}], got {getattr(self, name)!r}")
        for name in ("actor_lr", "critic_lr", "updates_per_step"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        for name in ("exploration_noise", "target_noise", "noise_clip", "actor_preact_penalty"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.expert_timeout_s is not None and not (self.expert_timeout_s > 0):
            raise ValueError(f"expert_timeout_s must be positive (s) or null, got "
                             f"{self.expert_timeout_s!r}")
        if not 0.0 <= self.expert_failure_fraction <= 1.0:
            raise ValueError(f"expert_failure_fraction must be in [0, 1], got "
                             f"{self.expert_failure_fraction!r}")
        if not (math.isfinite(self.residual_scale) and self.residual_scale > 0):
            raise ValueError(f"residual_scale must be positive, got {self.residual_scale!r}")
        if self.share_expert not in SHARE_EXPERT:
            raise ValueError(f"share_expert must be one of {', '.join(SHARE_EXPERT)}, got "
                             f"{self.share_expert!r}")
        if self.jsrl_stages < 2:
            raise ValueError(f"jsrl_stages must be >= 2 (from H0 down to 0), got "
                             f"{self.jsrl_stages!r}")
        for name in ("jsrl_window", "jsrl_expert_episodes", "jsrl_eval_interval",
                     "jsrl_eval_episodes"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not 0.0 <= self.jsrl_tolerance < 1.0:
            raise ValueError(f"jsrl_tolerance must be in [0, 1), got {self.jsrl_tolerance!r}")
        if not 0.0 <= self.skip_epsilon <= 1.0:
            raise ValueError(f"skip_epsilon must be in [0, 1], got {self.skip_epsilon!r}")
        if not all(0.0 <= b < 1.0 for b in self.adam_betas):
            raise ValueError(f"adam_betas must be in [0, 1), got {self.adam_betas!r}")
        if self.skip_target is not None and self.skip_target not in SKIP_TARGETS:
            raise ValueError(f"skip_target must be one of {', '.join(SKIP_TARGETS)}, "
                             f"got {self.skip_target!r}")
        if self.actor_critic is not None and self.actor_critic not in ACTOR_CRITICS:
            raise ValueError(f"actor_critic must be one of {', '.join(ACTOR_CRITICS)}, "
                             f"got {self.actor_critic!r}")
        if self.actor_critic == "skip" and self.skip_target == "critic":
            raise ValueError("skip_target 'critic' bootstraps on the 1-step critic, which "
                             "actor_critic 'skip' does not learn")


TABLE2 = Hyperparameters()

#: Settings a sweep's scale sets itself (its evaluation cadence): not learner overrides.
SET_BY_SWEEP = frozenset({"eval_interval", "eval_episodes", "steps_per_iteration"})


def override_keys() -> list[str]:
    """The settings ``--override KEY=VALUE`` and a scale's ``overrides:`` may set."""
    return [f.name for f in fields(Hyperparameters) if f.name not in SET_BY_SWEEP]


def coerce(key: str, value: Any) -> Any:
    """``value`` as the type of setting ``key``'s default (``1e-3`` read as a string by YAML
    is 0.001 for a float); ``TypeError`` / ``ValueError`` if it is not one."""
    if key in _NULLABLE_FLOATS:
        return None if value is None else _like(0.0, value, key)
    return _like(getattr(TABLE2, key), value, key)


def check_overrides(overrides: dict[str, Any]) -> dict[str, Any]:
    """``overrides`` with every value converted to its setting's type; ``ValueError`` (one
    line) for an unknown key or a bad value.  Pure: runs before Ray or RLlib is imported."""
    known = override_keys()
    out: dict[str, Any] = {}
    for key, value in overrides.items():
        if key not in known:
            raise ValueError(f"{key!r} is not a learner setting; known: {', '.join(sorted(known))}")
        try:
            out[key] = coerce(key, value)
        except (TypeError, ValueError):
            default = getattr(TABLE2, key)
            kind = ("a number or null" if key in _NULLABLE_FLOATS else "a string or null"
                    if default is None else type(default).__name__)
            raise ValueError(f"{key}={value!r}: {kind} expected, like the default "
                             f"{default!r}") from None
    replace(TABLE2, **out).validate()
    return out


def docs() -> dict[str, str]:
    """field -> its one-line docstring (for ``--help`` texts and tests)."""
    import ast
    import inspect

    body = ast.parse(inspect.getsource(Hyperparameters)).body[0].body  # type: ignore[attr-defined]
    out: dict[str, str] = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) \
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
            out[node.target.id] = nxt.value.value  # type: ignore[union-attr]
    return out


_NULLABLE_FLOATS = frozenset({"expert_timeout_s"})  # default None, else a float


def _like(default: Any, value: Any, key: str) -> Any:
    if default is None:  # skip_target, actor_critic: a string or None
        if value is not None and not isinstance(value, str):
            raise TypeError(value)
        return value
    if isinstance(default, bool) or isinstance(value, bool):
        if type(value) is not type(default):
            raise TypeError(value)
        return value
    if isinstance(default, int):
        if not isinstance(value, int):
            raise TypeError(value)
        return value
    if isinstance(default, float):
        if isinstance(value, list | tuple | dict) or value is None:
            raise TypeError(value)
        return float(value)
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple) or not value \
                or (key == "adam_betas" and len(value) != len(default)):
            raise TypeError(value)
        return tuple(_like(default[0], v, key) for v in value)
    if not isinstance(value, type(default)):
        raise TypeError(value)
    return value
