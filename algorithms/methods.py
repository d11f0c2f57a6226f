"""THE method table: every method of ``tte`` in one row, and nothing about methods elsewhere.

A row says how the method uses the skip MDP and the expert, which β schedule gates the
expert, which target trains the skip critic, and how plots and tables show it.  The sweep
grid, the learner, the CLI and the reports all read this table; adding a method means one
row here plus its env mode (``skip_env.py``) or loss (``losses.py``).

Pure Python: importing it needs neither Ray nor torch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: How a method uses the skip MDP (``skip_env.SkipMDPWrapper``):
#: ``expert`` runs ``a`` then ``j - 1`` expert actions (eq. 1-2), ``repeat`` repeats ``a``
#: ``j`` times (TempoRL), ``none`` is plain TD3 (``j = 1``), ``mix`` executes the
#: expert's action with probability β and records it as a label (DAgger).  With ``j = 1``
#: too: ``jump_start`` lets the expert act for the first ``h`` steps of every episode, then
#: the agent (JSRL); ``propose`` executes whichever of the agent's and the expert's action
#: the target critic values more (IBRL); ``add_to_expert`` executes
#: ``clip(expert(s) + scale · a, -1, 1)`` (residual RL).
MODES = ("expert", "repeat", "none", "mix", "jump_start", "propose", "add_to_expert")

#: How a ``jump_start`` method picks the expert's horizon ``h`` (``Method.jump_start``):
#: ``curriculum`` steps it down through ``linspace(H0, 0, n)`` as the combined policy keeps
#: its return (:class:`tte.algorithms.jsrl.JumpStartCurriculum`); ``random`` draws
#: ``h ~ U{0, ..., H0 - 1}`` every episode.
JUMP_STARTS = ("curriculum", "random")


@dataclass(frozen=True)
class Method:
    """One row of the method table."""

    name: str
    """Key in sweeps, CLI flags, trial names and MLflow params (``ours``)."""
    label: str
    """Name in figures and tables (``Ours``)."""
    color: str
    """Matplotlib colour of its curves."""
    mode: str
    """Skip-env mode, one of :data:`MODES`."""
    beta_schedule: str = "constant"
    """Default β schedule (``schedules.SCHEDULES``); β gates the expert per decision."""
    beta_kwargs: dict[str, Any] = field(default_factory=dict)
    """Parameters of that schedule."""
    skip_target: str = "eq4"
    """Skip-critic target: ``eq4`` (the paper) or ``critic`` (TempoRL's bootstrap)."""
    actor_critic: str = "separate"
    """The critic the actor maximises: ``skip`` (one twin skip critic Q̄, Lemma 1, the paper)
    or ``separate`` (a TD3 critic on 1-step data, TempoRL's layout)."""
    imitation: bool = False
    """The actor regresses on expert labels (DAgger) instead of maximising Q."""
    beta_axis: bool = False
    """A sweep's β-schedule axis applies to it (the methods the paper compares β on)."""
    needs_expert_at_deployment: bool = False
    """Its evaluation needs the expert (it never acts alone): evaluated with the expert and
    flagged in every table ("uses expert at deployment")."""
    jump_start: str | None = None
    """``jump_start`` mode only: how the expert's horizon ``h`` is chosen, one of
    :data:`JUMP_STARTS`."""
    expert_target: bool = False
    """The 1-step critic's target takes the max over ``{π~(s') + ε, expert(s')}`` of the
    pessimistic target twins (IBRL), with ``expert(s')`` recorded at collection."""
    packable: bool = True
    """Its seeds can train together in a seed pack (``tte.algorithms.rllib.pack``: every mode
    of the table can); a row with False trains one seed per trial, whatever the sweep's
    ``seeds_per_trial`` (e.g. a method whose loop a pack does not run)."""
    paper_claim: str | None = None
    """What its own paper reports against reinforcement learning from scratch
    (:data:`FROM_SCRATCH`): ``docs/benchmark.md`` sets it against the degradation sweep's
    clean cell."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"method {self.name!r}: unknown mode {self.mode!r}")
        if self.skip_target not in SKIP_TARGETS:
            raise ValueError(f"method {self.name!r}: unknown skip target {self.skip_target!r}")
        if self.actor_critic not in ACTOR_CRITICS:
            raise ValueError(f"method {self.name!r}: unknown actor critic {self.actor_critic!r}")
        if (self.mode == "jump_start") != (self.jump_start is not None) \
                or (self.jump_start is not None and self.jump_start not in JUMP_STARTS):
            raise ValueError(f"method {self.name!r}: mode 'jump_start' needs jump_start in "
                             f"{', '.join(JUMP_STARTS)} (and only it), got {self.jump_start!r}")
        if self.expert_target and self.mode != "propose":
            raise ValueError(f"method {self.name!r}: expert_target needs mode 'propose' "
                             "(where expert(s') is recorded)")

    @property
    def uses_expert(self) -> bool:
        """It queries the expert during training (a sweep pairs it with each expert)."""
        return self.mode in ("expert", "mix", "jump_start", "propose", "add_to_expert")

    @property
    def records_expert_actions(self) -> bool:
        """Every transition carries ``expert(s)`` and ``expert(s')`` into the buffer (the
        losses of IBRL's target and of the residual actor and critic need them)."""
        return self.mode in ("propose", "add_to_expert")

    @property
    def residual(self) -> bool:
        """The agent's action is a correction added to the expert's (residual RL)."""
        return self.mode == "add_to_expert"

    @property
    def uses_skips(self) -> bool:
        """It chooses skip lengths ``j > 1`` (J applies; a skip critic is learned)."""
        return self.mode in ("expert", "repeat")


#: Targets of the skip critic Q̄ (``skip_math.skip_target_eq4`` / ``skip_target_critic``).
SKIP_TARGETS = ("eq4", "critic")
#: Which critic trains the actor (see ``Method.actor_critic``).
ACTOR_CRITICS = ("skip", "separate")

_ROWS = (
    Method("ours", "Ours", "tab:blue", "expert", beta_schedule="paper", actor_critic="skip",
           beta_axis=True),
    Method("ours_o", "Ours_O", "tab:orange", "expert", beta_schedule="constant",
           beta_kwargs={"value": 1.0}, actor_critic="skip", beta_axis=True),
    Method("dagger", "DAgger", "tab:purple", "mix", beta_schedule="paper",
           beta_kwargs={"floor": 0.0}, imitation=True),
    Method("temporl", "TempoRL", "tab:green", "repeat", skip_target="critic"),
    Method("td3", "TD3", "tab:red", "none"),
    Method("jsrl", "JSRL", "tab:brown", "jump_start", jump_start="curriculum",
           paper_claim="Uchendu et al. (2022) report Jump-Start RL above the same learner from scratch"),
    Method("jsrl_random", "JSRL_random", "tab:pink", "jump_start", jump_start="random"),
    Method("ibrl", "IBRL", "tab:olive", "propose", expert_target=True,
           paper_claim="Hu et al. (2023) report IBRL above RL from scratch"),
    Method("residual", "Residual", "tab:cyan", "add_to_expert", needs_expert_at_deployment=True,
           paper_claim="Silver et al. (2018) report residual RL above RL from scratch"),
)

#: name -> row, in the order figures and tables list the methods.
METHODS: dict[str, Method] = {m.name: m for m in _ROWS}


class UnknownMethod(ValueError):
    """A method name the table does not have; ``str(err)`` is one line for the user."""


def get(name: str) -> Method:
    """The row of method ``name``; :class:`UnknownMethod` (one line) if there is none."""
    try:
        return METHODS[name]
    except KeyError:
        raise UnknownMethod(f"unknown method {name!r}; known: {', '.join(METHODS)}") from None


def names() -> tuple[str, ...]:
    """Every method, in table order."""
    return tuple(METHODS)


def expert_methods() -> frozenset[str]:
    """Methods that query the expert during training."""
    return frozenset(n for n, m in METHODS.items() if m.uses_expert)


def beta_axis_methods() -> frozenset[str]:
    """Methods a sweep's β-schedule axis applies to."""
    return frozenset(n for n, m in METHODS.items() if m.beta_axis)


def labels() -> dict[str, str]:
    """method -> its label in figures and tables."""
    return {n: m.label for n, m in METHODS.items()}


#: The baselines of the summary table's speed-up columns, in column order.
SPEEDUP_BASELINES = ("td3", "temporl")

#: The method the paper proposes: the degradation report's probability of improvement
#: compares it with each other method.
PROPOSED = "ours"
#: the backbone learner without an expert: the baselines' papers' "RL from scratch"
FROM_SCRATCH = "td3"

#: The methods a custom sweep (``tte.sweeps.run_custom``) compares unless told otherwise.
CUSTOM_DEFAULT = ("ours", "td3")


def order(name: str) -> int:
    """Sort key of a method in figures and tables (unknown names last)."""
    return list(METHODS).index(name) if name in METHODS else len(METHODS)
