"""Each query-time baseline's paper claim set against the degradation sweep's clean cell:
the method's final returns against the backbone learner from scratch (TD3, no expert), with
P(method > TD3) from :mod:`tte.platform.report.stats` and what it says of the claim."""

from __future__ import annotations

import numpy as np

from tte.algorithms import methods as method_table
from tte.platform.report import stats
from tte.platform.report.degrade_lines import Report, final_list, label
from tte.platform.report.degrade_scores import CLEAN


def paper_verdict(p: stats.Estimate) -> str:
    """What P(method > TD3) says of a paper's "above RL from scratch": with its CI, agrees
    (CI above 1/2), contradicts (below) or neither; without one, the direction only."""
    if p.interval:
        if p.lo > 0.5:
            return "agrees"
        return "contradicts it" if p.hi < 0.5 else "neither agrees nor contradicts (CI spans 1/2)"
    if p.point == 0.5:
        return "level, direction only"
    return ("agrees" if p.point > 0.5 else "contradicts it") + ", direction only"


def papers_text(report: Report) -> list[str]:
    """Per method with a ``paper_claim`` in the method table, that claim against this sweep's
    clean cell: its mean final return, the from-scratch learner's, P(it > that) on the final
    returns and what that says of the claim; a method whose trials record a hybrid evaluation
    (IBRL's agent or clean expert) has a line for the hybrid too."""
    scratch_row = method_table.get(method_table.FROM_SCRATCH)
    scratch = final_list(report, scratch_row.name, CLEAN)
    if not scratch:
        return [f"No finished {scratch_row.label} trial in the clean cell yet: the papers' "
                "claims are not tested."]
    out = []
    for row in method_table.METHODS.values():
        if row.paper_claim is None:
            continue
        for curve, what in (("eval", ""), ("eval_hybrid", "'s hybrid (clean expert)")):
            finals = final_list(report, row.name, CLEAN, curve)
            if not finals:
                continue
            p = stats.probability_of_improvement(np.asarray(finals), np.asarray(scratch))
            out.append(f"- {row.paper_claim}. Clean cell: {label(row.name)}{what} ends at "
                       f"{np.mean(finals):.1f} (mean of {_seeds(len(finals))}), "
                       f"{scratch_row.label} at {np.mean(scratch):.1f} ({_seeds(len(scratch))}); "
                       f"P(> {scratch_row.label}) {p.cell(2)}: {paper_verdict(p)}.")
    return out or ["No finished trial of a method with a paper claim in the clean cell yet."]


def _seeds(n: int) -> str:
    return f"{n} seed" + ("" if n == 1 else "s")
