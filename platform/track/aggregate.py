"""The sweep's parent run as the comparison a user opens first.

Per line of the sweep's figures (a method label: ``Ours``, ``TD3``, ``Ours_M``, ...), the
median, min and max evaluation return over its trials at each step of the evaluation grid,
logged on the parent run as ``eval_return_median/<label>``, ``eval_return_seed_min/<label>``
and ``eval_return_seed_max/<label>`` (so that MLflow, which sorts its chart sections by
name, shows the medians first), stepped on real env steps, and logged again as each trial
reports the step (MLflow keeps the latest value of a step).  The experiment's description
says how to compare the child runs, and its kind opens MLflow's machine-learning view.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping
from typing import Any

EVAL_KEY = "tte/eval_return_mean"
STATS = ("median", "min", "max")
PREFIX = {"median": "eval_return_median", "min": "eval_return_seed_min",
          "max": "eval_return_seed_max"}
EXPERIMENT_KIND = ("mlflow.experimentKind", "custom_model_development")
_INVALID = re.compile(r"[^\w.\- ]+")


def metric_key(stat: str, label: str) -> str:
    """``eval_return_median/Ours_M``: one chart per line; characters MLflow does not accept
    in a metric name (brackets, parentheses, slashes) become spaces."""
    name = " ".join(_INVALID.sub(" ", label).split())
    return f"{PREFIX[stat]}/{name}"


class MethodAggregate:
    """The per-line aggregates of one sweep, fed with each trial's new evaluations."""

    def __init__(self, plot: Mapping[str, Any] | None = None) -> None:
        plot = plot or {}
        self.lines = list(plot.get("lines", ["method"]))
        self.labels = dict(plot.get("labels", {}))
        self.method_labels = dict(plot.get("method_labels", {}))
        self._values: dict[str, dict[float, dict[str, float]]] = {}  # label -> step -> trial

    @classmethod
    def from_tags(cls, tags: Mapping[str, str]) -> MethodAggregate:
        """From the parent run's ``tte.plot`` tag (how the sweep's figures group trials)."""
        return cls(json.loads(tags.get("tte.plot", "{}") or "{}"))

    def label(self, params: Mapping[str, str]) -> str:
        from tte.platform.report.data import RunData
        from tte.platform.report.group import line_label

        run = RunData(dict(params), ([], []), ([], []))
        return line_label(run, self.lines, self.labels, self.method_labels)

    def add(self, trial: str, params: Mapping[str, str],
            points: Iterable[tuple[float, float]]) -> list[tuple[str, float, int]]:
        """Record ``trial``'s evaluations ``(real env steps, return)``; returns the parent
        metrics ``(key, value, step)`` of every grid step they changed."""
        interval = float(params.get("eval_interval", 0) or 0)
        label = self.label(params)
        steps = self._values.setdefault(label, {})
        touched = []
        for step, value in points:
            grid = float(round(step / interval) * interval) if interval > 0 else float(step)
            steps.setdefault(grid, {})[trial] = float(value)
            touched.append(grid)
        return [m for grid in sorted(set(touched)) for m in self.metrics_at(label, grid)]

    def metrics_at(self, label: str, step: float) -> list[tuple[str, float, int]]:
        import numpy as np

        values = np.asarray(list(self._values[label][step].values()), dtype=np.float64)
        agg = {"median": float(np.median(values)), "min": float(values.min()),
               "max": float(values.max())}
        return [(metric_key(s, label), agg[s], int(step)) for s in STATS]


def from_store(client: Any, tracking_uri: str | None, parent_run_id: str, experiment_id: str,
               aggregate: MethodAggregate) -> int:
    """Feed ``aggregate`` with the evaluations the store already holds for the parent's
    trials (a resumed sweep); logs nothing; returns how many trials it read."""
    from tte.platform.track.read import child_runs, metric_curve

    children = child_runs(parent_run_id, experiment_id, tracking_uri)
    for run in children:
        steps, values = metric_curve(run.info.run_id, EVAL_KEY, mlflow_client=client)
        trial = run.data.tags.get("tte.trial_id", run.info.run_id)
        aggregate.add(trial, run.data.params, zip(steps, values, strict=True))
    return len(children)


def start(client: Any, tracking_uri: str | None, experiment_id: str, sweep: str,
          parent_run_id: str, parent_tags: Mapping[str, str]) -> MethodAggregate:
    """At a sweep's (re)start: describe the experiment, and the aggregate of the parent's
    trials so far."""
    describe_experiment(client, experiment_id, sweep)
    aggregate = MethodAggregate.from_tags(parent_tags)
    from_store(client, tracking_uri, parent_run_id, experiment_id, aggregate)
    return aggregate


def artifact_location(tracking_uri: str, sweep: str) -> str | None:
    """Where a new experiment of a local store keeps artifacts (``runs/mlartifacts/<sweep>``,
    where ``tte mlflow-ui`` serves them; None: the server's default, for a remote store)."""
    if not tracking_uri.startswith(("sqlite:", "file:")) and "://" in tracking_uri:
        return None
    from tte.platform.locations import runs_artifacts_dir

    return (runs_artifacts_dir() / sweep).as_uri()


def description(sweep: str) -> str:
    """The experiment's description: where the comparison is, and how to compare trials."""
    return (
        f"Sweep `{sweep}`: compare the methods in the chart view (the parent run's "
        "`eval_return_median/<method>`), or open the parent run's *Model metrics*; every "
        "trial is a child run.\n\n"
        "**Compare the methods:** open the parent run (the top row of the Runs table) and "
        "its *Model metrics* tab: `eval_return_median/<method>` is the median evaluation "
        "return of that method's trials (the policy alone, no expert) against real env "
        "steps, with `eval_return_seed_min/...` and `eval_return_seed_max/...` below; its "
        "*Artifacts* hold the sweep's figures and summary table (written by `tte plot`).\n\n"
        "**Compare trials:** expand the parent run, select child runs, choose *Group by* → "
        "`params.method` (or `params.expert`, `params.seed`) and open *Chart view*: "
        "`tte/eval_return_mean` per group, stepped on real env steps.")


def describe_experiment(client: Any, experiment_id: str, sweep: str) -> None:
    """Set the experiment's description and open it in MLflow's machine-learning view."""
    client.set_experiment_tag(experiment_id, "mlflow.note.content", description(sweep))
    client.set_experiment_tag(experiment_id, *EXPERIMENT_KIND)


def log_artifacts(run_id: str, paths: Iterable[Any], tracking_uri: str | None = None,
                  artifact_path: str = "report") -> int:
    """Attach files (figures, ``summary.md``, ``curves.csv``) to a run; returns how many."""
    from tte.platform.track.store import client

    c = client(tracking_uri)
    n = 0
    for path in paths:
        c.log_artifact(run_id, str(path), artifact_path=artifact_path)
        n += 1
    return n
