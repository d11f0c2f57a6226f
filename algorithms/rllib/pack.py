"""A pack: K members of one configuration, different seeds, trained in lockstep in one trial.

``build_config(..., member_seeds=[s_0, ..., s_{K-1}])`` with K > 1 makes the ``TTE`` algorithm
run a :class:`Pack` instead of its single-seed loop.  Member ``k`` is what a single-seed trial
with seed ``s_k`` is: its skip env (from the trial's ``SkipEnvSettings``, first reset with
``s_k``: its own env seed, β draws and uniform warm-up), its ``SkipReplayBuffer`` (seed
``s_k``), its networks (built as that trial's learner builds them, after
``torch.manual_seed(s_k)``), its torch RNG stream (the global RNG's state right after that
build, now a generator of its own), its evaluation env and seeds (``10_000 + 1000 s_k``).
Nothing is shared but the batched forward and the batched update
(:mod:`tte.algorithms.population`, :mod:`tte.algorithms.population_update`).  A method that
needs the expert at deployment (residual RL) evaluates each member with its own clean
expert, as its single-seed trial does (:meth:`ExpertGuidance.deployed_policy`).  IBRL's
members choose between their proposals with their own target critics
(:meth:`~tte.algorithms.population.Population.member_target_q`) and each evaluates its
hybrid with its own clean expert after every evaluation.  JSRL's members each measure their
own H0 and run their own curriculum (each member's ``ExpertGuidance``, its combined policy
evaluated every ``jsrl_eval_interval`` of its own real steps).

Lockstep: every loop step, each live member that is not more than J − 1 real steps ahead of
the slowest takes one skip decision (one batched forward for all; the members' expert asks
of each inner step in one call per distinct expert, :mod:`tte.algorithms.lockstep`, and
members share one expert where ``share_expert`` says so), its inner transitions go
to its buffer, and it owes ``updates_per_step`` updates per new real step (after
``learning_starts``), as a single-seed trial does.  Then the pack runs as many batched
updates as every stepping member owes; what a member owes beyond that waits (at most about
2J updates) and is paid, masked to the members that owe it, before any member's evaluation
and at the end of every iteration.  So at every evaluation and every ``train()`` result a
member has taken exactly the updates a single-seed trial at the same real step has taken
(a single-seed trial with ``sample_chunk=1``; with the default chunk of 8 decisions it is
the same count, applied a few decisions later).

A member whose env (or expert, or evaluation) raises, or whose loss becomes non-finite, is
ended alone: it keeps its last numbers with status ``"failed"`` and a one-line error.  When
every member has failed, the iteration raises :class:`~tte.algorithms.faults.TrialFault`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np
import torch
from ray.rllib.core import DEFAULT_MODULE_ID

from tte.algorithms.buffer import SkipReplayBuffer
from tte.algorithms.evaluation import evaluate_policy
from tte.algorithms.expert_calls import REASONS
from tte.algorithms.faults import TrialFault, one_line
from tte.algorithms.ibrl import choose
from tte.algorithms.lockstep import Lockstep, pack_experts
from tte.algorithms.population import Population
from tte.algorithms.population_update import MemberLossError, PopulationLearner, UpdateSettings
from tte.algorithms.rllib.guidance import ExpertGuidance
from tte.algorithms.settings import (
    SkipEnvSettings,
    make_base_env,
    make_noisy_eval_env,
    make_skip_env,
)
from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper, unit_action_env

#: result["tte"] key of each fallback reason's lifetime count (as the single-seed trial's)
FALLBACK_KEYS = {"unavailable": "expert_unavailable", "timeout": "expert_timeouts",
                 "error": "expert_errors", "invalid": "expert_invalid_actions"}
NO_EVAL = {"eval_return_mean": math.nan, "eval_return_min": math.nan,
           "eval_return_max": math.nan, "eval_at_steps": -1}
LOSS_KEYS = {"critic": "critic_loss", "actor": "actor_loss", "skip_critic": "skip_loss"}


@dataclass
class Member:
    """One member's env, buffer, evaluation and lifetime counters (a single-seed trial's)."""

    seed: int
    env: SkipMDPWrapper
    buffer: SkipReplayBuffer
    eval_env: Any
    label: str  # "env <env>, expert <expert>" for error lines
    noisy_eval_env: Any = None  # an obs_noise trial's noisy env, evaluated beside the clean one
    guidance: Any = None  # its ExpertGuidance: what its evaluation deploys (residual RL: + expert)
    status: str = "running"
    error: str | None = None
    obs: np.ndarray | None = None
    first_reset: bool = True
    real_steps: int = 0
    episodes: int = 0
    expert_fallbacks: int = 0
    fallbacks: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))
    dropped_episodes: int = 0
    update_debt: float = 0.0
    next_eval: int = 0
    last_eval: dict[str, float] = field(default_factory=lambda: dict(NO_EVAL))
    losses: dict[str, float] = field(default_factory=lambda: dict.fromkeys(LOSS_KEYS.values(), math.nan))
    # this iteration's
    evaluations: list[dict] = field(default_factory=list)
    it: dict[str, Any] = field(default_factory=dict)

    @property
    def running(self) -> bool:
        return self.status == "running"

    @property
    def eval_seed(self) -> int:
        """The first seed of its evaluation episodes (its single-seed trial's)."""
        return 10_000 + 1000 * self.seed

    COUNTERS = ("real_steps", "episodes", "expert_fallbacks", "fallbacks", "dropped_episodes",
                "update_debt", "next_eval", "last_eval", "losses", "status", "error")


def build_member_modules(config: Any, spaces: tuple, seeds: list[int]) -> tuple[list, list]:
    """Each seed's learner module as its single-seed trial builds it, and the torch RNG
    state that trial's global RNG is in right after (as each member's generator)."""
    spec = config.get_rl_module_spec(spaces={DEFAULT_MODULE_ID: spaces}, inference_only=False)
    modules, generators = [], []
    saved = torch.get_rng_state()
    for seed in seeds:
        torch.manual_seed(seed)  # what RLlib's Learner does before it builds its module
        module = spec.build()
        module.make_target_networks()
        gen = torch.Generator()
        gen.set_state(torch.get_rng_state())
        modules.append(module)
        generators.append(gen)
    torch.set_rng_state(saved)
    return modules, generators


def member_settings(settings: SkipEnvSettings, seed: int) -> SkipEnvSettings:
    """The skip env settings of the member with ``seed``: a degraded expert's bias and
    observation noise are drawn from the member's own seed, as its single-seed trial's are."""
    d = settings.degradation
    if d is None:
        return settings
    return dataclasses.replace(settings, degradation=dataclasses.replace(d, seed=int(seed)))


def noisy_eval_env(settings: SkipEnvSettings) -> Any:
    """An ``obs_noise`` member's noisy evaluation env in ``[-1, 1]`` actions, else None."""
    noisy = make_noisy_eval_env(settings)
    return unit_action_env(noisy) if noisy is not None else None


class Pack:
    """K members in lockstep; :meth:`train_iteration` is one ``train()`` of the trial."""

    def __init__(self, config: Any, spaces: tuple) -> None:
        self.config = cfg = config
        self.seeds = [int(s) for s in cfg.member_seeds]
        obs_space, act_space = spaces
        self.max_skip = int(act_space[1].n)
        settings = cfg.skip_env_settings
        self._beta = settings.beta()
        self._drop_nonfinite = settings.drop_nonfinite_episodes
        env_name = settings.env if isinstance(settings.env, str) else getattr(settings.env, "__name__", "env")
        expert = getattr(settings.expert, "name", None) or type(settings.expert).__name__
        label = f"env {env_name}, expert {expert if settings.expert is not None else 'none'}"
        try:
            experts = pack_experts(settings.expert, len(self.seeds), settings.share_expert)
        except Exception:  # noqa: BLE001 - not built here: each member meets it on its own
            experts = [settings.expert] * len(self.seeds)
        own = [member_settings(settings, s) for s in self.seeds]
        self.members = [
            Member(seed=s, env=make_skip_env(replace(ms, expert=e)), label=label,
                   buffer=SkipReplayBuffer(cfg.buffer_capacity, obs_space.shape[0], act_space[0].shape[0],
                                           self.max_skip, cfg.gamma, with_labels=cfg.imitation,
                                           terminal_subskips=cfg.terminal_subskips,
                                           with_expert_actions=cfg.records_expert_actions, seed=s),
                   eval_env=unit_action_env(make_base_env(settings.env, settings.env_kwargs)),
                   noisy_eval_env=noisy_eval_env(ms))
            for s, ms, e in zip(self.seeds, own, experts, strict=True)]
        for m, ms in zip(self.members, own, strict=True):
            m.guidance = ExpertGuidance(cfg, m.eval_env, m.eval_seed, ms)
        self.lockstep = Lockstep([m.env for m in self.members])
        modules, generators = build_member_modules(cfg, spaces, self.seeds)
        mc = cfg.model_config
        pop = Population(modules, self.seeds, generators=generators,
                         exploration_noise=mc.get("exploration_noise", 0.1),
                         skip_epsilon=mc.get("skip_epsilon", 0.1), device=cfg.learner_device)
        self.learner = PopulationLearner(pop, UpdateSettings.of(cfg), cfg.member_group_size)
        if cfg.expert_target:  # IBRL: each member's env asks its own target critic
            for k, m in enumerate(self.members):
                m.env.proposal_scorer = partial(choose, pop.member_target_q(k))
        self.obs_dim = int(obs_space.shape[0])

    @property
    def pop(self) -> Population:
        return self.learner.pop

    # -- one iteration -------------------------------------------------------------
    def train_iteration(self) -> None:
        steps = self.config.steps_per_iteration
        targets = [m.real_steps + steps for m in self.members]
        for k, m in enumerate(self.members):
            m.env.real_steps = m.real_steps
            m.evaluations, m.it = [], {"steps": 0, "expert_steps": 0, "decisions": 0, "returns": []}
            self._guide(k)
        while True:
            acting = [k for k, m in enumerate(self.members) if m.running and m.real_steps < targets[k]]
            if not acting:
                break
            if any(self._due(self.members[k]) for k in acting):
                self._curriculum_due()
                self._evaluate_due()
                continue
            lo = min(self.members[k].real_steps for k in acting)
            movers = [k for k in acting if self.members[k].real_steps < lo + self.max_skip]
            self._decide(movers)
            owed = [int(self.members[k].update_debt) for k in movers if self.members[k].running]
            self._learn(min(owed, default=0))
        self._curriculum_due()
        self._evaluate_due()
        if not any(m.running for m in self.members):
            raise TrialFault("every member of the pack failed: "
                             + "; ".join(m.error or "" for m in self.members))

    @staticmethod
    def _due(m: Member) -> bool:
        """An evaluation (or JSRL's curriculum evaluation) of ``m`` is due."""
        return m.real_steps >= m.next_eval or m.real_steps >= m.guidance.next_curriculum_step

    def _guide(self, k: int) -> None:
        """JSRL: member ``k``'s H0 (measured once) and its env's current expert horizon."""
        m = self.members[k]
        if not (m.running and m.guidance.jump_start):
            return
        try:
            m.guidance.measure_horizon()
        except Exception as exc:  # noqa: BLE001 - the member's expert or env
            self._fail(k, exc)
            return
        m.env.set_guide(*m.guidance.guide())

    def _curriculum_due(self) -> None:
        """JSRL: each member whose curriculum evaluation is due evaluates its combined policy
        (after the updates it owes) and, where ``h`` moved, its env takes the new ``h``."""
        due = [k for k, m in enumerate(self.members)
               if m.running and m.real_steps >= m.guidance.next_curriculum_step]
        if not due:
            return
        self._flush()
        for k in due:
            m = self.members[k]
            if not m.running:  # its last updates ended it
                continue
            try:
                moved = m.guidance.evaluate_curriculum(self.pop.member_actor(k), m.real_steps)
            except Exception as exc:  # noqa: BLE001 - the member's expert or env
                self._fail(k, exc)
                continue
            if moved:
                m.env.set_guide(*m.guidance.guide())

    def _fail(self, k: int, exc: BaseException) -> None:
        m = self.members[k]
        m.status = "failed"
        m.error = f"member seed {m.seed} ({m.label}): {one_line(exc)}"
        self.pop.active[k] = False

    def _decide(self, movers: list[int]) -> None:
        """One skip decision of every member in ``movers`` (one batched forward)."""
        obs = np.zeros((self.pop.size, 1, self.obs_dim), np.float32)
        for k in movers:
            m = self.members[k]
            try:
                if m.obs is None:
                    m.obs, _ = m.env.reset(seed=m.seed if m.first_reset else None)
                    m.first_reset = False
            except Exception as exc:  # noqa: BLE001 - the member's env: it ends that member
                self._fail(k, exc)
                continue
            obs[k, 0] = m.obs
        a, j = self.pop.act(torch.from_numpy(obs))
        outcomes = self.lockstep.step({k: (a[k, 0].numpy(), int(j[k, 0])) for k in movers
                                       if self.members[k].running})
        for k, outcome in outcomes.items():
            m = self.members[k]
            if isinstance(outcome, BaseException):  # the member's env or expert
                self._fail(k, outcome)
                continue
            next_obs, _, terminated, truncated, info = outcome
            m.obs = None if (terminated or truncated) else next_obs
            n_new = self._ingest(m, info)
            m.real_steps += n_new
            if m.real_steps >= self.config.learning_starts:
                m.update_debt += n_new * self.config.updates_per_step

    @staticmethod
    def _ingest(m: Member, info: dict) -> int:
        """The decision's inner transitions into the member's buffer (``TTE._ingest``)."""
        skip = info[SKIP_INFO_KEY]
        n = m.buffer.add_skip(skip)
        m.it["steps"] += n
        m.it["decisions"] += 1
        m.it["expert_steps"] += int(skip.by_expert.sum())
        if info.get("tte_fallbacks"):
            m.expert_fallbacks += int(info["tte_fallbacks"])
            for reason, count in info.get("tte_fallback_reasons", {}).items():
                m.fallbacks[reason] += count
        m.dropped_episodes += int(info.get("tte_dropped_episodes", 0))
        if "tte_episode_return" in info:
            m.it["returns"].append(float(info["tte_episode_return"]))
            m.episodes += 1
        return n

    # -- learning ------------------------------------------------------------------
    def _learn(self, rounds: int) -> None:
        """``rounds`` batched updates; a member takes part while it owes an update."""
        for _ in range(rounds):
            owes = torch.tensor([m.running and m.update_debt >= 1 for m in self.members])
            if not owes.any():
                return
            self._update(owes)
            for k, m in enumerate(self.members):
                if owes[k] and m.running:
                    m.update_debt -= 1

    def _flush(self) -> None:
        """Every update any member still owes (masked to the members that owe it)."""
        self._learn(max((int(m.update_debt) for m in self.members if m.running), default=0))

    def _update(self, mask: torch.Tensor) -> None:
        B = self.config.train_batch_size_per_learner
        cols: list[dict[str, np.ndarray] | None] = [
            m.buffer.sample(B) if mask[k] else None for k, m in enumerate(self.members)]
        like = next(c for c in cols if c is not None)  # a member out of the round: placeholder rows
        batch = {key: torch.from_numpy(np.stack([c[key] if c is not None and key in c else like[key]
                                                 for c in cols]))
                 for key in like}
        while True:
            try:
                losses = self.learner.update(batch, mask)
                break
            except MemberLossError as exc:  # ends that member; the others take this update
                m = self.members[exc.member]
                self._fail(exc.member, type(exc)(f"{exc}, at real env step {m.real_steps}", exc.member))
        for name, per in losses.items():
            for k, m in enumerate(self.members):
                if not math.isnan(float(per[k])):
                    m.losses[LOSS_KEYS[name]] = float(per[k])

    # -- evaluation of each member's low-level policy alone ----------------------------
    def _evaluate_due(self) -> None:
        due = [k for k, m in enumerate(self.members) if m.running and m.real_steps >= m.next_eval]
        if not due:
            return
        self._flush()
        for k in due:
            m = self.members[k]
            if not m.running:
                continue
            try:
                actor = self.pop.member_actor(k)
                policy = m.guidance.deployed_policy(actor)
                returns = evaluate_policy(policy, m.eval_env, self.config.eval_episodes,
                                          m.eval_seed, self._drop_nonfinite)
                noisy = None if m.noisy_eval_env is None else evaluate_policy(
                    policy, m.noisy_eval_env, self.config.eval_episodes,
                    m.eval_seed, self._drop_nonfinite)
                hybrid = (m.guidance.hybrid_evaluation(actor, self.pop.member_target_q(k))
                          if self.config.expert_target else {})  # IBRL's, with the clean expert
            except Exception as exc:  # noqa: BLE001 - the member's evaluation env
                self._fail(k, exc)
                continue
            kept = returns[~np.isnan(returns)]
            m.last_eval = {"eval_return_mean": float(kept.mean()) if kept.size else math.nan,
                           "eval_return_min": float(kept.min()) if kept.size else math.nan,
                           "eval_return_max": float(kept.max()) if kept.size else math.nan,
                           "eval_at_steps": m.real_steps}
            if noisy is not None:  # the reported score stays the clean env's
                m.last_eval["eval_noisy_return_mean"] = float(np.nanmean(noisy))
            m.last_eval |= hybrid
            m.evaluations.append(dict(m.last_eval))
            interval = self.config.eval_interval
            m.next_eval = (m.real_steps // interval + 1) * interval

    # -- results -------------------------------------------------------------------
    def results(self) -> list[dict[str, Any]]:
        """``result["tte_pack"]``: per member, in seed order, ``seed``, ``status``, ``error``
        and exactly the keys a single-seed trial puts in ``result["tte"]``."""
        return [{"seed": m.seed, "status": m.status, "error": m.error, **self._member_result(m)}
                for m in self.members]

    def _member_result(self, m: Member) -> dict[str, Any]:
        it = m.it or {"steps": 0, "expert_steps": 0, "decisions": 0, "returns": []}
        stats = m.env.expert_stats()
        recent = not math.isnan(stats["fallback_rate"])
        return {
            "real_env_steps": m.real_steps,
            **m.last_eval,
            "evaluations": list(m.evaluations),
            "train_return_mean": float(np.mean(it["returns"])) if it["returns"] else math.nan,
            "expert_fraction": it["expert_steps"] / max(it["steps"], 1),
            "mean_skip_length": it["steps"] / max(it["decisions"], 1),
            "expert_latency_ms": stats["latency_ms"] if recent else math.nan,
            "expert_fallback_rate": stats["fallback_rate"] if recent else math.nan,
            "beta": float(self._beta(m.real_steps)),
            "expert_fallbacks": m.expert_fallbacks,
            **{FALLBACK_KEYS[r]: n for r, n in m.fallbacks.items()},
            "dropped_episodes": m.dropped_episodes,
            **m.losses,
            "episodes": m.episodes,
            **m.guidance.metrics(),
        }

    def member_state_dict(self, k: int) -> dict[str, torch.Tensor]:
        """Member ``k``'s module state dict, in the single-seed layout."""
        return self.pop.member_state_dict(k)

    # -- checkpoint ----------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        return {"learner": self.learner.get_state(),
                "members": [{"buffer": m.buffer.get_state(), "guidance": m.guidance.get_state(),
                             **{c: getattr(m, c) for c in Member.COUNTERS}} for m in self.members]}

    def set_state(self, state: dict[str, Any]) -> None:
        self.learner.set_state(state["learner"])
        for m, s in zip(self.members, state["members"], strict=True):
            m.buffer.set_state(s["buffer"])
            m.guidance.set_state(s.get("guidance"))
            for c in Member.COUNTERS:
                setattr(m, c, s[c] if not isinstance(s[c], dict) else dict(s[c]))
            m.obs, m.first_reset = None, True  # a restored trial starts new episodes
