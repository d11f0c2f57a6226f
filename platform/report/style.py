"""How the figures look: a method's colour everywhere (the method table's), the line style
of its variants, readable y-limits, and the names a reader sees for envs, experts and
budgets (not the sweeps' internal names).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tte.algorithms import methods

#: expert name -> what a reader calls it
EXPERT_TITLES = {
    "mpc": "nominal MPC",
    "mpc_mismatched": "mismatched MPC (model pole 0.3 m)",
    "mpc_mismatched_strong": "strongly mismatched MPC (model pole 0.15 m)",
    "ppo": "PPO expert (trained without wind)",
    "half": "half expert (random where x < 0)",
    "heuristic": "gymnasium heuristic",
}
_LINESTYLES = ("-", "--", "-.", (0, (5, 1, 1, 1, 1, 1)))  # never ":", the experts' style
FALLBACK_COLOR = "0.35"
#: a β schedule other than its method's own: one colour per schedule in every figure
SCHEDULE_COLORS = {"linear": "tab:cyan", "exponential": "tab:olive", "sinusoidal": "tab:pink",
                   "constant": "tab:brown", "paper": "tab:gray"}


def steps_label(steps: float) -> str:
    """A step count as a short tick label: 0, 500, 25k, 1.5M (tick labels that do not collide)."""
    if abs(steps) >= 1e6:
        return f"{steps / 1e6:g}M"
    if abs(steps) >= 1e3:
        return f"{steps / 1e3:g}k"
    return f"{steps:g}"


def env_title(env: str) -> str:
    """``lunarlander-wind`` -> ``LunarLander, wind 15 / turbulence 1.5``."""
    if env.startswith("cartpole"):
        return "CartPole, moving constraints"
    if env.startswith("lunarlander-"):
        from tte.envs.lunar_lander import WIND_PRESETS

        wind, turbulence = WIND_PRESETS.get(env.split("-", 1)[1], (None, None))
        if wind == 0:
            return "LunarLander, no wind"
        if wind is not None:
            return f"LunarLander, wind {wind:g} / turbulence {turbulence:g}"
    return env


#: The flag of a method whose evaluated policy calls the expert (``needs_expert_at_deployment``):
#: its returns are not the agent's alone, so no table or legend shows it unflagged.
DEPLOYMENT_FLAG = "uses expert at deployment"


def deployment_note(method: str) -> str:
    """`` (uses expert at deployment)`` for a method that needs the expert at deployment,
    else ``""`` (appended to its label in tables and legends)."""
    row = methods.METHODS.get(method)
    return f" ({DEPLOYMENT_FLAG})" if row is not None and row.needs_expert_at_deployment else ""


def expert_title(expert: str) -> str:
    return EXPERT_TITLES.get(expert, expert)


def budget_text(seeds: int, steps: float, paper_seeds: int | None = None,
                paper_steps: float | None = None, source: str = "paper",
                fewest: int | None = None) -> str:
    """``3 seeds × 300k steps (paper: 10 × 1M)``; ``5–7 seeds × ...`` where the lines hold
    from ``fewest`` to ``seeds`` seeds; the full protocol's part only where it differs,
    named by ``source`` (``"protocol"`` for a sweep that is not in the paper)."""
    fewest = seeds if fewest is None else fewest
    count = f"{fewest}–{seeds}" if fewest != seeds else f"{seeds}"
    text = f"{count} seed{'s' if seeds != 1 else ''} × {steps_label(steps)} steps"
    if paper_seeds and paper_steps and (paper_seeds, paper_steps) != (fewest, steps):
        text += f" ({source}: {paper_seeds} × {steps_label(paper_steps)})"
    return text


def _shade(color: str, amount: float) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    rgb = np.asarray(to_rgb(color))
    target = np.ones(3) if amount > 0 else np.zeros(3)
    return tuple(float(c) for c in rgb + (target - rgb) * abs(amount))


@dataclass(frozen=True)
class LineStyle:
    color: tuple[float, float, float]
    linestyle: str


@dataclass(frozen=True)
class LineKey:
    """What a line's style is read from: its method, the β schedule it ran, the rank of its
    expert among the method's experts in the figure, whether it ran the earlier learner
    beside lines of the current one, and whether it ablates a learner choice (an actor that
    learned from another critic than the method's own, ``actor_critic``; chunks of more than
    one skip decision beside a line of one, ``sample_chunk``)."""

    label: str
    method: str
    schedule: str = "none"
    expert_rank: int = 0
    earlier: bool = False
    ablated: bool = False


def line_styles(lines: Sequence[LineKey]) -> dict[str, LineStyle]:
    """A style per label, the same for the same line in every figure: the method's colour
    (``methods.METHODS[..].color``), or a β schedule's other than the method's own
    (:data:`SCHEDULE_COLORS`); solid for the method's first expert, dashed, dash-dotted, ...
    for the next; lighter for the earlier learner's trials beside the current learner's,
    darker for a line that ablates a learner choice (:attr:`LineKey.ablated`)."""
    out: dict[str, LineStyle] = {}
    for key in lines:
        row = methods.METHODS.get(key.method)
        base = row.color if row is not None else FALLBACK_COLOR
        if row is not None and row.uses_expert and key.schedule not in (row.beta_schedule, "none") \
                and key.schedule in SCHEDULE_COLORS:
            base = SCHEDULE_COLORS[key.schedule]
        shade = 0.45 if key.earlier else -0.45 if key.ablated else 0.0
        out[key.label] = LineStyle(_shade(base, shade),
                                   _LINESTYLES[key.expert_rank % len(_LINESTYLES)])
    return out


@dataclass(frozen=True)
class Limits:
    lo: float
    hi: float
    clipped_below: float | None  # the lowest value left out of the frame, if any


def view_limits(medians: Sequence[np.ndarray], lows: Sequence[np.ndarray],
                highs: Sequence[np.ndarray], references: Sequence[float] = (),
                keep: float = 0.75) -> Limits:
    """y-limits that keep the claim's range readable: everything, unless a few low
    transients (a −500 crash early in training) take more than ``1 - keep`` of the axis;
    then the frame starts a little below the 10th percentile of the median curves and the
    transient is clipped (``clipped_below``: its lowest value, for a note in the figure)."""
    def finite(arrays: Sequence[np.ndarray]) -> np.ndarray:
        flat = [np.asarray(a, dtype=np.float64).ravel() for a in arrays] or [np.zeros(0)]
        v = np.concatenate(flat)
        return v[np.isfinite(v)]

    med, low = finite(medians), finite(lows)
    top_values = np.concatenate([finite(highs), med, np.asarray(references, dtype=np.float64)])
    if len(top_values) == 0:
        return Limits(0.0, 1.0, None)
    top = float(top_values.max())
    bottom = float(min(low.min() if len(low) else top, med.min() if len(med) else top))
    span = max(top - bottom, 1e-9)
    robust = float(np.percentile(med, 10)) if len(med) else bottom
    robust -= 0.1 * max(top - robust, 1e-9)
    pad = 0.04 * span
    if len(med) and (robust - bottom) > (1 - keep) * span:
        return Limits(robust, top + 0.04 * (top - robust), bottom)
    return Limits(bottom - pad, top + pad, None)
