"""The paper's claims as tests on the evidence, each with a verdict from a fixed set.

``claims.yaml`` (beside this module) lists the claims and their tests.  A verdict is:

- *not tested at budget*: the data cannot answer the test (the runs are shorter than the
  claim needs, the baseline never converges within them, the expert leaves nothing to
  beat, or the runs are missing);
- *not reproduced*: the point estimate goes the other way;
- *direction only*: it goes the paper's way, but with fewer than
  :data:`~tte.platform.report.stats.MIN_SEEDS` seeds or a 95 % CI that does not exclude
  no difference (or short of the paper's factor);
- *reproduced*: the paper's way, with a stratified-bootstrap 95 % CI that excludes no
  difference (and the factor met).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from tte.platform.report import stats
from tte.platform.report.evidence import Evidence
from tte.platform.report.metrics import censored_median
from tte.platform.report.style import steps_label
from tte.platform.report.summary import LineStats, finite_median, reached_cell, speedup

CLAIMS_FILE = Path(__file__).with_name("claims.yaml")
REPRODUCED, DIRECTION, NOT_REPRODUCED, NOT_TESTED = (
    "reproduced", "direction only", "not reproduced", "not tested at budget")
VERDICTS = (REPRODUCED, DIRECTION, NOT_REPRODUCED, NOT_TESTED)


def load_claims(path: Path = CLAIMS_FILE) -> list[dict[str, Any]]:
    return yaml.safe_load(path.read_text())["claims"]


@dataclass(frozen=True)
class Outcome:
    """A test's verdict and the numbers it rests on (``measured``, compact)."""

    name: str
    verdict: str
    measured: str
    subject: LineStats | None = None
    reference: LineStats | None = None


def judge(holds: bool, confident: bool) -> str:
    """The verdict of a test the data can answer."""
    if not holds:
        return NOT_REPRODUCED
    return REPRODUCED if confident else DIRECTION


def _steps(x: float) -> str:
    return steps_label(x)


def _hits(line: LineStats) -> str:
    return reached_cell(line.sustained, _steps)


def _name(line: LineStats, other: LineStats | None = None) -> str:
    """The line's label, with its env's setting where ``other`` runs on another env."""
    if other is None or other.env == line.env:
        return line.label
    return f"{line.label} ({line.env.split('-', 1)[-1]})"


def _lines(ev: Evidence, claim: Mapping, test: Mapping) -> tuple[LineStats | None, LineStats | None]:
    sweep = test.get("sweep", claim.get("sweep"))
    subject = ev.find(sweep, test.get("subject", {}))
    ref_spec = test.get("reference")
    if ref_spec is None or subject is None:
        return subject, None
    ref_sweep = ref_spec.get("sweep", sweep)
    env = subject.env if ref_sweep == sweep else None
    return subject, ev.find(ref_sweep, ref_spec, env, like=subject)


def _missing(test: Mapping, what: str) -> Outcome:
    return Outcome(test["name"], NOT_TESTED, f"no archived {what}")


def _budget_short(ev: Evidence, claim: Mapping, test: Mapping, line: LineStats) -> str | None:
    """Why the runs are too short for the test, if they are."""
    need = test.get("needs_steps")
    if need is None:
        return None
    from tte.platform.report.figures import paper_budget

    _, paper_steps = paper_budget(test.get("sweep", claim.get("sweep")))
    need = paper_steps if need == "paper" else float(need)
    have = min(float(r.get("steps")) for r in line.runs)
    if need and have < need:
        return f"{_steps(have)} steps run, the claim needs {_steps(need)}"
    return None


def _sooner(ev: Evidence, claim: Mapping, test: Mapping) -> Outcome:
    s, r = _lines(ev, claim, test)
    if s is None or r is None:
        return _missing(test, "trials of both lines")
    p = stats.probability_sooner(s.sustained, r.sustained)
    sp = speedup(r, s)
    text = (f"steps to {s.threshold:g}, sustained: {_name(s, r)} {_hits(s)}, {_name(r, s)} "
            f"{_hits(r)}{f'; speed-up {sp.cell()}' if sp else ''}; P(sooner) {p.cell(2)}")
    kind = test["kind"]
    if kind == "as_fast":
        return _as_fast(test, s, r)
    if kind in ("hurt", "not_hurt") and censored_median(r.sustained) is None:
        return Outcome(test["name"], NOT_TESTED,
                       text + f"; {_name(r, s)} does not converge within the budget", s, r)
    if censored_median(s.sustained) is None:
        short = _budget_short(ev, claim, {**test, "needs_steps": "paper"}, s)
        if short is not None:
            return Outcome(test["name"], NOT_TESTED, f"{text}; {short}", s, r)
        return Outcome(test["name"], NOT_REPRODUCED, f"{text}; {_name(s, r)} does not hold "
                       f"{s.threshold:g} within the paper's budget", s, r)
    if kind == "sooner":
        factor = float(test.get("factor", 1.0))
        big_enough = sp is not None and sp.ratio >= factor
        verdict = judge(p.point > 0.5, p.interval and p.lo > 0.5 and big_enough)
        if verdict == REPRODUCED or (verdict == DIRECTION and not big_enough and factor > 1):
            text += f" (paper: ≥ {factor:g}×)"
        return Outcome(test["name"], verdict, text, s, r)
    if kind == "not_hurt":
        return _not_hurt(test, p, text, s, r)
    return Outcome(test["name"], judge(p.point < 0.5, p.interval and p.hi < 0.5), text, s, r)


NOT_HURT_MARGIN = 0.25


def _not_hurt(test: Mapping, p: stats.Estimate, text: str, s: LineStats, r: LineStats) -> Outcome:
    """S on the harder env is not slower than R on the easier one: a non-inferiority test.
    It holds where P(S sooner) is at least 1/2 or its CI lies above 1/2 − ``margin``; it is
    confident where that CI does (the data rule out that the harder env makes S slower in
    more than 1/2 + margin of the seed pairings)."""
    margin = float(test.get("margin", NOT_HURT_MARGIN))
    confident = bool(p.interval) and p.lo >= 0.5 - margin
    text += f"; not slower: P(sooner)'s CI above {0.5 - margin:g}"
    return Outcome(test["name"], judge(p.point >= 0.5 or confident, confident), text, s, r)


def _as_fast(test: Mapping, s: LineStats, r: LineStats) -> Outcome:
    """S learns about as fast as R: its median AUC is at least R's over ``factor``."""
    factor = float(test["factor"])
    mine, theirs = finite_median(s.aucs), finite_median(r.aucs)
    p = stats.probability_of_improvement(np.asarray(s.aucs), np.asarray(r.aucs))
    text = (f"normalised AUC, median: {s.label} {mine:.3f}, {r.label} {theirs:.3f} (about as "
            f"fast: at least 1/{factor:g} of it); P(larger) {p.cell(2)}")
    enough = min(s.n, r.n) >= stats.MIN_SEEDS
    return Outcome(test["name"], judge(mine >= theirs / factor, enough), text, s, r)


def held_out_per_seed(ev: Evidence, line: LineStats) -> list[float | None]:
    """Each seed's mean return on the shared evaluation episodes (None: that seed has none)."""
    return [None if (g := ev.held_out(r)) is None else g.mean for r in line.runs]


def held_out_means(ev: Evidence, line: LineStats) -> list[float] | None:
    """Each seed's mean return on the shared evaluation episodes (None: a seed lacks one)."""
    got = held_out_per_seed(ev, line)
    return None if not got or any(g is None for g in got) else [g for g in got if g is not None]


def _higher(ev: Evidence, claim: Mapping, test: Mapping) -> Outcome:
    s, r = _lines(ev, claim, test)
    if s is None or r is None:
        return _missing(test, "trials of both lines")
    if test["kind"] in ("higher_auc", "level_auc"):
        a, b, what = s.aucs, r.aucs, "normalised AUC"
    else:
        a, b = held_out_means(ev, s), held_out_means(ev, r)
        what = "final return on the shared episodes"
        if a is None or b is None:
            a, b, what = s.finals, r.finals, "final evaluation return"
    p = stats.probability_of_improvement(np.asarray(a), np.asarray(b))
    text = (f"{what}, median: {s.label} {finite_median(a):.3g}, {r.label} "
            f"{finite_median(b):.3g}; P(higher) {p.cell(2)}")
    if test["kind"] == "level_auc":
        return _level(test, p, text, s, r)
    return Outcome(test["name"], judge(p.point > 0.5, p.interval and p.lo > 0.5), text, s, r)


def _level(test: Mapping, p: stats.Estimate, text: str, s: LineStats, r: LineStats) -> Outcome:
    """S and R rise level with each other: an equivalence test on P(S has the larger AUC).
    It holds where P lies within 1/2 ± ``margin``; it is confident where its CI does."""
    margin = float(test.get("margin", NOT_HURT_MARGIN))
    lo, hi = 0.5 - margin, 0.5 + margin
    text += f"; level: P(higher) within {lo:g} to {hi:g}"
    confident = bool(p.interval) and lo <= p.lo and p.hi <= hi
    return Outcome(test["name"], judge(lo <= p.point <= hi, confident), text, s, r)


def expert_differences(ev: Evidence, line: LineStats, expert: str | None = None
                       ) -> list[float | None]:
    """Each seed's mean difference to ``expert`` (default: the line's) on the shared
    episodes (None: that seed has no run on them)."""
    got = [ev.versus_expert(r, expert or line.expert) for r in line.runs]
    return [None if g is None else g[0] for g in got]


def _saturated(ev: Evidence, line: LineStats) -> bool:
    """The expert scores the best return any policy reached on every shared episode."""
    mine = [m for r in line.runs if (m := ev.held_out(r)) is not None]
    theirs = ev.expert_on(line.expert, line.env, mine[0]) if mine else None
    if theirs is None:
        return False
    best = max(max(m.returns) for m in mine)
    return min(theirs.returns) >= max(best, max(theirs.returns))


def _versus_expert(ev: Evidence, claim: Mapping, test: Mapping) -> Outcome:
    s, _ = _lines(ev, claim, test)
    if s is None:
        return _missing(test, "trials")
    per_seed = expert_differences(ev, s)
    diffs = [d for d in per_seed if d is not None]
    if not diffs:
        return Outcome(test["name"], NOT_TESTED, f"{s.label}: no seed ran on the shared "
                       "evaluation episodes (`tte evaluate --with-experts`)", s)
    est = stats.iqm(np.asarray(diffs))
    text = (f"{s.label} − expert, shared episodes, per seed: "
            f"{' / '.join('–' if d is None else f'{d:+.1f}' for d in per_seed)}; "
            f"IQM {est.cell()}")
    if len(diffs) < len(per_seed):
        text += f" ({len(diffs)} of {len(per_seed)} seeds: the others have no run on them)"
    if (short := _budget_short(ev, claim, test, s)) is not None:
        return Outcome(test["name"], NOT_TESTED, f"{text}; {short}", s)
    if test["kind"] == "above_expert":
        if _saturated(ev, s):
            return Outcome(test["name"], NOT_TESTED, f"{text}; the expert scores the maximum "
                           "on every shared episode", s)
        return Outcome(test["name"], judge(est.point > 0, est.interval and est.lo > 0), text, s)
    first = next(m for r in s.runs if (m := ev.held_out(r)) is not None)
    score = abs(ev.expert_on(s.expert, s.env, first).mean)
    band = float(test["tolerance"]) * score
    text += f" (near: within ±{band:.1f}, {test['tolerance']:.0%} of the expert's score)"
    return Outcome(test["name"], judge(abs(est.point) <= band,
                                       est.interval and -band <= est.lo and est.hi <= band), text, s)


def _skip_side(ev: Evidence, claim: Mapping, test: Mapping) -> Outcome:
    s, _ = _lines(ev, claim, test)
    agents = [a for a in ev.skipmaps.get(claim.get("sweep"), {}).values()
              if a.get("expert") == test["subject"].get("expert")]
    if not agents or s is None:
        return _missing(test, "skip map of such an agent")
    below = sum(a["mean_skip_below"] * a["decisions_below"] for a in agents) / \
        max(sum(a["decisions_below"] for a in agents), 1)
    above = sum(a["mean_skip_above"] * a["decisions_above"] for a in agents) / \
        max(sum(a["decisions_above"] for a in agents), 1)
    text = (f"mean skip length {above:.2f} where x ≥ 0 against {below:.2f} where x < 0 "
            f"({len(agents)} agent{'s' if len(agents) != 1 else ''})")
    if (short := _budget_short(ev, claim, test, s)) is not None:
        return Outcome(test["name"], NOT_TESTED, f"{text}; {short}", s)
    holds = all(a["mean_skip_above"] > a["mean_skip_below"] for a in agents)
    return Outcome(test["name"], judge(holds, len(agents) >= stats.MIN_SEEDS), text, s)


def _table1(ev: Evidence, claim: Mapping, test: Mapping) -> Outcome:
    paper = {env: float(v) for env, v in test["paper_scores"][test["expert"]].items()}
    ours = {env: ev.scores.get((test["expert"], env)) for env in paper}
    if any(v is None for v in ours.values()):
        return _missing(test, "score of the expert on every env (`make experts-table`)")
    text = "; ".join(f"{env.split('-', 1)[-1]} {ours[env]:.0f} (paper {paper[env]:.0f})"
                     for env in paper)
    same_order = sorted(paper, key=paper.get) == sorted(ours, key=ours.get)
    close = all(abs(ours[e] - paper[e]) <= float(test["tolerance"]) * abs(paper[e]) for e in paper)
    text += f"; each within {test['tolerance']:.0%} of the paper's: {'yes' if close else 'no'}"
    return Outcome(test["name"], judge(same_order, close), text)


TESTS: dict[str, Callable[[Evidence, Mapping, Mapping], Outcome]] = {
    "sooner": _sooner, "as_fast": _sooner, "hurt": _sooner, "not_hurt": _sooner,
    "higher_final": _higher, "higher_auc": _higher, "level_auc": _higher,
    "above_expert": _versus_expert, "near_expert": _versus_expert,
    "skip_side": _skip_side, "table1": _table1,
}


def run_tests(ev: Evidence, claim: Mapping) -> list[Outcome]:
    """Every test of ``claim`` on the evidence."""
    return [TESTS[t["kind"]](ev, claim, t) for t in claim["tests"]]
