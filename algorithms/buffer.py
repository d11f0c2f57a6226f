"""Flat numpy replay buffers for 1-step and skip transitions.

RLlib's ``EpisodeReplayBuffer`` cannot hold the inner transitions of a skip as rows (and
deep-copies episodes), so the learner keeps two rings: every real env step as a 1-step
transition, and every (sub-)skip harvested from the executed skips (end of §3.2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tte.algorithms.skip_env import SkipTransitions
from tte.algorithms.skip_math import subskip_transitions


class Ring:
    """A fixed-capacity ring of named columns; ``specs`` maps name -> (shape, dtype)."""

    def __init__(self, capacity: int, specs: dict[str, tuple[tuple[int, ...], Any]]) -> None:
        self.capacity, self.size, self.pos = int(capacity), 0, 0
        self.specs = specs
        self.data = {k: np.zeros((self.capacity, *shape), dtype) for k, (shape, dtype) in specs.items()}

    def add(self, **cols: np.ndarray) -> None:
        m = len(next(iter(cols.values())))
        if m == 0:
            return
        idx = (self.pos + np.arange(m)) % self.capacity
        for k, v in cols.items():
            self.data[k][idx] = v
        self.pos = int((self.pos + m) % self.capacity)
        self.size = int(min(self.size + m, self.capacity))

    def sample(self, rng: np.random.Generator, batch_size: int) -> dict[str, np.ndarray]:
        idx = rng.integers(0, self.size, size=batch_size)
        return {k: v[idx] for k, v in self.data.items()}

    def get_state(self) -> dict[str, Any]:
        return {"size": self.size, "pos": self.pos, "data": {k: v[: self.size].copy() for k, v in self.data.items()}}

    def set_state(self, state: dict[str, Any]) -> None:
        self.size, self.pos = int(state["size"]), int(state["pos"])
        for k, v in state["data"].items():
            self.data[k][: len(v)] = v


class SkipReplayBuffer:
    """1-step transitions for the TD3 critic/actor, skip transitions for the skip critic.

    Args:
        capacity: rows per ring (Table 2: 1e6).
        obs_dim, act_dim: observation and action sizes.
        max_skip: J; 1 disables the skip ring.
        gamma: discount used for ``R_expert`` and ``γ^j``.
        with_labels: keep the expert's action per 1-step row (DAgger).
        with_expert_actions: keep ``expert(s)`` and ``expert(s')`` per 1-step row (IBRL,
            residual RL); a row where either is missing (NaN) is not kept.
        terminal_subskips: a skip that ended by termination also yields the longer skips
            that would have ended at the same termination
            (:func:`~tte.algorithms.skip_math.terminal_subskips`).
    """

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        act_dim: int,
        max_skip: int,
        gamma: float,
        *,
        with_labels: bool = False,
        with_expert_actions: bool = False,
        terminal_subskips: bool = False,
        seed: int | None = None,
    ) -> None:
        f = np.float32
        self.max_skip, self.gamma, self.with_labels = int(max_skip), float(gamma), with_labels
        self.terminal_subskips = terminal_subskips
        self.with_expert_actions = with_expert_actions
        one = {"obs": ((obs_dim,), f), "act": ((act_dim,), f), "rew": ((), f),
               "next_obs": ((obs_dim,), f), "term": ((), f)}
        if with_labels:
            one["label"] = ((act_dim,), f)
        if with_expert_actions:
            one["expert_act"] = one["next_expert_act"] = ((act_dim,), f)
        self.one = Ring(capacity, one)
        self.skip = Ring(capacity if max_skip > 1 else 1, {
            "obs": ((obs_dim,), f), "act": ((act_dim,), f), "len": ((), np.int64), "ret": ((), f),
            "discount": ((), f), "next_obs": ((obs_dim,), f), "term": ((), f)})
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.one.size

    def add_skip(self, skip: SkipTransitions) -> int:
        """Add one executed skip (its ``n`` inner steps); returns ``n``."""
        n = len(skip)
        if n == 0:
            return 0
        obs, act, rew, next_obs, term = skip.obs, skip.act, skip.rew, skip.next_obs, skip.term
        cols = {"obs": obs, "act": act, "rew": rew, "next_obs": next_obs, "term": term.astype(np.float32)}
        if self.with_labels:
            labels = skip.labels
            keep = ~np.isnan(labels).any(axis=1)  # no label where the expert was unavailable
            cols = {k: v[keep] for k, v in cols.items()} | {"label": labels[keep]}
        if self.with_expert_actions:
            here, there = skip.expert_act, skip.next_expert_act
            keep = ~(np.isnan(here).any(axis=1) | np.isnan(there).any(axis=1))
            cols = {k: v[keep] for k, v in cols.items()} | {"expert_act": here[keep],
                                                            "next_expert_act": there[keep]}
        self.one.add(**cols)
        if self.max_skip > 1:
            sub = subskip_transitions(rew, term, self.gamma, self.max_skip, self.terminal_subskips)
            s, e = sub["start"], sub["end"]
            self.skip.add(obs=obs[s], act=act[s], len=sub["length"], ret=sub["ret"],
                          discount=sub["discount"], next_obs=next_obs[e],
                          term=sub["terminated"].astype(np.float32))
        return n

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        """A training batch: 1-step columns, plus ``skip_*`` columns once skips exist."""
        one = self.one.sample(self.rng, batch_size)
        batch = {"obs": one["obs"], "actions": one["act"], "rewards": one["rew"],
                 "new_obs": one["next_obs"], "terminateds": one["term"]}
        if self.with_labels:
            batch["expert_actions"] = one["label"]
        if self.with_expert_actions:
            batch["expert_act"], batch["next_expert_act"] = one["expert_act"], one["next_expert_act"]
        if self.max_skip > 1 and self.skip.size > 0:
            batch |= {f"skip_{k}": v for k, v in self.skip.sample(self.rng, batch_size).items()}
        return batch

    def get_state(self) -> dict[str, Any]:
        return {"one": self.one.get_state(), "skip": self.skip.get_state(),
                "rng": self.rng.bit_generator.state}

    def set_state(self, state: dict[str, Any]) -> None:
        self.one.set_state(state["one"])
        self.skip.set_state(state["skip"])
        self.rng.bit_generator.state = state["rng"]
