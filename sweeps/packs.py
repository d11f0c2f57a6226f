"""Seed packs: the seeds of one configuration trained together in one Tune trial.

With ``seeds_per_trial = K`` (``tte sweep --pack-seeds K``) the grid's trials are packs:
the seeds of one configuration (method, expert, env, β schedule) in the sweep's seed
order, cut into groups of K consecutive seeds (the last group may be smaller).  Each
member of a pack is the grid point a single-seed sweep would run (:class:`TrialPoint`,
its name and its params plus ``seeds_per_trial``): every member is tracked and archived
as that trial, so packed and unpacked seeds read alike.

A method row with :attr:`tte.algorithms.methods.Method.packable` False (none of the table's
rows) keeps one seed per trial, its grid points' ``seeds_per_trial`` at 1.

A member the archive holds as finished (``SweepSpec.skip``) leaves its pack: the pack
runs for its other members only, and a pack with none left is not run.  Packs are cut
before the finished members leave, so the other packs keep their members.

``K = 1`` is a sweep without packs: one trial per grid point, exactly as before.

Light (no Ray, no torch), like :mod:`tte.sweeps.spec`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tte.sweeps.spec import PACK_PARAM, SweepSpec, TrialPoint

__all__ = ["PACK_PARAM", "Pack", "describe", "pack_size", "packs", "seeds_label"]


def pack_size(spec: Any) -> int:
    """``spec``'s seeds per trial (1 for a spec saved before packs existed)."""
    return int(getattr(spec, "seeds_per_trial", 1) or 1)


def seeds_label(seeds: list[int]) -> str:
    """``s3`` for one seed, ``s0-s2`` for consecutive seeds, ``s0+s2+s5`` otherwise."""
    if len(seeds) == 1:
        return f"s{seeds[0]}"
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"s{seeds[0]}-s{seeds[-1]}"
    return "+".join(f"s{s}" for s in seeds)


@dataclass(frozen=True)
class Pack:
    """One Tune trial: ``members`` (grid points of one configuration, in seed order)."""

    members: tuple[TrialPoint, ...]
    packed: bool  # the sweep packs seeds (K > 1): the trial trains ``members`` as a pack

    @property
    def lead(self) -> TrialPoint:
        """The first member: the configuration all members share."""
        return self.members[0]

    @property
    def seeds(self) -> list[int]:
        return [m.seed for m in self.members]

    @property
    def name(self) -> str:
        """The trial's name in Tune: the single-seed name (``ours-mpc-cartpole-s3``) without
        packs, else its seeds' :func:`seeds_label` in place of the seed
        (``ours-mpc-cartpole-s0-s2``)."""
        lead = self.lead
        if not self.packed:
            return lead.name
        return lead.name.removesuffix(f"s{lead.seed}") + seeds_label(self.seeds)


def _configuration(point: TrialPoint) -> str:
    """What the members of a pack share: the name without its seed."""
    return point.name.removesuffix(f"s{point.seed}")


def packs(spec: SweepSpec) -> list[Pack]:
    """The Tune trials of ``spec``: one :class:`Pack` per grid point when ``seeds_per_trial``
    is 1, else the seeds of each configuration cut into packs (see the module docstring);
    in the grid's order (a pack where its first member stands)."""
    k = pack_size(spec)
    if k == 1:
        return [Pack((p,), packed=False) for p in spec.points()]
    by_config: dict[str, list[TrialPoint]] = {}
    singles: list[Pack] = []
    for p in spec.points(include_skipped=True):  # seed order within a configuration
        if p.seeds_per_trial == 1:  # a method that trains one seed per trial
            if p.name not in spec.skip:
                singles.append(Pack((p,), packed=False))
            continue
        by_config.setdefault(_configuration(p), []).append(p)
    rank = {p.name: i for i, p in enumerate(spec.points(include_skipped=True))}
    out: list[Pack] = singles
    for points in by_config.values():
        ordered = sorted(points, key=lambda p: spec.seed_list.index(p.seed))
        for i in range(0, len(ordered), k):
            left = tuple(p for p in ordered[i:i + k] if p.name not in spec.skip)
            if left:
                out.append(Pack(left, packed=True))
    return sorted(out, key=lambda pack: rank[pack.lead.name])


def describe(spec: SweepSpec) -> str:
    """:meth:`SweepSpec.describe`, and with seed packs how many Tune trials they make."""
    k = pack_size(spec)
    text = spec.describe()
    if k == 1:
        return text
    alone = sorted({p.method for p in spec.points() if p.seeds_per_trial == 1})
    return (f"{text} in {len(packs(spec))} packs of up to {k} seeds"
            + (f" ({', '.join(alone)}: one seed per trial)" if alone else ""))
