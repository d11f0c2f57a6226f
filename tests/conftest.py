"""Shared fixtures: one local Ray for the session, and tiny deterministic envs."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest

from tte.platform.report import stats

os.environ.setdefault("RAY_DEDUP_LOGS", "0")


@pytest.fixture(autouse=True)
def _archive_in_tmp(tmp_path_factory, monkeypatch):
    """Trial records that tests write go to a temporary dir, never the repo's results/."""
    monkeypatch.setenv("TTE_ARCHIVE_DIR", str(tmp_path_factory.mktemp("archive")))


REPORT_RESAMPLES = {"REPS": stats.REPS, "IMPROVEMENT_REPS": stats.IMPROVEMENT_REPS}


@pytest.fixture(autouse=True)
def _fewer_bootstrap_resamples(monkeypatch):
    """Bootstrap intervals from fewer resamples than the report: the tests check verdicts
    and table shapes, not an interval's third digit.  The test that regenerates the
    committed report asks for :func:`report_resamples`."""
    monkeypatch.setattr(stats, "REPS", 2_000)
    monkeypatch.setattr(stats, "IMPROVEMENT_REPS", 500)


@pytest.fixture
def report_resamples(monkeypatch):
    """The report's own resample counts."""
    for name, count in REPORT_RESAMPLES.items():
        monkeypatch.setattr(stats, name, count)


@pytest.fixture(scope="session")
def ray_local():
    """A local Ray instance shared by the tests that need one (no dashboard)."""
    import ray

    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
                 configure_logging=False, namespace="tte-tests")
    yield ray
    ray.shutdown()


class ChainEnv(gym.Env):
    """Deterministic chain: position k = 0, 1, ...; every step moves +1 and pays k + 1.

    Terminates on reaching ``length``; truncates after ``max_steps``.  The observation is
    ``[k]``; actions are recorded in ``self.actions`` so tests can see who acted.
    """

    def __init__(self, length: int = 10, max_steps: int = 100) -> None:
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.length, self.max_steps = length, max_steps
        self.actions: list[float] = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k, self.t = 0, 0
        return np.array([0.0], np.float32), {}

    def step(self, action):
        self.actions.append(float(np.asarray(action).reshape(-1)[0]))
        r = float(self.k + 1)
        self.k += 1
        self.t += 1
        return np.array([self.k], np.float32), r, self.k >= self.length, self.t >= self.max_steps, {}


class ConstantExpert:
    """Always answers ``value`` (so tests can tell expert actions from agent actions)."""

    name = "constant"

    def __init__(self, value: float = 0.5) -> None:
        self.value = value
        self.calls = 0

    def act(self, obs):
        self.calls += 1
        return np.array([self.value], np.float32)

    def act_batch(self, obs):
        return np.stack([self.act(o) for o in obs])


from tte.envs.point_reach import PointReachEnv, PointReachExpert, make_point_reach  # noqa: E402,F401

# -- the learner on PointReach, small and fast (shared by the learner tests) ---------------
SMALL = dict(hidden=(64, 64), batch_size=64, learning_starts=200,
             eval_interval=500, eval_episodes=5, steps_per_iteration=500)


def small_config(method="ours", seed=0, **kw):
    """``build_config`` on PointReach with small nets; ``kw`` override ``SMALL``."""
    from tte.algorithms import build_config, methods

    expert = PointReachExpert() if methods.get(method).uses_expert else None
    return build_config(method, make_point_reach, expert, seed=seed, beta_horizon=4000, max_skip=3,
                        **(SMALL | kw))


def module_state(algo):
    """A detached copy of the learner module's state dict."""
    m = algo.learner_group._learner.module["default_policy"]
    return {k: v.detach().clone() for k, v in m.state_dict().items()}


class OneStateBandit(gym.Env):
    """One state, one step: reward ``-(a - best)²``, then the episode terminates.  Every skip
    ends at that termination, so ``Q̄(s, a, j) = r(a)`` for every j and the best action is
    known exactly."""

    best = 0.4

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.array([0.5], np.float32), {}

    def step(self, action):
        a = float(np.asarray(action).reshape(-1)[0])
        return np.array([0.5], np.float32), -((a - self.best) ** 2), True, False, {}


def make_bandit(env_kwargs=None):
    return OneStateBandit()
