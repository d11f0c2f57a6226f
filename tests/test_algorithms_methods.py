"""The method table, Table 2's dataclass, the typed skip-env settings and skip data, and the
rule that the learner's pure parts import without Ray."""

from __future__ import annotations

import ast
import pickle
import subprocess
import sys
import textwrap
from dataclasses import fields
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from tte.algorithms import methods
from tte.algorithms.defaults import TABLE2, Hyperparameters, check_overrides, docs, override_keys
from tte.algorithms.settings import SkipEnvSettings, make_skip_env
from tte.algorithms.skip_env import SKIP_INFO_KEY, SkipMDPWrapper, SkipTransitions

from conftest import ChainEnv, ConstantExpert

REPO = Path(__file__).resolve().parents[1]
LIBRARY = ("algorithms", "envs", "experts", "platform", "sweeps")


def test_the_table_has_each_method_of_the_paper_once():
    assert methods.names()[:5] == ("ours", "ours_o", "dagger", "temporl", "td3")
    assert methods.names()[5:] == ("jsrl", "jsrl_random", "ibrl", "residual")
    assert methods.expert_methods() == {"ours", "ours_o", "dagger", "jsrl", "jsrl_random", "ibrl",
                                        "residual"}
    assert methods.beta_axis_methods() == {"ours", "ours_o"}
    assert methods.labels()["ours_o"] == "Ours_O"
    assert len({m.color for m in methods.METHODS.values()}) == len(methods.METHODS)
    assert methods.get("temporl").skip_target == "critic" and methods.get("ours").skip_target == "eq4"
    assert [n for n, m in methods.METHODS.items() if m.needs_expert_at_deployment] == ["residual"]
    assert [n for n, m in methods.METHODS.items() if m.records_expert_actions] == ["ibrl", "residual"]
    assert methods.get("jsrl_random").jump_start == "random" and methods.get("ibrl").expert_target
    with pytest.raises(methods.UnknownMethod, match="unknown method 'sac'; known: ours"):
        methods.get("sac")
    with pytest.raises(ValueError, match="unknown mode"):
        methods.Method("x", "X", "k", "teleport")
    with pytest.raises(ValueError, match="needs jump_start in curriculum, random"):
        methods.Method("x", "X", "k", "jump_start")
    with pytest.raises(ValueError, match="expert_target needs mode 'propose'"):
        methods.Method("x", "X", "k", "none", expert_target=True)


def test_table2_fields_each_carry_a_docstring():
    doc = docs()
    assert set(doc) == {f.name for f in fields(Hyperparameters)}
    assert all(text.strip() for text in doc.values())
    assert (TABLE2.batch_size, TABLE2.gamma, TABLE2.tau, TABLE2.hidden) == (256, 0.99, 0.005, (400, 300))
    assert (TABLE2.target_noise, TABLE2.noise_clip, TABLE2.policy_delay) == (0.2, 0.5, 2)
    assert (TABLE2.learning_starts, TABLE2.buffer_capacity) == (1000, 10**6)


def test_overrides_are_checked_against_the_settings():
    assert check_overrides({"tau": "1e-2", "hidden": [64, 64]}) == {"tau": 0.01, "hidden": (64, 64)}
    assert "eval_interval" not in override_keys()  # the sweep's scale sets the cadence
    for bad, message in (({"skip_target": "temporl"}, "skip_target must be one of eq4, critic"),
                         ({"nope": 1}, "'nope' is not a learner setting"),
                         ({"adam_betas": [0.9, 1.0]}, "adam_betas must be in [0, 1)"),
                         ({"batch_size": 0}, "batch_size must be positive"),
                         ({"gamma": 0}, "gamma must be in"),
                         ({"policy_delay": 1.5}, "int expected")):
        with pytest.raises(ValueError, match=message.replace("[", r"\[").replace(")", r"\)")):
            check_overrides(bad)


def test_skip_env_settings_follow_the_method_row():
    expert = ConstantExpert(0.5)
    kw = dict(expert=expert, max_skip=4, beta_horizon=1000, learning_starts=100)
    ours = SkipEnvSettings.for_method(methods.get("ours"), "cartpole", **kw)
    assert (ours.mode, ours.max_skip, ours.expert, ours.random_steps) == ("expert", 4, expert, 100)
    assert ours.beta()(49) == 1.0 and ours.beta()(50) == 0.05  # 1(t < T/20) + 0.05 floor
    td3 = SkipEnvSettings.for_method(methods.get("td3"), "cartpole", **kw)
    assert (td3.max_skip, td3.expert) == (1, None)
    dagger = SkipEnvSettings.for_method(methods.get("dagger"), "cartpole", **kw)
    assert (dagger.max_skip, dagger.random_steps, dagger.beta()(50)) == (1, 0, 0.0)
    # the β horizon is its own field: a longer run does not stretch the expert phase
    long = SkipEnvSettings.for_method(methods.get("ours"), "cartpole", **(kw | {"beta_horizon": 10**5}))
    assert long.beta()(4999) == 1.0 and long.beta()(5000) == 0.05
    again = SkipEnvSettings.from_env_config(pickle.loads(pickle.dumps(ours.as_env_config())))
    assert again.beta_horizon == 1000 and again.mode == "expert"
    with pytest.raises(TypeError, match="no SkipEnvSettings"):
        make_skip_env({"env": "cartpole"})


def test_skip_transitions_survive_the_vector_env_info_merge():
    """Two sub-envs whose skips differ in length: each info keeps its own SkipTransitions."""

    def make(j):
        def thunk():
            env = SkipMDPWrapper(ChainEnv(length=50), expert=ConstantExpert(0.5), mode="expert",
                                 max_skip=4, seed=0)
            return gym.wrappers.TransformAction(env, lambda a: (a[0], j), env.action_space)
        return thunk

    vec = gym.vector.SyncVectorEnv([make(0), make(3)])
    vec.reset(seed=0)
    _, _, _, _, info = vec.step((np.zeros((2, 1), np.float32), np.zeros(2, np.int64)))
    skips = info[SKIP_INFO_KEY]
    assert all(isinstance(s, SkipTransitions) for s in skips)
    assert [len(s) for s in skips] == [1, 4]
    assert skips[1].obs.shape == (4, 1) and skips[1].by_expert.tolist() == [False, True, True, True]


def test_pure_parts_import_without_ray():
    code = textwrap.dedent("""
        import importlib.abc, sys
        class NoRay(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == "ray" or name.startswith("ray."):
                    raise ImportError(f"{name} is unimportable here")
        sys.meta_path.insert(0, NoRay())
        import tte.algorithms
        for m in ("methods", "defaults", "skip_math", "schedules", "tabular", "losses",
                  "networks", "skip_env", "settings", "buffer", "evaluation", "jsrl", "ibrl",
                  "residual", "unit_expert"):
            importlib = __import__("importlib")
            importlib.import_module(f"tte.algorithms.{m}")
        import tte.sweeps, tte.sweeps.definitions
        assert tte.sweeps.load("cartpole", "smoke").methods
        assert not any(k == "ray" or k.startswith("ray.") for k in sys.modules)
        print("ok")
    """)
    res = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr[-2000:]


def test_method_names_are_spelled_out_only_in_the_table():
    """Outside ``methods.py`` (and tests, YAML, benchmarks) no module names a method: the
    library asks the table."""
    names = set(methods.names())
    found = []
    for top in LIBRARY:
        for path in sorted((REPO / top).rglob("*.py")):
            if path.name == "methods.py" and path.parent.name == "algorithms":
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Constant) and node.value in names:
                    found.append(f"{path.relative_to(REPO)}:{node.lineno} {node.value!r}")
    assert not found, "method names outside the table:\n" + "\n".join(found)
