"""Several skip envs stepped in lockstep, their expert asks batched: :class:`Lockstep`.

Each env takes one skip decision (:meth:`~tte.algorithms.skip_env.SkipMDPWrapper.stepping`,
a generator that yields every observation its expert is asked at).  The decisions advance
in rounds: in each round every env whose next action is the expert's asks it, and the asks
are grouped by expert *object* (envs that hold one shared expert, e.g. one service client,
form one group; an env with its own expert is a group of one).  A group is one call,
``act_batch(obs [n, obs_dim]) -> [n, act_dim]`` (``act`` for one row, the call an env alone
makes), under the time budget of the guard of the group's first env; then every row is
settled by the guard of the env that asked it, as if that env had asked alone: a NaN or
misshapen row, or a failed or late call, is a fallback of that env (its skip ends there),
counted in that env's stats, and the other rows stand.

So an env whose expert is its own takes exactly the steps it takes alone (tested), and a
shared expert answers one call per round, not one per env.  An env that raises (its env,
its expert's build, too many expert failures) ends only its own decision: its outcome is
the exception.

Which envs share an expert (:func:`pack_experts`, the trial's ``share_expert``): an expert
given as an object is that one object in every member (as it always was); a factory builds
one expert per member, unless it is ``shareable`` (``share_expert="auto"``, the default) or
``share_expert="always"``.  ``shareable`` is declared by an expert (or its factory) whose
answers do not depend on who asked before: a stateless controller, or the expert service's
client (every member's client talks to the same service actor anyway: one client makes
one round trip per round instead of one per member).  The MPC is not: its warm starts are
its own state (the nearest stored plan whose prediction matches the observation within
``warm_tol``), and its real-time iteration takes one SQP step from the plan it starts
from, so the plan it starts from moves its answer by more than solver tolerance (a cold
start against the own warm start: up to 7.5e-4, ``make bench-expert-batch``).  Shared, a
row can start from another member's plan when their states come that close, and a new
episode from a stored plan where a single-seed trial's reset gives a cold start.
``always`` shares it anyway (one ``act_batch`` per round; not guaranteed equal to K
single-seed trials).

Pure: no Ray, no torch.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tte.algorithms.defaults import SHARE_EXPERT
from tte.algorithms.skip_env import SkipMDPWrapper

#: One env's decision: ``(obs, reward, terminated, truncated, info)`` as ``step`` returns
#: it, or the exception the env raised.
Outcome = tuple[Any, float, bool, bool, dict] | BaseException


def pack_experts(expert: Any, members: int, policy: str = "auto") -> list[Any]:
    """What each of ``members`` envs gets as its ``expert`` (an object or a factory):
    ``expert`` for all (an object: already one; a factory: one per env), or one expert
    built here by the factory for all (``policy`` ``always``, or ``auto`` and shareable)."""
    if policy not in SHARE_EXPERT:
        raise ValueError(f"share_expert must be one of {', '.join(SHARE_EXPERT)}, got {policy!r}")
    if expert is None or hasattr(expert, "act") or policy == "never":
        return [expert] * members
    if policy == "always" or bool(getattr(expert, "shareable", False)):
        return [expert()] * members
    return [expert] * members


def group_by_expert(askers: Sequence[int], experts: Mapping[int, Any]) -> list[list[int]]:
    """``askers`` grouped by the identity of their expert, in order of first appearance."""
    groups: dict[int, list[int]] = {}
    for k in askers:
        groups.setdefault(id(experts[k]), []).append(k)
    return list(groups.values())


def split_rows(answers: Any, n: int) -> list[Any]:
    """The ``n`` rows of a batch's answer; an answer that has not ``n`` rows is every row's
    answer (each env's check then finds it invalid)."""
    try:
        rows = list(answers)
    except TypeError:
        rows = []
    return rows if len(rows) == n else [answers] * n


class Lockstep:
    """Steps ``envs`` (skip envs) in lockstep; :meth:`step` takes one decision of some.

    ``expert_calls`` and ``expert_rows`` count the calls made and the rows they answered.
    An expert object held by several envs is no longer reset at each one's episode start
    (``reset_expert``): a reset would clear the state it keeps for the others too (the
    MPC's warm starts), where each env's own expert keeps them.
    """

    def __init__(self, envs: Sequence[SkipMDPWrapper]) -> None:
        self.envs = list(envs)
        self.expert_calls = 0
        self.expert_rows = 0
        held = [id(e) for env in self.envs if (e := env.built_expert) is not None]
        for env in self.envs:
            if env.built_expert is not None and held.count(id(env.built_expert)) > 1:
                env.reset_expert = False

    def _lead(self, expert: Any) -> SkipMDPWrapper:
        """The first env holding ``expert``: its guard makes the group's calls (one thread
        per expert object, as each env alone has)."""
        return next(env for env in self.envs if env.built_expert is expert)

    def step(self, actions: Mapping[int, Any]) -> dict[int, Outcome]:
        """One decision of env ``k`` for every ``k, (a, j - 1)`` in ``actions``; the
        outcome of each, by ``k``."""
        out: dict[int, Outcome] = {}
        gens = {k: self.envs[k].stepping(a) for k, a in actions.items()}
        asks: dict[int, np.ndarray] = {}

        def advance(k: int, answer: Any, first: bool = False) -> None:
            try:
                asks[k] = next(gens[k]) if first else gens[k].send(answer)
            except StopIteration as done:
                out[k] = done.value
            except Exception as exc:  # noqa: BLE001 - this env's fault: its outcome
                out[k] = exc

        for k in gens:
            advance(k, None, first=True)
        while asks:
            answers = self._answer(asks, out)
            asks.clear()
            for k, answer in answers.items():
                if k in out:
                    gens[k].close()
                else:
                    advance(k, answer)
        return out

    def _answer(self, asks: dict[int, np.ndarray], out: dict[int, Outcome]) -> dict[int, Any]:
        """Each asking env's answer (in [-1, 1], or None: a fallback); an env whose expert
        cannot be built or whose guard stops the trial gets its exception in ``out``."""
        experts: dict[int, Any] = {}
        answers: dict[int, Any] = {}
        for k in asks:
            try:
                experts[k] = self.envs[k].expert
            except Exception as exc:  # noqa: BLE001 - the expert's build: this env's fault
                out[k] = exc
                answers[k] = None
        for group in group_by_expert([k for k in asks if k in experts], experts):
            obs = np.stack([asks[k] for k in group])
            lead = self._lead(experts[group[0]]).guarded_expert
            raw, exc, timed_out, dt = lead.call_batch(obs)
            self.expert_calls += 1
            self.expert_rows += len(group)
            rows = split_rows(raw, len(group)) if exc is None and not timed_out else [None] * len(group)
            for k, row in zip(group, rows, strict=True):
                try:
                    answers[k] = self.envs[k].settle_expert(row, exc, timed_out, dt)
                except Exception as e:  # noqa: BLE001 - e.g. too many failures: this env ends
                    out[k] = e
                    answers[k] = None
        return answers
