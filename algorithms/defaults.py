"""Table 2 of the paper (and the evaluation cadence) as one dataclass: the only place the
learner's default hyper-parameters are written down.

``TABLE2`` is the instance everything imports (``build_config``, the sweep spec, the
benchmarks).  Pure Python: importing it needs neither Ray nor torch.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Defaults:
    """The learner's defaults; units are real env steps unless a field says otherwise."""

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
    eval_interval: int = 5000
    """Real env steps between evaluations of the policy alone."""
    eval_episodes: int = 5
    """Episodes per evaluation."""
    steps_per_iteration: int = 1000
    """Real env steps per ``algo.train()`` call (one Tune iteration)."""


TABLE2 = Defaults()


def docs() -> dict[str, str]:
    """field -> its one-line docstring (for ``--help`` texts and tests)."""
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(Defaults))
    body = tree.body[0].body  # type: ignore[attr-defined]
    out: dict[str, str] = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) \
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
            out[node.target.id] = nxt.value.value  # type: ignore[union-attr]
    return out
