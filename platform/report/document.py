"""``make report``: the generated parts of ``docs/results.md``, from ``results/`` alone.

    python -m tte.platform.report.document            # rewrite the generated blocks
    python -m tte.platform.report.document --check    # exit 1 if they are out of date

``docs/results.md`` keeps its prose outside blocks delimited by ``<!-- BEGIN generated:
NAME -->`` and ``<!-- END generated: NAME -->``; each block is rewritten from the trial
archive, ``evaluation.json``, ``experts.json`` and the skip maps, with the claims of
``claims.yaml`` and its ablations.  Every number on the page comes from a block.  Also writes
``results/report/profile.png`` (the pooled performance profile) and
``results/report/verdicts.json`` (every test's verdict and numbers).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import yaml

from tte.platform.locations import REPO_ROOT, RESULTS_DIR
from tte.platform.report import compute, pooled
from tte.platform.report.claims import CLAIMS_FILE, VERDICTS, Outcome, run_tests
from tte.platform.report.document_parts import (
    claim_section,
    experts_table,
    key_outcome,
    learner_table,
    protocol_text,
    runs_text,
    statistics_text,
)
from tte.platform.report.evidence import Evidence, gather

DOC = REPO_ROOT / "docs" / "results.md"
BLOCK = re.compile(r"(<!-- BEGIN generated: (?P<name>[\w-]+) -->\n)(?P<body>.*?)"
                   r"(<!-- END generated: (?P=name) -->)", re.S)


def _summary(spec: Mapping, ev: Evidence, outcomes: Mapping[str, list[Outcome]],
             out: Path) -> str:
    lines = ["| part | runs here (paper) | β = 1 for (paper) | learner |", "|---|---|---|---|"]
    for claim in spec["claims"]:
        if (text := runs_text(ev, claim, outcomes[claim["id"]], cells=True)) is not None:
            lines.append(f"| {claim['id']}. {claim['title']} | {text} |")
    runs = list({(r.name, r.parent_run): r for d in ev.sweeps.values() for r in d.runs}.values())
    earlier = sum(1 for r in runs if r.get("actor_critic") == "none")
    traced = sum(1 for r in runs if r.provenance.get("commit"))
    lines += ["", f"Of the {len(runs)} archived trials these parts draw on, {earlier} recorded no "
                  f"learner options (the earlier learner, below) and {traced} carry their "
                  "provenance (commit, CPU, start and end).", ""]
    lines += ["| # | claim | paper | measured | verdict |", "|---|---|---|---|---|"]
    for claim in spec["claims"]:
        tests = outcomes[claim["id"]]
        verdicts = " · ".join(f"*{o.verdict}* ({o.name})" for o in tests)
        key = key_outcome(claim, tests)
        lines.append(f"| {claim['id']} | {claim['title']} | {claim['paper']} | "
                     f"{key.measured} | {verdicts} |")
    lines.append("")
    p = pooled.pooled_scores(ev, spec["pooled"])
    if p is not None:
        pooled.plot_profile(p, out)
        lines += [f"Pooled over {len(p.tasks)} tasks ({'; '.join(p.tasks)}): each seed's last "
                  "evaluation return over the expert's score on its task, "
                  f"{p.seeds} seed{'s' if p.seeds != 1 else ''} of each method on each task "
                  "(the first ones: rliable pools as many runs per task), each method's line of "
                  "the same learner as Ours where there is one (P(> X): the chance that a run "
                  "of the row's method scores higher than one of X on the same task):",
                  "", *pooled.pooled_table(p), "",
                  "![performance profile](../results/report/profile.png)", ""]
    return "\n".join(lines)


def _compute(spec: Mapping, ev: Evidence) -> str:
    machines = spec["compute"]["machines"]
    costs = {n: compute.cost_of(d) for n, d in ev.sweeps.items()}
    lines = ["| sweep | trials | real steps | trial-hours | real steps/s per trial (median) |",
             "|---|---|---|---|---|"]
    for c in costs.values():
        untimed = f" ({c.untimed} without a wall time)" if c.untimed else ""
        lines.append(f"| {c.sweep} | {c.trials} | {c.steps:,.0f} | {c.trial_hours:.1f}{untimed} | "
                     f"{c.steps_per_s:.1f} |")
    runs = [r for d in ev.sweeps.values() for r in d.runs]
    entries = [e if isinstance(e, dict) else {"sweep": e} for e in spec["compute"]["sweeps"]]
    protocols = [compute.protocol_of(e["sweep"], runs, {k: v for k, v in e.items() if k != "sweep"})
                 for e in entries if e["sweep"] in costs]
    head = " | ".join(m["name"] for m in machines.values())
    lines += ["", f"| the paper's protocol | trials × steps | finished here with that setting | "
                  f"steps/s used (the current learner's where it ran) | {head} |",
              "|---|---|---|---|" + "---|" * len(machines)]
    lines += ["| " + " | ".join(row) + " |"
              for row in compute.projection_rows(protocols, costs, machines)]
    if (bench := ev.root / "bench.json").is_file():
        doc = json.loads(bench.read_text())
        lines += ["", f"`make bench-learner` ({doc.get('env')}, round-robin on one busy machine: "
                      "the ratios within one run count):", "",
                  *compute.bench_rows(doc)]
    return "\n".join(lines) + "\n"


def blocks(spec: Mapping, ev: Evidence, out: Path | None = None) -> dict[str, str]:
    """Every generated block's markdown, by name; the profile figure and ``verdicts.json``
    go to ``out`` (default ``<results>/report``)."""
    out = out or ev.root / "report"
    outcomes = {c["id"]: run_tests(ev, c) for c in spec["claims"]}
    ablations = {a["id"]: run_tests(ev, a) for a in spec.get("ablations", [])}
    makers: dict[str, Callable[[], str]] = {
        "summary": lambda: _summary(spec, ev, outcomes, out),
        "experts": lambda: experts_table(ev, spec["claims"]),
        "learner": lambda: learner_table(ev),
        "protocol": lambda: protocol_text(ev),
        "statistics": statistics_text,
        "claims": lambda: "\n".join(claim_section(ev, c, outcomes[c["id"]])
                                    for c in spec["claims"]),
        "ablations": lambda: "\n".join(claim_section(ev, a, ablations[a["id"]])
                                       for a in spec.get("ablations", [])),
        "compute": lambda: _compute(spec, ev),
    }
    texts = {name: make() for name, make in makers.items()}
    _write_verdicts(out / "verdicts.json", spec, outcomes, ablations)
    return texts


def _write_verdicts(path: Path, spec: Mapping, outcomes: Mapping[str, list[Outcome]],
                    ablations: Mapping[str, list[Outcome]]) -> None:
    def entries(items: list[Mapping], found: Mapping[str, list[Outcome]]) -> list[dict]:
        return [{"id": c["id"], "title": c["title"],
                 "tests": [{"name": o.name, "verdict": o.verdict, "measured": o.measured}
                           for o in found[c["id"]]]} for c in items]

    doc = {"verdicts": list(VERDICTS), "claims": entries(spec["claims"], outcomes),
           "ablations": entries(spec.get("ablations", []), ablations)}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")


def fill(text: str, generated: Mapping[str, str]) -> str:
    """``text`` with every generated block's body replaced; unknown blocks are an error."""
    def body(m: re.Match) -> str:
        name = m.group("name")
        if name not in generated:
            raise KeyError(f"docs/results.md has a block {name!r} the report does not generate")
        return f"{m.group(1)}{generated[name].rstrip()}\n{m.group(4)}"

    return BLOCK.sub(body, text)


def render(doc: Path = DOC, root: Path = RESULTS_DIR, claims_file: Path = CLAIMS_FILE,
           out: Path | None = None) -> str:
    """``doc`` with its generated blocks computed from ``root``; side outputs to ``out``."""
    spec = yaml.safe_load(claims_file.read_text())
    ev = gather([*spec["claims"], *spec.get("ablations", [])], root)
    return fill(doc.read_text(), blocks(spec, ev, out))


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tte.platform.report.document",
                                description="regenerate the numbers of docs/results.md")
    p.add_argument("--check", action="store_true", help="exit 1 if docs/results.md is out of date")
    args = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    if args.check:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            new = render(out=Path(tmp))
        if new != DOC.read_text():
            print("docs/results.md is out of date: run `make report`", file=sys.stderr)
            return 1
        return 0
    DOC.write_text(render())
    print(DOC)
    return 0


if __name__ == "__main__":
    sys.exit(main())
