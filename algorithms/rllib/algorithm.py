"""``TTE``: the skip-MDP learner as an RLlib ``Algorithm`` (new API stack).

One ``train()`` call = ``steps_per_iteration`` real env steps: sample a chunk of skip
decisions, explode each into 1-step and (sub-)skip transitions in the replay buffer, then one
gradient update per new real step (after ``learning_starts``), sync the actor to the env
runners, and every ``eval_interval`` real steps evaluate the low-level policy alone (JSRL
also evaluates its combined policy every ``jsrl_eval_interval`` real steps, for its curriculum).

Sampling uses :class:`~tte.algorithms.rllib.env_runner.TTEEnvRunner` (the default); RLlib's
``SingleAgentEnvRunner`` also works (``config.env_runners(env_runner_cls=...)``), slower.
With the runner and the learner in this process (the default, one CPU per trial) the runner
acts with the learner's own module, so there are no weights to sync.

With ``member_seeds`` of K > 1 seeds (``build_config(..., member_seeds=...)``) the trial is a
pack (:mod:`tte.algorithms.rllib.pack`): its K members train in lockstep and each
``train()`` result carries ``result["tte_pack"]``, one dict per member (``seed``, ``status``,
``error`` and the single-seed ``result["tte"]`` keys), with ``result["tte"]`` the first
running member's.  RLlib's env runner and learner group stay built but idle.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any

import numpy as np
import torch
from ray.rllib.algorithms.algorithm import Algorithm
from ray.rllib.core import DEFAULT_MODULE_ID
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch
from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, LEARNER_RESULTS

from tte.algorithms.buffer import SkipReplayBuffer
from tte.algorithms.evaluation import evaluate_policy
from tte.algorithms.expert_calls import REASONS
from tte.algorithms.faults import NonFiniteLossError
from tte.algorithms.networks import Actor
from tte.algorithms.rllib import compat
from tte.algorithms.rllib.config import TTEConfig
from tte.algorithms.rllib.env_runner import TTEEnvRunner
from tte.algorithms.rllib.guidance import ExpertGuidance
from tte.algorithms.rllib.pack import Pack
from tte.algorithms.settings import make_base_env, make_noisy_eval_env
from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper, unit_action_env

STATE_KEY = "tte"
PACK_KEY = "tte_pack"


def _skip_wrappers(env_runner: Any) -> list[SkipMDPWrapper]:
    """The SkipMDPWrapper of an env runner (ours: its env; RLlib's: every sub-env)."""
    env = getattr(env_runner, "env", None)
    if env is None:
        return []
    subs = getattr(env, "envs", None) or getattr(env.unwrapped, "envs", None) or [env]
    found = []
    for e in subs:
        while e is not None and not isinstance(e, SkipMDPWrapper):
            e = getattr(e, "env", None)
        if e is not None:
            found.append(e)
    return found


def _set_real_steps(steps: int, env_runner: Any) -> None:
    for w in _skip_wrappers(env_runner):
        w.real_steps = steps


def _expert_stats(env_runner: Any) -> list[dict[str, float]]:
    return [w.expert_stats() for w in _skip_wrappers(env_runner)]


#: result["tte"] key of each fallback reason's lifetime count (expert_calls.REASONS)
FALLBACK_KEYS = {"unavailable": "expert_unavailable", "timeout": "expert_timeouts",
                 "error": "expert_errors", "invalid": "expert_invalid_actions"}


class TTE(Algorithm):
    """Skip-MDP TD3 (Ours, Ours_O), TempoRL, TD3 and DAgger in one algorithm."""

    @classmethod
    def get_default_config(cls) -> TTEConfig:
        return TTEConfig(algo_class=cls)

    def setup(self, config: TTEConfig) -> None:
        torch.set_num_threads(config.torch_num_threads)
        super().setup(config)
        obs_space, act_space = self.env_runner_group.get_spaces()[DEFAULT_MODULE_ID]
        box, skips = act_space[0], act_space[1]
        self.pack = Pack(config, (obs_space, act_space)) if config.is_pack else None
        self.buffer = SkipReplayBuffer(
            config.buffer_capacity, obs_space.shape[0], box.shape[0], skips.n, config.gamma,
            with_labels=config.imitation, terminal_subskips=config.terminal_subskips,
            with_expert_actions=config.records_expert_actions, seed=config.seed)
        skip_env = config.skip_env_settings
        self._beta = skip_env.beta()
        self._eval_env = unit_action_env(make_base_env(skip_env.env, skip_env.env_kwargs))
        self._eval_seed = 10_000 + 1000 * int(config.seed or 0)
        noisy = make_noisy_eval_env(skip_env)  # obs_noise trials: also evaluated on the noisy env
        self._noisy_eval_env = unit_action_env(noisy) if noisy is not None else None
        self._drop_nonfinite = skip_env.drop_nonfinite_episodes
        self._guidance = ExpertGuidance(config, self._eval_env, self._eval_seed)  # JSRL, IBRL, residual
        self.real_steps = 0
        self.episodes = 0
        self.expert_fallbacks = 0
        self.fallbacks = dict.fromkeys(REASONS, 0)  # lifetime, by reason
        self.dropped_episodes = 0
        self._update_debt = 0.0
        self._next_eval = 0
        self._last_eval = {"eval_return_mean": math.nan, "eval_return_min": math.nan,
                           "eval_return_max": math.nan, "eval_at_steps": -1}
        self._losses = {"critic_loss": math.nan, "actor_loss": math.nan, "skip_critic_loss": math.nan}
        self._acts_with_learner_module = False
        learner = compat.local_learner(self.learner_group)  # None: remote learners
        if isinstance(self.env_runner, TTEEnvRunner) and learner is not None \
                and self.env_runner_group.num_remote_env_runners() == 0:
            self.env_runner.share_module(learner.module[DEFAULT_MODULE_ID])
            self._acts_with_learner_module = True

    # -- one iteration -----------------------------------------------------------
    def training_step(self) -> None:
        if self.pack is not None:
            self.pack.train_iteration()
            return
        cfg = self.config
        self.env_runner_group.foreach_env_runner(partial(_set_real_steps, self.real_steps))
        self._guidance.sync(self)
        target = self.real_steps + cfg.steps_per_iteration
        self._evaluations: list[dict] = []
        it = {"steps": 0, "expert_steps": 0, "decisions": 0, "returns": []}
        while self.real_steps < target:
            if self.real_steps >= self._next_eval:
                self._evaluate()
            until = min(target, self._next_eval, self._guidance.next_curriculum_step)
            n_new = self._ingest(self._sample(int(until) - self.real_steps), it)
            self.real_steps += n_new
            if self.real_steps >= cfg.learning_starts:
                self._update_debt += n_new * cfg.updates_per_step
                n_updates = int(self._update_debt)
                if n_updates > 0:
                    self._update_debt -= n_updates
                    self._learn(n_updates)
            if self.real_steps >= self._guidance.next_curriculum_step:  # JSRL only
                self._guidance.curriculum_step(self, self.actor(), self.real_steps)
            if self.real_steps >= self._next_eval:
                self._evaluate()
        self._iteration_stats = {
            "train_return_mean": float(np.mean(it["returns"])) if it["returns"] else math.nan,
            "expert_fraction": it["expert_steps"] / max(it["steps"], 1),
            "mean_skip_length": it["steps"] / max(it["decisions"], 1),
            **self._expert_call_stats(),
        }

    def _expert_call_stats(self) -> dict[str, float]:
        """The expert's median latency (ms) and recent fallback rate (the worst runner's)."""
        stats = [s for per_runner in self.env_runner_group.foreach_env_runner(_expert_stats)
                 for s in per_runner if not math.isnan(s["fallback_rate"])]
        if not stats:
            return {"expert_latency_ms": math.nan, "expert_fallback_rate": math.nan}
        return {"expert_latency_ms": max(s["latency_ms"] for s in stats),
                "expert_fallback_rate": max(s["fallback_rate"] for s in stats)}

    def _sample(self, max_steps: int) -> list[dict]:
        """One chunk of decisions from every env runner: the skip env's ``info`` of each.

        The local ``TTEEnvRunner`` stops early at ``max_steps`` real steps (the next
        evaluation, JSRL's next curriculum evaluation, or the end of the iteration), so
        evaluations land at most J - 1 steps late.
        """
        if self.env_runner_group.num_remote_env_runners() > 0:
            replies = self.env_runner_group.foreach_env_runner(  # one round trip per runner
                lambda r: (r.sample(), r.get_metrics()), local_env_runner=False)
            chunks = [chunk for chunk, _ in replies]
            runner_metrics = [metrics for _, metrics in replies]
        elif isinstance(self.env_runner, TTEEnvRunner):
            chunks = [self.env_runner.sample(max_steps=max(max_steps, 1))]
            runner_metrics = [self.env_runner.get_metrics()]
        else:  # RLlib's runner keeps finished episodes until get_metrics() is called
            chunks = [self.env_runner.sample()]
            runner_metrics = [self.env_runner.get_metrics()]
        self.metrics.aggregate(runner_metrics, key=ENV_RUNNER_RESULTS)  # RLlib's env_runners/*
        if not any(chunks):
            raise RuntimeError("the env runners returned no samples (none healthy?)")
        infos: list[dict] = []
        for chunk in chunks:
            for item in chunk:  # TTEEnvRunner: info dicts; SingleAgentEnvRunner: episodes
                if isinstance(item, dict):
                    infos.append(item)
                else:  # an episode's infos has len + 1 entries; infos[t + 1] belongs to step t
                    infos.extend(item.get_infos()[1:])
        return infos

    def _ingest(self, infos: list[dict], it: dict) -> int:
        """Adds the inner transitions of every sampled decision; returns new real steps."""
        n_total = 0
        for info in infos:
            skip = info[SKIP_INFO_KEY]
            n = self.buffer.add_skip(skip)
            n_total += n
            it["steps"] += n
            it["decisions"] += 1
            it["expert_steps"] += int(skip.by_expert.sum())
            if info.get("tte_fallbacks"):
                self.expert_fallbacks += int(info["tte_fallbacks"])
                for reason, count in info.get("tte_fallback_reasons", {}).items():
                    self.fallbacks[reason] += count
            self.dropped_episodes += int(info.get("tte_dropped_episodes", 0))
            if "tte_episode_return" in info:
                it["returns"].append(float(info["tte_episode_return"]))
                self.episodes += 1
        return n_total

    def _learn(self, n_updates: int) -> None:
        """``n_updates`` gradient steps, each on a fresh minibatch, in one learner call."""
        B = self.config.train_batch_size_per_learner
        cols = self.buffer.sample(B * n_updates)
        batch = MultiAgentBatch({DEFAULT_MODULE_ID: SampleBatch(cols)}, env_steps=B * n_updates)
        try:  # the learner steps through it in B-row slices
            results = self.learner_group.update(batch=batch)
        except NonFiniteLossError as exc:
            raise NonFiniteLossError(f"{exc}, at real env step {self.real_steps}: training "
                                     "diverged (lower the learning rates, or check the env's "
                                     "rewards)") from None
        self.metrics.aggregate(results, key=LEARNER_RESULTS)
        if not self._acts_with_learner_module:
            self.env_runner_group.sync_weights(from_worker_or_learner_group=self.learner_group,
                                               inference_only=True)

    # -- evaluation of the low-level policy alone -----------------------------------
    def actor(self) -> torch.nn.Module:
        """The current low-level policy π (a torch module ``obs [B, d] -> a [B, k]``)."""
        learner = compat.local_learner(self.learner_group)
        if learner is not None:
            pi = learner.module[DEFAULT_MODULE_ID].unwrapped().pi
            if next(pi.parameters()).device.type == "cpu":
                return pi
            weights = {f"pi.{k}": v.cpu() for k, v in pi.state_dict().items()}  # a CPU copy
        else:
            weights = self.learner_group.get_weights()[DEFAULT_MODULE_ID]
        obs_dim = self._eval_env.observation_space.shape[0]
        act_dim = self._eval_env.action_space.shape[0]
        pi = Actor(obs_dim, act_dim, self.config.model_config["hidden"])
        pi.load_state_dict({k[3:]: torch.as_tensor(v) for k, v in weights.items() if k.startswith("pi.")})
        return pi

    def _evaluate(self) -> None:
        returns = evaluate_policy(self._guidance.deployed_policy(self.actor()), self._eval_env,
                                  self.config.eval_episodes, self._eval_seed, self._drop_nonfinite)
        kept = returns[~np.isnan(returns)]  # a dropped episode (drop_nonfinite_episodes) is NaN
        self._last_eval = {"eval_return_mean": float(kept.mean()) if kept.size else math.nan,
                           "eval_return_min": float(kept.min()) if kept.size else math.nan,
                           "eval_return_max": float(kept.max()) if kept.size else math.nan,
                           "eval_at_steps": self.real_steps}
        if self._noisy_eval_env is not None:  # the reported score stays the clean env's
            noisy = evaluate_policy(self._guidance.deployed_policy(self.actor()),
                                    self._noisy_eval_env, self.config.eval_episodes,
                                    self._eval_seed, self._drop_nonfinite)
            self._last_eval["eval_noisy_return_mean"] = float(np.nanmean(noisy))
        self._last_eval |= self._guidance.after_evaluation(self, self.actor())  # IBRL's hybrid
        self._evaluations.append(dict(self._last_eval))
        interval = self.config.eval_interval  # on a fixed grid: 0, K, 2K, ... real steps
        self._next_eval = (self.real_steps // interval + 1) * interval

    # -- results -------------------------------------------------------------------
    def step(self) -> dict:
        result = super().step()
        if self.pack is not None:
            members = self.pack.results()
            result[PACK_KEY] = members
            first = next((m for m in members if m["status"] == "running"), members[0])
            result[STATE_KEY] = {k: v for k, v in first.items() if k not in ("seed", "status", "error")}
            self.real_steps = first["real_env_steps"]
            return result
        learner = result.get(LEARNER_RESULTS, {}).get(DEFAULT_MODULE_ID, {})
        for key in self._losses:
            if key in learner:
                self._losses[key] = float(learner[key])
        result[STATE_KEY] = {
            "real_env_steps": self.real_steps,
            **self._last_eval,
            "evaluations": self._evaluations,  # every evaluation of this iteration
            **self._iteration_stats,
            "beta": float(self._beta(self.real_steps)),
            "expert_fallbacks": self.expert_fallbacks,
            **{FALLBACK_KEYS[r]: n for r, n in self.fallbacks.items()},
            "dropped_episodes": self.dropped_episodes,
            **{("skip_loss" if k == "skip_critic_loss" else k): v for k, v in self._losses.items()},
            "episodes": self.episodes,
            **self._guidance.metrics(),
        }
        return result

    # -- checkpoints: buffer, counters and RNG go with RLlib's own state -------------
    def get_state(self, *args: Any, **kwargs: Any) -> dict:
        state = super().get_state(*args, **kwargs)
        if self.pack is not None:
            state[PACK_KEY] = self.pack.get_state()
        state[STATE_KEY] = {
            "buffer": self.buffer.get_state(),
            "real_steps": self.real_steps,
            "episodes": self.episodes,
            "expert_fallbacks": self.expert_fallbacks,
            "fallbacks": dict(self.fallbacks),
            "dropped_episodes": self.dropped_episodes,
            "update_debt": self._update_debt,
            "next_eval": self._next_eval,
            "last_eval": dict(self._last_eval),
            "losses": dict(self._losses),
            "torch_rng": torch.get_rng_state(),
            "guidance": self._guidance.get_state(),
        }
        return state

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        if self.pack is not None and PACK_KEY in state:
            self.pack.set_state(state[PACK_KEY])
        s = state.get(STATE_KEY)
        if s is None:
            return
        self.buffer.set_state(s["buffer"])
        self.real_steps = s["real_steps"]
        self.episodes = s["episodes"]
        self.expert_fallbacks = s["expert_fallbacks"]
        self.fallbacks = dict.fromkeys(REASONS, 0) | s.get("fallbacks", {})
        self.dropped_episodes = s.get("dropped_episodes", 0)
        self._update_debt = s["update_debt"]
        self._next_eval = s["next_eval"]
        self._last_eval = dict(s["last_eval"])
        self._losses = dict(s["losses"])
        torch.set_rng_state(s["torch_rng"])
        self._guidance.set_state(s.get("guidance"))

    def save_to_path(self, path: Any = None, **kwargs: Any) -> str:
        """RLlib's checkpoint, plus each pack member's module state where
        :func:`tte.algorithms.checkpoint.load_policy` reads it (``member=k``)."""
        out = super().save_to_path(path, **kwargs)
        if self.pack is not None:
            from tte.algorithms.checkpoint import write_member_states

            write_member_states(out, [self.pack.member_state_dict(k) for k in range(len(self.pack.seeds))])
        return out
