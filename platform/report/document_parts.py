"""The parts of ``docs/results.md`` other than the summary and the compute tables: the
experts (Table 1), the learner's choices, the evaluation protocol, the statistics and one
section per claim.  Every number is computed here from the evidence."""

from __future__ import annotations

import inspect
from collections.abc import Mapping, Sequence
from typing import Any

from tte.platform.report import stats
from tte.platform.report.claims import Outcome, expert_differences, held_out_per_seed
from tte.platform.report.evidence import Evidence
from tte.platform.report.figures import paper_budget, protocol_source
from tte.platform.report.group import ran_beta_schedule
from tte.platform.report.skip_use import skip_use_table
from tte.platform.report.style import deployment_note, env_title, expert_title, steps_label
from tte.platform.report.summary import LineStats, finite_median, reached_cell
from tte.sweeps.spec import LEARNER_OPTIONS

EARLIER = ("the earlier learner (options not recorded; the code that ran them: the actor "
           "trained on a separate one-step critic, TempoRL's layout; β over the run's own "
           "steps, a floor of 0.05 for the paper schedule and none for the others; 8 skip "
           "decisions acted before their updates; no rows for skips cut by termination)")


def _paper_fraction() -> float:
    from tte.algorithms.schedules import beta_paper

    return float(inspect.signature(beta_paper).parameters["fraction"].default)


def recorded(line: LineStats) -> bool:
    return all(all(r.get(k) != "none" for k in LEARNER_OPTIONS) for r in line.runs)


def _subject(outcomes: Sequence[Outcome]) -> LineStats | None:
    return next((o.subject for o in outcomes if o.subject is not None), None)


def runs_text(ev: Evidence, claim: Mapping, outcomes: Sequence[Outcome],
              cells: bool = False) -> str | None:
    """The budget of the claim's runs against the paper's (for a sweep beyond the paper:
    its full protocol, the sweep's paper scale), the steps with β = 1, and the learner they
    ran (``cells``: as three table cells)."""
    line = _subject(outcomes)
    if line is None:
        return None
    steps = min(float(r.get("steps")) for r in line.runs)
    seeds, paper_steps = paper_budget(claim["sweep"])
    budget = f"{line.n} seed{'s' if line.n != 1 else ''} × {steps_label(steps)} steps"
    if paper_steps:
        budget += f" ({seeds} × {steps_label(paper_steps)})"
    horizon = [float(r.get("beta_horizon")) if r.get("beta_horizon").isdigit() else steps
               for r in line.runs]
    fraction = _paper_fraction()
    phase = f"{steps_label(min(horizon) * fraction)} steps"
    if paper_steps:
        phase += f" ({steps_label(paper_steps * fraction)})"
    if line.method and line.runs[0].get("beta_schedule") not in ("default", "paper"):
        phase = f"– ({line.runs[0].get('beta_schedule')} schedule)"
    learner = EARLIER if not recorded(line) else ", ".join(
        f"{k}={line.runs[0].get(k)}" for k in LEARNER_OPTIONS)
    if cells:
        return f"{budget} | {phase} | {'earlier, not recorded' if not recorded(line) else learner}"
    brackets = "the protocol" if protocol_source(claim["sweep"]) == "protocol" else "paper"
    return (f"{line.label}: {budget} ({brackets} in brackets); β = 1 for the first {phase}; "
            f"{learner}.")


def _per_seed(values: Sequence[float | None], fmt: str = "{:.0f}") -> str:
    """``a / b / ...`` (``–`` for a seed without a value; one ``–`` for none at all)."""
    if all(v is None for v in values):
        return "–"
    return " / ".join("–" if v is None else fmt.format(v) for v in values)


def _lines_of(ev: Evidence, outcomes: Sequence[Outcome]) -> list[LineStats]:
    """The lines the tests compared, each with its siblings of other learner options."""
    out: list[LineStats] = []
    for o in outcomes:
        for chosen in (o.subject, o.reference):
            for line in ev.siblings(chosen) if chosen is not None else []:
                if all(line is not seen for seen in out):
                    out.append(line)
    return out


def lines_table(ev: Evidence, lines: Sequence[LineStats], expert: str,
                also: float | None = None) -> list[str]:
    """Per line: the final policies on the shared episodes and against the expert, per
    seed; steps to the threshold (sustained, first crossing) and to the lower bar ``also``
    (sustained); AUC; the IQM of the final training-time evaluations; the seeds that ended
    failed (:attr:`LineStats.failed`)."""
    if not lines:
        return []
    thr = steps_label(lines[0].threshold) if lines[0].threshold else "threshold"
    several = len({ln.env for ln in lines}) > 1
    versus = expert_title(expert) if expert else "its expert"
    second = f" steps to {also:g}, sustained |" if also is not None else ""
    out = [f"| line | seeds | final return, shared episodes (per seed) | − {versus} (per seed) | "
           f"steps to {thr}, sustained | first crossing |{second} AUC (norm.) | "
           f"last evaluation: IQM | failed{_failed_title(lines[0])} |",
           "|---|---|---|---|---|---|" + "---|" * (4 if also else 3)]
    for ln in lines:
        diffs: list[float | None] = []
        if ln.expert != "none" or expert:
            diffs = expert_differences(ev, ln, ln.expert if ln.expert != "none" else expert)
        name = f"{ln.label} ({env_title(ln.env)})" if several else ln.label
        out.append(f"| {name}{deployment_note(ln.method)} | {ln.n} | "
                   f"{_per_seed(held_out_per_seed(ev, ln))} | {_per_seed(diffs, '{:+.0f}')} | "
                   f"{reached_cell(ln.sustained, steps_label)} | "
                   f"{reached_cell(ln.first, steps_label)} | "
                   + (f"{reached_cell(ln.sustained_at(also), steps_label)} | " if also else "")
                   + f"{finite_median(ln.aucs):.3f} | "
                   f"{ln.iqm.cell(0)} | {_failed_cell(ln)} |")
    return out


def _failed_title(line: LineStats) -> str:
    if line.failed_bar is None:
        return ""
    return f" (last {line.FAILED_LAST} evaluations below {line.failed_bar:g})"


def _failed_cell(line: LineStats) -> str:
    return "–" if line.failed is None else f"{line.failed} of {line.n}"


_IN_WORDS = {
    "reproduced": "holds here, as the paper says",
    "direction only": "goes the paper's way here, without the evidence to call it reproduced",
    "not reproduced": "does not hold here",
    "not tested at budget": "cannot be judged from these runs",
}


#: an ablation's test is a hypothesis about this learner, not a claim of the paper: its
#: verdict reads without "reproduced"
ABLATION_VERDICTS = {
    "reproduced": "holds",
    "direction only": "direction only",
    "not reproduced": "does not hold",
    "not tested at budget": "not tested at budget",
}
_IN_WORDS_ABLATION = {
    "reproduced": "holds here, with a 95 % CI that excludes no difference",
    "direction only": "points this way here, without the evidence to say it holds",
    "not reproduced": "does not hold here",
    "not tested at budget": "cannot be judged from these runs",
}


def is_ablation(claim: Mapping) -> bool:
    """An ablation of ``claims.yaml`` (a ``question`` in place of the paper's words)."""
    return "question" in claim


def key_outcome(claim: Mapping, outcomes: Sequence[Outcome]) -> Outcome:
    """The claim's key test (``key`` in claims.yaml, else its first)."""
    return next((o for o in outcomes if o.name == claim.get("key")), outcomes[0])


def verdict_in_words(claim: Mapping, outcomes: Sequence[Outcome]) -> str:
    """The claim's key test as a sentence, with its numbers."""
    key = key_outcome(claim, outcomes)
    words = _IN_WORDS_ABLATION if is_ablation(claim) else _IN_WORDS
    return f"\"{key.name}\" {words[key.verdict]}: {key.measured}."


def claim_section(ev: Evidence, claim: Mapping, outcomes: Sequence[Outcome]) -> str:
    """A claim's section of the report; an ablation's (a ``question`` in place of the
    paper's words) as a subsection, its verdicts in :data:`ABLATION_VERDICTS`' words."""
    if is_ablation(claim):
        head = [f"#### Ablation {claim['id']}: {claim['title']}", "",
                f"**Question.** {claim['question']}", ""]
    else:
        head = [f"### Claim {claim['id']}: {claim['title']} ({claim['figure']})", "",
                f"**Paper.** {claim['paper']}", ""]
    if (runs := runs_text(ev, claim, outcomes)) is not None:
        head += [f"**Runs.** {runs}", ""]
    head += [f"**In words.** {verdict_in_words(claim, outcomes)}", ""]
    for fig in claim.get("figures", []):
        if (ev.root / fig).is_file():
            head += [f"![{fig}](../results/{fig})", ""]
    head += ["| test | measured | verdict |", "|---|---|---|"]
    head += [f"| {o.name} | {o.measured} | "
             f"*{ABLATION_VERDICTS[o.verdict] if is_ablation(claim) else o.verdict}* |"
             for o in outcomes]
    subject = _subject(outcomes)
    expert = subject.expert if subject is not None and subject.expert != "none" else ""
    lines = _lines_of(ev, outcomes)
    if table := lines_table(ev, lines, expert, claim.get("also_threshold")):
        head += ["", *table]
    if skips := skip_use_table(lines, _paper_fraction()):
        head += ["", *skips]
    commands = claim["command"] if isinstance(claim["command"], list) else [claim["command"]]
    head += ["", claim["note"].strip(), ""]
    if claim.get("figures") and claim.get("sweep"):
        plot = " ".join(["tte plot", claim["sweep"], "--scale paper",
                         *(f"--include {s}" for s in claim.get("include", []))])
        head += [f"Redraw from the archive: `{plot}`, then `make report`.", ""]
    again = " (a sweep skips the trials the archive holds)" if claim.get("sweep") else ""
    head += ["Run" + again + ": " + ", then ".join(f"`{c}`" for c in commands)
             + ", then `make report`.", ""]
    return "\n".join(head)


def experts_table(ev: Evidence, claims: Sequence[Mapping]) -> str:
    """Table 1: every expert on every env of ``experts.json`` beside the paper's score."""
    paper: dict[tuple[str, str], float] = {}
    for claim in claims:
        for t in claim["tests"]:
            if t["kind"] == "table1":
                paper.update({(expert, env): float(v) for expert, scores in t["paper_scores"].items()
                              for env, v in scores.items()})
    results = ev.table1.get("results", {})
    rows = ["| expert | env | here: mean ± std (episodes) | median | paper |", "|---|---|---|---|---|"]
    for expert, per_env in results.items():
        for env, e in per_env.items():
            p = paper.get((expert, env))
            rows.append(f"| {expert_title(expert)} | {env_title(env)} | {e['mean']:.1f} ± "
                        f"{e['std']:.1f} ({e['episodes']}) | {e['median']:.1f} | "
                        f"{'–' if p is None else f'{p:.0f}'} |")
    return "\n".join(rows) + "\n"


def _current_point(sweep: str, method_row: Any) -> Any:
    from tte.sweeps import definitions as sweeps

    return next(p for p in sweeps.load(sweep, "paper").points() if p.method == method_row)


def learner_table(ev: Evidence) -> str:
    """The learner's choices the paper leaves open: in the committed runs, the current
    default at the paper scale, and what the paper says."""
    from tte.algorithms import methods
    from tte.algorithms.defaults import TABLE2
    from tte.algorithms.schedules import DEFAULT_FLOOR

    ours = next(m for m in methods.names() if methods.METHODS[m].beta_schedule == "paper"
                and not methods.METHODS[m].imitation)
    now = {s: _current_point(s, ours).learner_options() for s in ("cartpole", "lunarlander")}
    every = list({(r.name, r.parent_run): r for d in ev.sweeps.values() for r in d.runs}.values())
    skips = [r for r in every if methods.METHODS.get(r.get("method")) is not None
             and methods.METHODS[r.get("method")].mode == "expert"]

    who = ", ".join(m.label for m in methods.METHODS.values() if m.mode == "expert")
    floored = [r for r in skips if ran_beta_schedule(r) != "constant"]  # Ours_O's β has no floor
    floor_who = ", ".join(m.label for m in methods.METHODS.values()
                          if m.mode == "expert" and m.beta_schedule != "constant")

    def trials(n: int) -> str:
        return f"{n} trial{'s' if n != 1 else ''}"

    def committed(key: str, unrecorded: str, runs: Sequence[Any] = every) -> str:
        values = sorted({r.get(key) for r in runs} - {"none"})
        missing = sum(1 for r in runs if r.get(key) == "none")
        parts = ([f"{unrecorded} ({trials(missing)})"] if missing else []) + \
            [f"{v} ({trials(sum(1 for r in runs if r.get(key) == v))})" for v in values]
        return "; ".join(parts)

    rows = [
        (f"the critic the actor maximises ({who})", committed("actor_critic", "a separate "
         "one-step critic, TempoRL's layout", skips), now["cartpole"]["actor_critic"] + " (the twin skip critic "
         "Q̄(s, π(s), 1))", "Q̄(s, a, 1) = Q(s, a) (Lemma 1), layout not stated"),
        (f"β horizon T ({who})", committed("beta_horizon", "the run's own steps", skips),
         f"the paper's budget: {steps_label(float(now['cartpole']['beta_horizon']))} CartPole, "
         f"{steps_label(float(now['lunarlander']['beta_horizon']))} LunarLander",
         "the maximum number of steps"),
        (f"β floor after T/20 ({floor_who})", committed(
            "beta_floor", "0.05 for the paper schedule, none for the others (not recorded)",
            floored),
         f"{DEFAULT_FLOOR:g}, every schedule", "\"a small offset\""),
        ("skip exploration", "not recorded", f"ε-greedy over j, ε = {TABLE2.skip_epsilon:g}",
         "not stated"),
        ("updates per real env step", "not recorded", f"{TABLE2.updates_per_step:g}", "not stated"),
        ("skip decisions per round of updates", committed("sample_chunk", "8 (not recorded)"),
         f"{now['cartpole']['sample_chunk']} at the paper scale ({TABLE2.sample_chunk} otherwise)",
         "not stated"),
        ("a skip cut by termination teaches the longer skips", committed(
            "terminal_subskips", "False (not recorded)"), now["cartpole"]["terminal_subskips"], "not stated"),
    ]
    out = ["| choice | committed runs | current default (paper scale) | paper |", "|---|---|---|---|"]
    return "\n".join(out + [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]) + "\n"


def protocol_text(ev: Evidence) -> str:
    """How the runs were evaluated: during training, and on the shared episodes."""
    from tte.sweeps import definitions as sweeps

    lines = ["| sweep | training-time evaluation (committed runs) | the sweep's paper scale now |",
             "|---|---|---|"]
    for name, data in ev.sweeps.items():
        used = sorted({(r.get("eval_episodes"), r.get("eval_interval")) for r in data.runs
                       if r.get("sweep") == name})
        spec = sweeps.load(name, "paper")
        lines.append(f"| {name} | " + "; ".join(f"{e} episodes every {steps_label(float(i))} steps"
                                               for e, i in used) +
                     f" | {spec.eval_episodes} episodes every {steps_label(spec.eval_interval)} steps |")
    shared = sorted({(len(e.returns), e.first_seed) for e in ev.agents.values()})
    lines += ["", "Shared evaluation episodes (`tte evaluate --with-experts`): " + "; ".join(
        f"{n} episodes seeded from {s}" for n, s in shared) + f", the same for every agent and "
        f"its expert; {len(ev.agents)} final policies and {len(ev.experts)} experts ran on them."]
    return "\n".join(lines) + "\n"


def statistics_text() -> str:
    return (f"Across seeds (the `rliable` package): the IQM and the median of the final returns "
            f"with stratified-bootstrap 95 % CIs ({stats.REPS:,} resamples) from "
            f"{stats.MIN_SEEDS} seeds on; the probability of improvement P(X > Y), a "
            "Mann-Whitney statistic over the seed pairs (ties one half), with a CI from "
            f"{stats.MIN_SEEDS} seeds each ({stats.IMPROVEMENT_REPS:,} resamples, as in "
            "`rliable`'s own example); performance profiles where tasks are pooled. With "
            f"fewer than {stats.MIN_SEEDS} seeds the tables give the range of the seeds and "
            "\"no interval\": a bootstrap over so few seeds returns their extreme pairings.\n")
