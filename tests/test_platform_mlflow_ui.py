"""`tte mlflow-ui` as a user meets it: lean, its URL printed only once the server answers,
stopped by Ctrl-C within seconds; and, in a real browser (headless Chromium, where it is
installed), the sweep's parent run shows one chart per method."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tte.platform.track import ui
from tte.platform.track.callback import MLflowTrackingCallback

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]


class _Trial:
    def __init__(self, tid, params):
        self.trial_id = tid
        self.config = {"tte": {"params": params, "services": []}}

    def __str__(self):
        return f"trial-{self.trial_id}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_server_is_lean():
    cmd = ui.server_command("sqlite:///x.db", "/a", "127.0.0.1", 5001)
    assert cmd[cmd.index("--workers") + 1] == "1" and cmd[1:4] == ["-m", "mlflow", "server"]
    assert ui.LEAN_ENV["MLFLOW_SERVER_ENABLE_JOB_EXECUTION"] == "false"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """A store with one tracked sweep (Ours and TD3, two seeds each) and `tte mlflow-ui` on it."""
    tmp = tmp_path_factory.mktemp("ui")
    store = f"sqlite:///{tmp / 'mlflow.db'}"
    plot = {"lines": ["method"], "labels": {}, "method_labels": {"ours": "Ours", "td3": "TD3"}}
    cb = MLflowTrackingCallback("uitest", "/exp/uitest-1", tracking_uri=store,
                                parent_tags={"tte.plot": json.dumps(plot)})
    cb.setup()
    for method, slope in (("ours", 50.0), ("td3", 20.0)):
        for seed in range(2):
            trial = _Trial(f"{method}{seed}", {"method": method, "seed": str(seed),
                                               "expert": "none", "eval_interval": "1000"})
            cb.on_trial_start(0, [trial], trial)
            for k in range(6):
                cb.on_trial_result(k, [trial], trial, {"tte": {
                    "real_env_steps": 1000 * k, "eval_at_steps": 1000 * k,
                    "eval_return_mean": slope * k + seed}})
    port = _free_port()
    env = {**os.environ, "MLFLOW_TRACKING_URI": store, "TTE_RUNS_DIR": str(tmp / "runs")}
    proc = subprocess.Popen([sys.executable, "-m", "tte.platform.cli", "mlflow-ui", "--port",
                             str(port)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    lines, urls = [], []
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and len(urls) < 2:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if line.startswith("[tte] MLflow UI: ") or "parent run's charts" in line:
            # the URL comes only once the server answers
            urls.append((line.rsplit(" ", 1)[-1].strip(), ui.answers(f"http://127.0.0.1:{port}")))
    threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True).start()  # keep it drained
    yield {"proc": proc, "urls": urls, "lines": lines, "port": port, "tmp": tmp}
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)


def test_the_url_is_the_sweeps_experiment_and_printed_once_it_answers(server):
    assert len(server["urls"]) == 2, "".join(server["lines"])
    (experiment, up1), (charts, up2) = server["urls"]
    assert up1 and up2
    assert "#/experiments/" in experiment and "workflowType=machine_learning" in experiment
    assert experiment.endswith("compareRunsMode=CHART")  # the comparison is what it opens on
    assert "/runs/" in charts and "/model-metrics" in charts


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium here (Debian: apt-get install chromium); "
                                            "docs/mlflow-ui.md records the check run by hand")
def test_the_parent_runs_charts_show_every_method_in_a_browser(server, tmp_path):
    charts = server["urls"][1][0]
    dom = subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                          "--virtual-time-budget=60000", "--run-all-compositor-stages-before-draw",
                          "--window-size=1400,1100", "--dump-dom", charts],
                         capture_output=True, text=True, timeout=180).stdout
    assert "Model training" in dom  # the machine-learning view, not the GenAI one
    # the first section: a drawn chart per method (its legend names the metric); the
    # min and max sections follow (their charts are drawn when scrolled to)
    for label in ("Ours", "TD3"):
        assert f"(eval_return_median/{label})" in dom, label
    assert dom.index("eval_return_median") < dom.index("eval_return_seed_max") < \
        dom.index("eval_return_seed_min")


def test_ctrl_c_stops_the_server_within_seconds(server):
    proc, port = server["proc"], server["port"]
    proc.send_signal(signal.SIGINT)  # what Ctrl-C sends the terminal's foreground process
    start = time.monotonic()
    assert proc.wait(timeout=10) == 0
    assert time.monotonic() - start < 10
    time.sleep(0.5)
    assert not ui.answers(f"http://127.0.0.1:{port}")
