"""The members of a seed pack's trial as the MLflow callback tracks them: one run each.

A pack's Tune trial (``config["tte"]["members"]``, see :mod:`tte.platform.run.grid`)
trains several seeds; each member is tracked as the single-seed trial it stands for.
:func:`tracked_trials` gives the callback a :class:`MemberTrial` per member (a single-seed
trial is its own only member): its ``trial_id`` (``<Tune trial id>-s<seed>``, the child
run's ``tte.trial_id`` tag, so a resumed pack finds its members' runs again), its name
(the single-seed trial's, e.g. ``ours-mpc-cartpole-s3``) and a config whose params are
the member's.  :func:`member_result` cuts one member's result out of the pack's: its own
dict as ``result["tte"]`` (so the same metrics, at the same steps, as a single-seed
trial), and its status and error under ``tte_member/`` (never logged as metrics).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from tte.platform.track.store import MEMBER_FAILED, MEMBER_KEYS, MEMBERS_KEY, PACK_KEY

STATUS_KEY, ERROR_KEY = "tte_member/status", "tte_member/error"  # in a flattened result


@dataclass(frozen=True)
class MemberTrial:
    """One member of a pack's Tune trial, as the callback sees a trial."""

    trial_id: str
    name: str
    config: dict[str, Any] = field(hash=False, compare=False)
    seed: int | None = None  # None: a single-seed trial tracked as itself

    def __str__(self) -> str:
        return self.name


def _config(trial: Any) -> Mapping[str, Any]:
    config = getattr(trial, "config", None)
    return (config.get("tte") or {}) if isinstance(config, Mapping) else {}


def is_pack(trial: Any) -> bool:
    """Whether ``trial`` is a seed pack's trial (its config lists members)."""
    return bool(_config(trial).get(MEMBERS_KEY))


def tracked_trials(trial: Any) -> list[Any]:
    """What the callback tracks for ``trial``: a :class:`MemberTrial` per member of a pack,
    or ``[trial]`` itself."""
    tte = _config(trial)
    members = tte.get(MEMBERS_KEY)
    if not members:
        return [trial]
    services = list(tte.get("services") or [])
    return [MemberTrial(trial_id=f"{trial.trial_id}-s{m['seed']}", name=str(m["name"]),
                        config={"tte": {"params": dict(m["params"]), "services": services}},
                        seed=int(m["seed"]))
            for m in members]


def member_result(result: Mapping[str, Any], member: Any) -> Mapping[str, Any] | None:
    """``member``'s result: ``result`` itself for a single-seed trial; for a pack member,
    ``result`` with its own dict as ``"tte"`` (none of the pack's others) and its status
    and error as ``tte_member/...``; None if the pack's result does not list it."""
    if getattr(member, "seed", None) is None:
        return result
    mine = next((m for m in result.get(PACK_KEY) or [] if m.get("seed") == member.seed), None)
    if mine is None:
        return None
    out = {k: v for k, v in result.items() if k not in (PACK_KEY, "tte")}
    out["tte"] = {k: v for k, v in mine.items() if k not in MEMBER_KEYS}
    out["tte_member"] = {"status": mine.get("status"), "error": mine.get("error")}
    return out


def failed(flat: Mapping[str, Any]) -> str | None:
    """A flattened member result's error if it says the member failed (else None)."""
    if flat.get(STATUS_KEY) != MEMBER_FAILED:
        return None
    return str(flat.get(ERROR_KEY) or "member failed")
