"""No bad input of any kind reaches a trial: through the CLI (exit 2, one line) and through
the plug-in API (one-line SweepError), every one is refused before Ray starts and before an
experiment directory exists."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CLI = {  # argv -> what the one line says
    "unknown override value": (["--override", "skip_target=bogus"], "skip_target must be one of"),
    "unknown override key": (["--override", "nosuch=1"], "'nosuch' is not a learner setting"),
    "negative expert budget": (["--override", "expert_timeout_s=-1"],
                               "expert_timeout_s must be positive"),
    "expert budget not a number": (["--override", "expert_timeout_s=soon"],
                                   "a number or null expected"),
    "failure fraction over 1": (["--override", "expert_failure_fraction=1.5"],
                                "expert_failure_fraction must be in [0, 1]"),
    "drop flag not a bool": (["--override", "drop_nonfinite_episodes=maybe"], "bool expected"),
}

API = {  # run_custom keyword arguments (JSON; env "<raising>" is a factory that raises)
    "override in the API": ({"overrides": {"skip_target": "bogus"}}, "skip_target must be one of"),
    "zero expert budget": ({"overrides": {"expert_timeout_s": 0}},
                           "expert_timeout_s must be positive"),
    "discrete actions": ({"env": "CartPole-v1"}, "the skip MDP needs a Box action space"),
    "unknown env": ({"env": "NoSuchEnv-v0"}, "unknown env 'NoSuchEnv-v0'"),
    "env that cannot be built": ({"env": "<raising>"},
                                 "env 'raising' could not be built: OSError: no weights"),
    "expert that is no expert": ({"expert": 42}, "expert must be"),
    "bad seeds": ({"seeds": 0}, "seeds must be"),
}

SCRIPT = r"""
import contextlib, io, json, sys
cli_cases, api_cases = json.loads(sys.argv[1]), json.loads(sys.argv[2])
from tte.platform.cli import main
import tte.sweeps

def raising(env_config=None):
    raise OSError("no weights")

out = {}
for name, argv in cli_cases.items():
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["sweep", "cartpole", "--no-dashboard", *argv])
    ray = sys.modules.get("ray")
    out[name] = [rc, err.getvalue(), bool(ray and ray.is_initialized())]
for name, kwargs in api_cases.items():
    kwargs = {"env": "Pendulum-v1", "methods": ["td3"], "seeds": 1, "steps": 500,
              "name": "bad-input", **kwargs}
    if kwargs["env"] == "<raising>":
        kwargs["env"] = raising
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            tte.sweeps.run_custom(**kwargs)
        rc, message = 0, ""
    except tte.sweeps.SweepError as exc:
        rc, message = 2, str(exc) + "\n"
    ray = sys.modules.get("ray")
    out[name] = [rc, message, bool(ray and ray.is_initialized())]
print(json.dumps(out))
"""


def test_no_bad_input_reaches_a_trial(tmp_path):
    env = {**os.environ, "TTE_RUNS_DIR": str(tmp_path / "runs"),
           "MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path / 'mlflow.db'}"}
    cli = {name: argv for name, (argv, _) in CLI.items()}
    api = {name: kwargs for name, (kwargs, _) in API.items()}
    res = subprocess.run([sys.executable, "-c", SCRIPT, json.dumps(cli), json.dumps(api)],
                         cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    for name, (_, message) in {**CLI, **API}.items():
        rc, err, ray_started = got[name]
        assert rc == 2, (name, err)
        assert err.count("\n") == 1 and message in err, (name, err)
        assert not ray_started, name
    assert not (tmp_path / "runs" / "ray_results").exists()  # no experiment was created
