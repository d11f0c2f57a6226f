"""The MLflow tracking callback against Ray's stock ``MLflowLoggerCallback``
(``make bench-tracking``).

Both are fed the same RLlib-shaped results (a few hundred nested metrics per result, a
config of a few hundred keys) on fresh SQLite stores.  Ray's callback logs every config key
as a param and every result key with its own ``log_metric`` call, stepped on iterations;
:class:`tte.platform.track.callback.MLflowTrackingCallback` logs one ``log_batch`` per
result, stepped on real env steps.  Prints seconds per result, store calls per result and
the steps each used as JSON (``--out`` also writes it to a file).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from tte.platform.track.callback import MLflowTrackingCallback
from tte.platform.track.store import TAG_ROLE, client


class _FakeTrial:
    def __init__(self, i: int, config: dict) -> None:
        self.trial_id, self.config, self._name = f"bench_{i:05d}", config, f"trial_{i}"

    def __str__(self) -> str:
        return self._name


def synthetic_result(i: int, n_extra: int = 280) -> dict[str, Any]:
    """A result shaped like an RLlib one: ``n_extra`` nested numeric keys plus ``tte``."""
    steps = (i + 1) * 1000
    rllib = {f"learners/default_policy/m{k:03d}": float(k + i) for k in range(n_extra // 2)}
    rllib.update({f"env_runners/m{k:03d}": float(k * i) for k in range(n_extra - n_extra // 2)})
    res: dict[str, Any] = {
        "training_iteration": i + 1, "time_total_s": float(i),
        "tte": {"real_env_steps": steps, "eval_return_mean": float(i), "eval_return_min": 0.0,
                "eval_return_max": float(2 * i), "eval_at_steps": steps - steps % 5000,
                "train_return_mean": 1.0 * i, "expert_fraction": 0.5, "mean_skip_length": 2.0,
                "beta": 1.0, "expert_fallbacks": 0, "critic_loss": 0.1, "actor_loss": -1.0,
                "skip_loss": 0.2, "episodes": i},
    }
    for k, v in rllib.items():
        a, b = k.split("/", 1)
        res.setdefault(a, {})[b] = v
    return res


def synthetic_config(n_params: int = 300) -> dict[str, Any]:
    """A trial config shaped like an RLlib AlgorithmConfig dict (``n_params`` keys)."""
    cfg: dict[str, Any] = {f"p{k:03d}": k * 0.5 for k in range(n_params - 1)}
    cfg["tte"] = {"params": {"method": "ours", "expert": "mpc", "env": "cartpole",
                             "beta_schedule": "paper", "seed": "0", "scale": "smoke",
                             "steps": "100000"}}
    return cfg


def benchmark(n_results: int = 20, n_trials: int = 2, workdir: str | Path | None = None,
              n_metrics: int = 280, n_params: int = 300) -> dict[str, Any]:
    """Time ``MLflowTrackingCallback`` against Ray's ``MLflowLoggerCallback`` on fresh
    SQLite stores.

    Feeds ``n_trials × n_results`` RLlib-shaped results (``n_metrics`` metrics, configs of
    ``n_params`` keys) to both; returns seconds per result, store calls per result and
    the steps each used.
    """
    import tempfile

    from ray.air.integrations.mlflow import MLflowLoggerCallback

    tmp = Path(workdir or tempfile.mkdtemp(prefix="tte-mlflow-bench-"))
    out: dict[str, Any] = {"n_results": n_results, "n_trials": n_trials,
                           "n_metrics": n_metrics, "n_params": n_params}
    results = [synthetic_result(i, n_metrics) for i in range(n_results)]
    for label in ("tte", "stock"):
        uri = f"sqlite:///{tmp / f'{label}.db'}"
        trials = [_FakeTrial(t, synthetic_config(n_params)) for t in range(n_trials)]
        if label == "tte":
            cb: Any = MLflowTrackingCallback("bench", str(tmp / "exp"), tracking_uri=uri,
                                             trial_services=lambda c: [])
        else:
            cb = MLflowLoggerCallback(tracking_uri=uri, experiment_name="bench")
        cb.setup()
        calls = _count_store_calls(uri)
        t_start = time.perf_counter()
        for t in trials:
            cb.on_trial_start(0, trials, t)
        calls["log"] = 0
        t_setup = time.perf_counter()
        for i, r in enumerate(results):
            for t in trials:
                cb.on_trial_result(i, trials, t, r)
        t_results = time.perf_counter()
        n_calls = calls["log"]
        for t in trials:
            cb.on_trial_complete(0, trials, t)
        n = n_results * n_trials
        c = client(uri)
        exp = c.get_experiment_by_name("bench")
        run = [r for r in c.search_runs([exp.experiment_id])
               if r.data.tags.get(TAG_ROLE) != "parent"][0]
        steps = [m.step for m in c.get_metric_history(run.info.run_id, "tte/eval_return_mean")]
        out[label] = {
            "trial_start_s": (t_setup - t_start) / n_trials,
            "per_result_s": (t_results - t_setup) / n,
            "store_calls_per_result": n_calls / n,
            "eval_steps": steps[:4],
        }
        _uncount_store_calls()
    out["speedup"] = out["stock"]["per_result_s"] / out["tte"]["per_result_s"]
    return out


_PATCHED: list[tuple[Any, str, Any]] = []


def _count_store_calls(uri: str) -> dict[str, int]:
    """Count calls of the SQLite store's metric/batch writers (for :func:`benchmark`)."""
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    counter = {"log": 0}
    for name in ("log_metric", "log_batch", "log_param"):
        orig = getattr(SqlAlchemyStore, name)

        def wrapped(self, *a, _orig=orig, **kw):
            counter["log"] += 1
            return _orig(self, *a, **kw)

        _PATCHED.append((SqlAlchemyStore, name, orig))
        setattr(SqlAlchemyStore, name, wrapped)
    return counter


def _uncount_store_calls() -> None:
    while _PATCHED:
        cls, name, orig = _PATCHED.pop()
        setattr(cls, name, orig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", type=int, default=20, help="results per trial (default 20)")
    p.add_argument("--trials", type=int, default=2, help="trials (default 2)")
    p.add_argument("--metrics", type=int, default=280, help="metrics per result (default 280)")
    p.add_argument("--params", type=int, default=300, help="config keys (default 300)")
    p.add_argument("--out", type=Path, help="also write the JSON here")
    args = p.parse_args(argv)
    out = benchmark(n_results=args.results, n_trials=args.trials, n_metrics=args.metrics,
                    n_params=args.params)
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
