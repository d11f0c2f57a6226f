"""The Tune trainables of a sweep: the learner (:class:`TTETrainable`) and a synthetic
stand-in (:class:`SyntheticTrainable`, ``tte sweep --dry-run``).

Both read their grid point from ``config["tte"]`` (:func:`tte.platform.run.grid.point_config`),
report the ``tte/...`` result keys of docs/interfaces.md plus which attempt this is
(``tte/attempt``, ``tte/restored_at_steps``: see :func:`tte.platform.track.read.metric_curve`),
and stop at ``tte/real_env_steps >= steps``.  A seed pack's trial (``config["tte"]["members"]``)
trains its members together and reports each member's dict in ``result["tte_pack"]``
(:mod:`tte.platform.run.pack_results`); it stops once every running member has run ``steps``.

A :class:`~tte.algorithms.faults.TrialFault` (a non-finite env or loss, a failing expert)
is not retried: a retry from the checkpoint would repeat it.  The trainable writes its
one line to :data:`FAULT_FILE` in the trial's directory, and a retry in the same run
raises it again at its first step, building nothing; the runner deletes these files when a
run (re)starts, so a ``--resume`` after a fix runs the trial again.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

from ray import tune
from ray.tune.result import AUTO_RESULT_KEYS

from tte.algorithms import faults, methods
from tte.algorithms.faults import TrialFault
from tte.platform.run.pack_results import all_failed_message, member_seeds, pack_result
from tte.platform.run.tune_compat import is_placeholder
from tte.platform.track.store import MEMBER_RUNNING, PACK_KEY

FAULT_FILE = "tte_fault.txt"  # a trial's fault in this run (see the module docstring)

_TUNE_KEYS = frozenset(AUTO_RESULT_KEYS) | {
    "done", "time_this_iter_s", "timesteps_this_iter", "episodes_this_iter", "trial_id",
    "experiment_tag", "should_checkpoint", "perf"}


class TTETrainable(tune.Trainable):
    """One grid point: ``tte.algorithms.build_config(...)`` built and trained step by step.

    ``config["tte"]`` is the point (see :func:`tte.platform.run.grid.point_config`).  Each
    ``step()`` is one ``algo.train()`` (``steps_per_iteration`` real env steps); checkpoints
    are the Algorithm's own (replay buffer included; a pack's: every member's).  A pack
    builds one Algorithm with ``build_config(..., member_seeds=[...])``.
    """

    def setup(self, config: dict[str, Any]) -> None:
        import torch

        torch.set_num_threads(1)
        from tte.algorithms import build_config

        p = check_resolved(config["tte"])
        self.total_steps = int(p["steps"])
        self.attempt = {"attempt": time.time(), "restored_at_steps": 0}  # see read.metric_curve
        self.algo: Any = None
        self._fault_file = fault_file(self)
        self._fault = read_fault(self._fault_file)
        if self._fault is not None:  # failed in this run: step() raises it again
            return
        kwargs: dict[str, Any] = dict(
            seed=p["seed"], beta_horizon=p["beta_horizon"], beta_schedule=p["beta_schedule"],
            beta_kwargs=p["beta_kwargs"] or None, eval_interval=p["eval_interval"],
            eval_episodes=p["eval_episodes"], steps_per_iteration=p["steps_per_iteration"],
            **p["overrides"])
        if p["max_skip"] is not None:
            kwargs["max_skip"] = p["max_skip"]
        if p.get("degrade"):  # the degradation sweep: (kind, sigma)
            kwargs["degrade"] = tuple(p["degrade"])
        self.member_seeds = member_seeds(p)
        if self.member_seeds is not None:  # a seed pack: one Algorithm trains every member
            kwargs["member_seeds"] = self.member_seeds
        if p.get("device"):  # a trial with a GPU (--gpus-per-trial)
            kwargs["device"] = p["device"]
        algo_config = build_config(p["method"], p["env"], expert=p["expert"], **kwargs)
        try:  # share the trial's storage: no stray ~/ray_results/<date> directories
            self.algo = algo_config.algo_class(config=algo_config, storage=self._storage)
        except TypeError:
            self.algo = algo_config.build_algo()

    def step(self) -> dict[str, Any]:
        if self._fault is not None:
            raise self._fault
        try:
            result = self.algo.train()
        except TrialFault as exc:
            if self._fault_file is not None:
                self._fault_file.write_text(f"{type(exc).__name__}: {exc}\n")
            raise
        out = {k: v for k, v in result.items() if k not in _TUNE_KEYS | {PACK_KEY}}
        if self.member_seeds is not None:  # every member's dict, and the slowest in "tte"
            members = result.get(PACK_KEY)
            if members is None:  # a pack left with one seed: build_config trains it alone
                members = [{"seed": self.member_seeds[0], "status": MEMBER_RUNNING,
                            "error": None, **result["tte"]}]
            return out | pack_result(members, self.attempt, self.total_steps)
        # which attempt this is (read.final_trajectory drops what abandoned ones logged)
        out["tte"] = {**result["tte"], **self.attempt}
        out["done"] = result["tte"]["real_env_steps"] >= self.total_steps
        return out

    def save_checkpoint(self, checkpoint_dir: str) -> None:
        self.algo.save_checkpoint(checkpoint_dir)

    def load_checkpoint(self, checkpoint: str) -> None:
        if self.algo is None:  # a fault of this run: nothing to restore
            return
        self.algo.load_checkpoint(checkpoint)
        self.attempt["restored_at_steps"] = restored_steps(self.algo.real_steps)

    def cleanup(self) -> None:
        if self.algo is not None:
            self.algo.stop()


def restored_steps(real_steps: Any) -> int:
    """The real env steps a restored attempt continues from: the Algorithm's count, or for
    a pack whose Algorithm counts per member, the most any member has run (a point at or
    below it that an abandoned attempt logged is then dropped for every member)."""
    try:
        return int(real_steps)
    except TypeError:
        return int(max(real_steps))


def fault_file(trainable: tune.Trainable) -> Path | None:
    """Where ``trainable`` records a fault: :data:`FAULT_FILE` in its trial directory, if
    that is on a local (or mounted) filesystem; None otherwise (a fault is then retried)."""
    try:
        trial_dir = Path(trainable._storage.trial_fs_path)
    except (AttributeError, RuntimeError, TypeError):
        return None
    return trial_dir / FAULT_FILE if trial_dir.is_dir() else None


def read_fault(path: Path | None) -> TrialFault | None:
    """The fault recorded in ``path`` (``<class name>: <message>``), as that fault class of
    :mod:`tte.algorithms.faults`; None if there is none."""
    if path is None or not path.is_file():
        return None
    kind, _, message = path.read_text().strip().partition(": ")
    cls = getattr(faults, kind, None)
    if not (isinstance(cls, type) and issubclass(cls, TrialFault)):
        cls, message = TrialFault, f"{kind}: {message}"
    return cls(message)


def check_resolved(trial_config: dict[str, Any]) -> dict[str, Any]:
    """``trial_config`` itself; raises if Tune left a placeholder where an object belongs
    (:func:`tte.platform.run.tune_compat.is_placeholder`: a restored run whose
    ``param_space`` is not given again never swaps them back)."""
    for key, value in trial_config.items():
        if is_placeholder(value):
            raise RuntimeError(f"trial config {key!r} is Tune's unresolved placeholder "
                               f"{value!r}: restore the Tuner with its param_space")
    return trial_config


class _SyntheticSeed:
    """One seed of the synthetic learner: its counters, last evaluation and status."""

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self.steps = 0
        self.episodes = 0
        self.eval_at = math.nan
        self.eval = (math.nan, math.nan, math.nan)
        self.error: str | None = None  # a failed member's one line (it then stops)

    def curve(self, p: dict[str, Any], t: float) -> float:
        # midpoint at 30 % of the budget for the method table's first row, +10 % per row
        mid = (0.3 + 0.1 * methods.order(p["method"])) * p["steps"] * (1 + 0.1 * (self.seed % 3))
        return 500.0 / (1.0 + math.exp(-(t - mid) / (0.08 * p["steps"])))

    def advance(self, p: dict[str, Any]) -> None:
        """One iteration: ``steps_per_iteration`` more real steps, an evaluation on its grid."""
        before = self.steps
        self.steps = min(self.steps + p["steps_per_iteration"], p["steps"])
        self.episodes += 1
        interval = p["eval_interval"]
        if self.steps // interval > before // interval or self.steps >= p["steps"]:
            v = self.curve(p, self.steps)
            self.eval_at, self.eval = self.steps, (v, 0.9 * v, min(500.0, 1.1 * v))

    def result(self, p: dict[str, Any], restores: int) -> dict[str, Any]:
        """The ``result["tte"]`` dict of docs/interfaces.md for this seed."""
        uses_expert = p["expert"] is not None
        frac = 0.6 * math.exp(-3 * self.steps / p["steps"]) if uses_expert else 0.0
        return {
            "real_env_steps": self.steps, "eval_return_mean": self.eval[0],
            "eval_return_min": self.eval[1], "eval_return_max": self.eval[2],
            "eval_at_steps": self.eval_at,
            "train_return_mean": min(500.0, self.curve(p, self.steps) + 300 * frac),
            "expert_fraction": frac, "mean_skip_length": 1 + 3 * frac,
            "beta": 1.0 if uses_expert else 0.0, "expert_fallbacks": 0,
            "expert_latency_ms": 1.0 if uses_expert else math.nan,
            "expert_fallback_rate": 0.0 if uses_expert else math.nan,
            "critic_loss": 1.0 / (1 + self.steps), "actor_loss": -self.steps / p["steps"],
            "skip_loss": math.nan if not uses_expert else 0.5, "episodes": self.episodes,
            "restores": restores,
        }

    def member(self, p: dict[str, Any], restores: int) -> dict[str, Any]:
        """This seed's dict in ``result["tte_pack"]``."""
        status = "running" if self.error is None else "failed"
        return {"seed": self.seed, "status": status, "error": self.error,
                **self.result(p, restores)}

    def state(self) -> dict[str, Any]:
        return {"steps": self.steps, "episodes": self.episodes, "eval_at": self.eval_at,
                "eval": list(self.eval), "error": self.error}

    def load(self, s: dict[str, Any]) -> None:
        self.steps, self.episodes, self.eval_at = s["steps"], s["episodes"], s["eval_at"]
        self.eval, self.error = tuple(s["eval"]), s.get("error")


class SyntheticTrainable(tune.Trainable):
    """A stand-in learner (``tte sweep --dry-run``): no RL, same ``tte/...`` result keys.

    Checks the plumbing (Ray, Tune, checkpoints, MLflow, plots) in seconds.  Its eval
    return follows a seeded logistic curve, faster for methods that use an expert.  A seed
    pack's trial reports ``result["tte_pack"]`` as the learner does.
    Options in ``overrides``: ``synthetic_sleep_s`` (per iteration) and
    ``synthetic_fail_at`` (an iteration) with ``synthetic_fail_marker`` (a file path: the
    trial fails once at that iteration, then the marker exists and it does not again);
    in a pack, ``synthetic_fail_seed`` (a member's seed) fails that member at iteration
    ``synthetic_fail_seed_at`` (default 2; with ``synthetic_fail_marker`` once, as above):
    it keeps its last values and the pack goes on (the trial raises when every member has
    failed).
    """

    def setup(self, config: dict[str, Any]) -> None:
        self.p = check_resolved(config["tte"])
        self.member_seeds = member_seeds(self.p)
        self.seeds = [_SyntheticSeed(s) for s in self.member_seeds or [self.p["seed"]]]
        self.restores = 0
        self.attempt = {"attempt": time.time(), "restored_at_steps": 0}

    def step(self) -> dict[str, Any]:
        p, o = self.p, self.p["overrides"]
        if o.get("synthetic_sleep_s"):
            time.sleep(float(o["synthetic_sleep_s"]))
        fail_at, marker = o.get("synthetic_fail_at"), o.get("synthetic_fail_marker")
        if fail_at is not None and self.iteration + 1 == int(fail_at) and marker \
                and not Path(marker).exists():
            Path(marker).write_text(str(self.seeds[0].steps))
            raise RuntimeError(f"synthetic failure at iteration {fail_at}")
        for seed in self.seeds:
            if seed.error is not None:
                continue
            if self.member_seeds is not None and seed.seed == o.get("synthetic_fail_seed") \
                    and self.iteration + 1 >= int(o.get("synthetic_fail_seed_at", 2)) \
                    and not (marker and Path(marker).exists()):
                seed.error = f"RuntimeError: synthetic failure of seed {seed.seed}"
                if marker:
                    Path(marker).write_text(str(seed.steps))
                continue
            seed.advance(p)
        if self.member_seeds is None:
            (only,) = self.seeds
            return {"tte": {**only.result(p, self.restores), **self.attempt},
                    "done": only.steps >= p["steps"]}
        members = [seed.member(p, self.restores) for seed in self.seeds]
        if all(seed.error is not None for seed in self.seeds):
            raise RuntimeError(all_failed_message(members))
        return pack_result(members, self.attempt, p["steps"])

    def save_checkpoint(self, checkpoint_dir: str) -> None:
        if self.member_seeds is None:
            state = {**self.seeds[0].state(), "restores": self.restores}
        else:
            state = {"members": [seed.state() for seed in self.seeds], "restores": self.restores}
        Path(checkpoint_dir, "state.json").write_text(json.dumps(state))

    def load_checkpoint(self, checkpoint: str) -> None:
        s = json.loads(Path(checkpoint, "state.json").read_text())
        for seed, state in zip(self.seeds, s.get("members", [s]), strict=True):
            seed.load(state)
        self.restores = s["restores"] + 1
        self.attempt["restored_at_steps"] = max(seed.steps for seed in self.seeds)
