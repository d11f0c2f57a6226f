"""The degradation sweep's report: a figure per axis and ``docs/benchmark.md``.

``tte plot degrade`` calls :func:`write_report` beside its usual curves; ``python -m
tte.platform.report.degrade_report`` (``make benchmark``) regenerates the generated blocks
of ``docs/benchmark.md`` from the paper scale's trial archive alone (``--check``: fail while
the page is out of date).  The numbers are those of :mod:`tte.platform.report.degrade_scores`
(normalised score, ``J_ref``) and :mod:`tte.platform.report.degrade_experts` (``J_expert``),
per line in :mod:`tte.platform.report.degrade_lines`; statistics across seeds come from
:mod:`tte.platform.report.stats` (``rliable``: IQM with stratified-bootstrap CIs from 5 seeds,
the range below; probability of improvement).  The figures are
:mod:`tte.platform.report.degrade_figures`'s, the papers' claims
:mod:`tte.platform.report.degrade_papers`'.
Residual RL is evaluated with the clean expert and carries the flag "uses expert at
deployment" wherever it is shown; it is never ranked among the act-alone methods.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from tte.algorithms import methods as method_table
from tte.platform.locations import REPO_ROOT, RESULTS_DIR
from tte.platform.report import archive, stats
from tte.platform.report.data import RunData, is_finished
from tte.platform.report.degrade_experts import expert_returns
from tte.platform.report.degrade_figures import plot_axes
from tte.platform.report.degrade_lines import (
    EXPERT_EPISODES,
    Report,
    cell_name,
    label,
    mean_final,
)
from tte.platform.report.degrade_papers import papers_text
from tte.platform.report.degrade_progress import progress_table, seconds_per_seed
from tte.platform.report.degrade_scores import (
    AXES,
    CLEAN,
    Cell,
    acts_alone,
    axis_cells,
    cell_of,
    seed_of,
)
from tte.platform.report.document import BLOCK
from tte.platform.report.metrics import seed_failed
from tte.platform.report.summary import LineStats

SWEEP = "degrade"
DOC = REPO_ROOT / "docs" / "benchmark.md"
NOT_RUN = ("Not yet run at budget: the archive holds no paper-scale trial of every method in "
           "every cell (`make repro-degrade`), so this question has no answer "
           "here yet.")
PROVISIONAL = ("Provisional: not every seed of every cell has run yet (the seeds per line are in "
               "the table above). Read over the cells that have every method, {cells}, with the "
               "clean cell:")


def _finals(report: Report, method: str, cell: Cell, curve: str = "eval") -> str:
    j = mean_final(report, method, cell, curve)
    return "–" if math.isnan(j) else f"{j:.1f}"


def scores_table(report: Report) -> list[str]:
    """Per cell and method: the mean J_expert of the line's seeds, seeds, mean final return
    (on the clean env, on the noisy env for an observation-noise trial, and IBRL's hybrid
    with the clean expert), IQM normalised score, P(Ours > it)."""
    rows = ["| cell | J_expert (its seeds) | method | seeds | final return (mean) | "
            "on the noisy env (mean) | IBRL's hybrid, clean expert (mean) | normalised score (IQM) | P(Ours > method) |",
            "|---|---|---|---|---|---|---|---|---|"]
    for cell in report.cells:
        for method in report.methods:
            if (method, cell) not in report.scores:
                continue
            poi = report.improvement(method, cell)
            rows.append(f"| {cell_name(cell)} | {report.line_expert(method, cell):.1f} | {label(method)} | "
                        f"{len(report.scores[(method, cell)])} | {_finals(report, method, cell)} | "
                        f"{_finals(report, method, cell, 'eval_noisy')} | "
                        f"{_finals(report, method, cell, 'eval_hybrid')} | "
                        f"{report.iqm(method, cell).cell(2)} | "
                        f"{'–' if poi is None else poi.cell(2)} |")
    return rows


def pooled_table(report: Report) -> list[str]:
    """Per expert-using method, across the degraded cells (every cell but clean): the IQM of
    the normalised score with its stratified-bootstrap 95 % CI and P(Ours > it)."""
    rows = ["| method | degraded cells | seeds per cell | normalised score (IQM) | "
            "P(Ours > method) |", "|---|---|---|---|---|"]
    for method in report.methods:
        if not method_table.get(method).uses_expert:
            continue
        est, cells = report.pooled_iqm(method)
        if not cells:
            continue
        poi = report.pooled_improvement(method)
        rows.append(f"| {label(method)} | {cells} | {est.n} | {est.cell(2)} | "
                    f"{'–' if poi is None else poi.cell(2)} |")
    return rows


def setup_text(report: Report, scale: str) -> list[str]:
    """What the scores are measured against, in numbers."""
    if not report.runs:
        return [f"Scale `{scale}`: no finished trial in the archive yet."]
    out = [f"Scale `{scale}`: {len(report.runs)} finished trial(s). J_ref = {report.j_ref:.1f}, "
           f"the mean final return of {label(report.ref_method)} in the clean cell (the best "
           "act-alone method there, references included). J_expert: the degraded expert alone "
           f"on the clean env, {report.expert_episodes} evaluation-seeded episodes per training "
           "seed (the episodes of the trials' evaluations where they all ran that many), each "
           "trial scored against its own seed's expert. A score is undefined (–) where "
           "J_ref = J_expert."]
    above = [cell_name(c) for c in report.cells if report.cell_expert(c) > report.j_ref]
    if above:
        out.append(f"J_expert > J_ref in {', '.join(above)}: there the expert beats the "
                   "reference, which scores −1 (the score divides by |J_ref − J_expert|, so a "
                   "higher return is a higher score in every cell).")
    level = [cell_name(c) for c in report.cells if report.expert_at_reference(c)]
    if level:
        out.append(f"J_expert = J_ref for every seed in {', '.join(level)}: there the degraded "
                   "expert still scores the reference, so no score is defined and only the "
                   "final returns compare the methods.")
    return out


def answer_text(report: Report, scale: str, all_ran: bool,
                cells: Sequence[Cell] | None = None) -> list[str]:
    """The plain-words answer, stated from the numbers only at the paper scale: over every
    cell once every line is present (``all_ran``), else over ``cells``, the degraded cells
    that have every method (:func:`provisional_cells`), under a line that says it is
    provisional; the not-yet-run statement where neither holds."""
    if scale != "paper" or not (all_ran or cells):
        return [NOT_RUN]
    out = [] if all_ran else [PROVISIONAL.format(cells=", ".join(cell_name(c) for c in cells))]
    alone = [m for m in report.methods if acts_alone(m) and method_table.get(m).uses_expert]
    free = [m for m in report.methods if not method_table.get(m).uses_expert]
    best_free = max(free, key=lambda m: mean_final(report, m, CLEAN), default=None)
    bar = mean_final(report, best_free, CLEAN) if best_free is not None else math.nan
    strongest = "at its strongest" if all_ran else "at its strongest level run"
    for kind in AXES:
        points = [c for _, c in axis_cells(report.cells, kind)
                  if c != CLEAN and (all_ran or c in cells)]
        if not points:
            continue
        worst = points[-1] if kind != "mismatch" else points[0]
        ranked = sorted(alone, key=lambda m: -_point(report.iqm(m, worst)))
        beats = [m for m in alone if _point(report.iqm(m, worst)) > 0]
        if ranked and math.isfinite(report.iqm(ranked[0], worst).point):
            text = (f"- {kind} {strongest} ({cell_name(worst)}): highest IQM "
                    f"{label(ranked[0])} ({report.iqm(ranked[0], worst).cell(2)}); above the "
                    f"degraded expert (score > 0): {', '.join(label(m) for m in beats) or 'none'}")
        else:
            text = (f"- {kind} {strongest} ({cell_name(worst)}): no score is defined (the "
                    f"degraded expert scores {report.cell_expert(worst):.1f}, J_ref itself)")
        if best_free is not None:
            pays = [m for m in alone if mean_final(report, m, worst) > bar]
            text += (f"; trusting the expert pays off (a final return above the best method "
                     f"without one, {label(best_free)} at {bar:.1f}) for: "
                     f"{', '.join(label(m) for m in pays) or 'none'}")
        drops = {m: mean_final(report, m, CLEAN) - mean_final(report, m, worst) for m in alone}
        drops = {m: d for m, d in drops.items() if math.isfinite(d)}
        if drops:
            gentle, steep = min(drops, key=drops.get), max(drops, key=drops.get)
            text += f"; final return from the clean cell to this one: {_clean_to(report, gentle, worst)}"
            if steep != gentle:
                text += f" (the gentlest{_starts_low(report, gentle, best_free, bar)}), " \
                        f"{_clean_to(report, steep, worst)} (the steepest)"
        out.append(text + ".")
    return out


def failed_text(report: Report, threshold: float | None) -> list[str]:
    """The seed-trials that failed and did not recover, as ``docs/results.md`` counts them:
    each of their last :attr:`LineStats.FAILED_LAST` evaluations below
    :attr:`LineStats.FAILED_SHARE` of ``threshold`` (the env's solved return). One line each,
    with the step from which every evaluation stays below that bar; one line if none did."""
    if threshold is None:
        return ["No threshold is set for this sweep, so no seed is judged failed."]
    bar = LineStats.FAILED_SHARE * threshold
    out = []
    for run in sorted(report.runs, key=lambda r: (method_table.order(r.get("method")),
                                                 cell_of(r) != CLEAN, cell_of(r), seed_of(r))):
        steps, values = run.eval
        if not seed_failed(values, bar, LineStats.FAILED_LAST):
            continue
        below = len(values)
        while below > 0 and values[below - 1] < bar:
            below -= 1
        since = ("every evaluation" if below == 0
                 else f"every evaluation from {steps[below]:,.0f} steps on")
        out.append(f"- {label(run.get('method'))}, {cell_name(cell_of(run))}, seed "
                   f"{seed_of(run)}: {since} below {bar:g} (the last {values[-1]:.1f}, at "
                   f"{steps[-1]:,.0f} steps)")
    if not out:
        return [f"No finished seed-trial ended below {bar:g} in its last "
                f"{LineStats.FAILED_LAST} evaluations."]
    return out


def provisional_cells(report: Report, scale: str) -> list[Cell]:
    """The degraded cells in which every method of the sweep's grid at ``scale`` has a
    finished trial, each with a finished trial in the clean cell too (the drops and the bar
    of the answer are read there); none while any method lacks its clean-cell trial."""
    from tte.sweeps.definitions import load

    grid = {p.method for p in load(SWEEP, scale).points()}
    if not grid or not all((m, CLEAN) in report.scores for m in grid):
        return []
    expert_using = [m for m in grid if method_table.get(m).uses_expert]
    return [c for c in report.cells if c != CLEAN
            and all((m, c) in report.scores for m in expert_using)]


def _clean_to(report: Report, method: str, cell: Cell) -> str:
    """``"DAgger 500.0 → 470.0"``: a method's mean final return in the clean cell, then in
    ``cell``."""
    return (f"{label(method)} {mean_final(report, method, CLEAN):.1f} → "
            f"{mean_final(report, method, cell):.1f}")


def _starts_low(report: Report, method: str, best_free: str | None, bar: float) -> str:
    """``", from a clean return below TD3's 400.0"``: said of the gentlest change when the
    method's clean return is below ``bar``, the clean return of ``best_free`` (the best
    method without an expert), so that a small drop is not read as coping well; ``""``
    otherwise."""
    if best_free is None or mean_final(report, method, CLEAN) >= bar:
        return ""
    return f", from a clean return below {label(best_free)}'s {bar:.1f}"


def _point(e: stats.Estimate) -> float:
    return e.point if math.isfinite(e.point) else -math.inf


def expert_episodes(runs: Sequence[RunData]) -> int:
    """J_expert's episodes per seed: the trials' own evaluation episodes (the same seeded
    episodes as their final return J) where they all ran one count, else
    :data:`EXPERT_EPISODES`."""
    counts = {r.get("eval_episodes") for r in runs}
    if len(counts) == 1 and (count := counts.pop()).isdigit():
        return int(count)
    return EXPERT_EPISODES


def build(runs: Sequence[RunData], out: Path, episodes: int | None = None,
          grid: Sequence[tuple[str, float, int]] = ()) -> Report:
    """The report of ``runs``, J_expert measured (or read from ``out/expert_returns.json``)
    over ``episodes`` per seed (default :func:`expert_episodes`) for their cells and seeds
    and for ``grid``'s ``(kind, sigma, seed)`` (:func:`grid_experts`)."""
    episodes = episodes or expert_episodes(runs)
    needed = [(*cell_of(r), seed_of(r)) for r in runs if method_table.get(r.get("method")).uses_expert]
    needed += [(*CLEAN, seed_of(r)) for r in runs]
    j_expert = expert_returns([*needed, *grid], episodes, out / "expert_returns.json")
    return Report(runs, j_expert, episodes)


def grid_experts(scale: str = "paper") -> list[tuple[str, float, int]]:
    """Every ``(kind, sigma, seed)`` of the sweep's grid at ``scale`` whose degraded expert
    a method trains with (the experts' table lists them before their trials run)."""
    from tte.sweeps.definitions import load

    return sorted({(*p.degrade, p.seed) for p in load(SWEEP, scale).points() if p.degrade})


def experts_table(report: Report) -> list[str]:
    """Per cell: J_expert of each seed measured and their mean, the clean cell first."""
    cells = sorted({(k, s) for k, s, _ in report.j_expert}, key=lambda c: (c != CLEAN, c))
    seeds = sorted({seed for _, _, seed in report.j_expert})
    rows = ["| cell | " + " | ".join(f"J_expert, seed {s}" for s in seeds) + " | mean |",
            "|---|" + "---|" * (len(seeds) + 1)]
    for cell in cells:
        per = [report.j_expert.get((*cell, s)) for s in seeds]
        rows.append(f"| {cell_name(cell)} | " + " | ".join("–" if v is None else f"{v:.1f}" for v in per)
                    + f" | {report.cell_expert(cell):.1f} |")
    return rows


def complete(report: Report, scale: str) -> bool:
    """Every grid point of the sweep at ``scale`` has a finished trial in the report."""
    from tte.sweeps.definitions import load

    names = {r.name for r in report.runs}
    return bool(names) and all(p.name in names for p in load(SWEEP, scale).points())


def rest_command(scale: str) -> str:
    """The command that runs the trials of the grid the archive does not hold yet."""
    resume = f"tte sweep {SWEEP} --scale {scale} --resume-or-start"
    if scale != "paper":
        return f"`{resume}`"
    return f"`make repro-degrade` (`{resume} --in-process-experts`)"


def rest_hosting(scale: str) -> str:
    """How :func:`rest_command`'s trials reach their experts (``expert_hosting``)."""
    return "in_process" if scale == "paper" else "service"


def blocks(report: Report, scale: str, figures: Sequence[str]) -> dict[str, str]:
    """The generated blocks of ``benchmark.md``: ``setup``, ``progress``, ``experts``,
    ``scores``, ``pooled``, ``papers``, ``figures``, ``failed``, ``answer``."""
    from tte.sweeps.definitions import load

    all_ran = scale == "paper" and complete(report, scale)
    progress = progress_table(load(SWEEP, scale).points(), {r.name for r in report.runs},
                              rest_command(scale), seconds_per_seed(report.runs, rest_hosting(scale)))
    return {"setup": "\n".join(setup_text(report, scale)) + "\n",
            "progress": "\n".join(progress) + "\n",
            "experts": "\n".join(experts_table(report)) + "\n",
            "scores": "\n".join(scores_table(report)) + "\n",
            "pooled": "\n".join(pooled_table(report)) + "\n",
            "papers": "\n".join(papers_text(report)) + "\n",
            "figures": "".join(f"![{Path(f).stem}]({f})\n" for f in figures),
            "failed": "\n".join(failed_text(report, load(SWEEP, scale).threshold)) + "\n",
            "answer": "\n".join(answer_text(report, scale, all_ran, provisional_cells(report, scale)))
            + "\n"}


def fill(text: str, bodies: Mapping[str, str]) -> str:
    """``text`` with each generated block's body replaced by ``bodies[name]``."""
    return BLOCK.sub(lambda m: m.group(1) + bodies.get(m.group("name"), m.group("body"))
                     + m.group(4), text)


def write_report(runs: Sequence[RunData], scale: str, out: Path, doc: Path | None = None,
                 every_cell: bool = False) -> list[Path]:
    """Figures and ``benchmark.md`` for the finished ``runs``: into ``doc`` (default:
    ``out/benchmark.md``, a copy of the page's blocks), returns the paths written;
    ``every_cell``: J_expert of every cell and seed of the grid at ``scale``, run or not."""
    finished = [r for r in runs if is_finished(r)]
    out.mkdir(parents=True, exist_ok=True)
    report = build(finished, out, grid=grid_experts(scale) if every_cell else ())
    figures = plot_axes(report, out)
    doc = doc or out / "benchmark.md"
    rel = [os.path.relpath(p, doc.parent) for p in figures]
    template = DOC.read_text() if DOC.is_file() else ""
    doc.write_text(fill(template, blocks(report, scale, rel)))
    return [*figures, doc]


def main(argv: Sequence[str] | None = None) -> int:
    """``docs/benchmark.md`` from the paper scale's archive (``--check``: exit 1 if stale)."""
    import matplotlib

    matplotlib.use("Agg")
    parser = argparse.ArgumentParser(prog="python -m tte.platform.report.degrade_report")
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args(argv)
    before = DOC.read_text()
    runs = archive.load(SWEEP, "paper")
    write_report(runs, "paper", RESULTS_DIR / SWEEP, doc=DOC, every_cell=True)
    if args.check and DOC.read_text() != before:
        DOC.write_text(before)
        print("docs/benchmark.md is out of date: run `make benchmark`", file=sys.stderr)
        return 1
    print(f"[tte] {DOC.relative_to(REPO_ROOT)}: {len(runs)} paper-scale trial(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
