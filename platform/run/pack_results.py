"""A seed pack's result as the trainables report it to Tune (docs/interfaces.md).

A pack trial (``config["tte"]["members"]``, :mod:`tte.platform.run.grid`) reports
``result["tte_pack"]``: one dict per member, in member-seed order, each ``{"seed",
"status": "running" | "failed", "error": one line | None, **<the dict a single-seed trial
reports as result["tte"]>}``.  A failed member keeps its last values; the pack goes on
while one member runs.  ``result["tte"]`` holds one member's dict: the running member
that has run the fewest real env steps, so that Tune's stop on ``tte/real_env_steps`` and
its progress table follow the slowest running member.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from tte.platform.track.store import MEMBER_RUNNING as RUNNING
from tte.platform.track.store import MEMBERS_KEY, PACK_KEY


def member_seeds(trial_config: Mapping[str, Any]) -> list[int] | None:
    """The seeds of a pack trial's ``config["tte"]`` members; None for a single-seed trial."""
    members = trial_config.get(MEMBERS_KEY)
    return [int(m["seed"]) for m in members] if members else None


def running(members: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The members' dicts whose status is running."""
    return [m for m in members if m.get("status", RUNNING) == RUNNING]


def lead(members: Sequence[Mapping[str, Any]]) -> Mapping[str, Any]:
    """The member whose dict goes in ``result["tte"]``: the running one with the fewest real
    env steps (the first member if none runs)."""
    alive = running(members)
    if not alive:
        return members[0]
    return min(alive, key=lambda m: m.get("real_env_steps", 0))


def pack_result(members: Sequence[Mapping[str, Any]], attempt: Mapping[str, Any],
                total_steps: int) -> dict[str, Any]:
    """``{"tte": ..., "tte_pack": [...], "done": ...}`` for Tune from the members' dicts:
    each gets the trial's ``attempt`` keys (see :func:`tte.platform.track.read.metric_curve`);
    done once every running member has run ``total_steps``."""
    pack = [{**m, **attempt} for m in members]
    alive = running(pack)
    done = bool(alive) and all(m["real_env_steps"] >= total_steps for m in alive)
    return {"tte": dict(lead(pack)), PACK_KEY: pack, "done": done}


def all_failed_message(members: Sequence[Mapping[str, Any]]) -> str:
    """One line: every member of the pack failed, each with its error."""
    errors = "; ".join(f"s{m.get('seed')}: {m.get('error')}" for m in members)
    return f"every member of the pack failed ({errors})"
