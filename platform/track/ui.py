"""``tte mlflow-ui``: the MLflow UI on the project's store, lean enough for a small machine.

One uvicorn worker unless asked for more and no job-execution consumers (the GenAI jobs
this project never runs); the URL is printed once the server answers, pointing at the
sweep's experiment in the machine-learning view and at its parent run's charts; Ctrl-C
stops the server and every process it started within seconds.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.request
from typing import Any

LEAN_ENV = {"MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false",
            "MLFLOW_SERVER_JOB_ENABLE_PERIODIC_TASKS": "false"}


def server_command(tracking_uri: str, artifacts: str, host: str, port: int,
                   workers: int = 1) -> list[str]:
    return [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", tracking_uri,
            "--default-artifact-root", artifacts, "--host", host, "--port", str(port),
            "--workers", str(workers)]


def answers(url: str, timeout: float = 2.0) -> bool:
    """The server at ``url`` answers its health check."""
    try:
        with urllib.request.urlopen(f"{url}/health", timeout=timeout) as r:
            return r.status == 200
    except OSError:
        return False


def wait_until_answers(url: str, proc: subprocess.Popen, timeout_s: float = 180.0,
                       every_s: float = 0.5) -> bool:
    """Poll until the server answers (True), exits or ``timeout_s`` passes (False)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            return False
        if answers(url):
            return True
        time.sleep(every_s)
    return False


def newest_parent(tracking_uri: str, sweep: str | None = None) -> Any | None:
    """The most recently active parent run of ``sweep`` (None: of any sweep)."""
    from tte.platform.track import read, store

    if not store.store_exists(tracking_uri):
        return None
    names = [sweep] if sweep else [e.name for e in store.client(tracking_uri).search_experiments()]
    parents = [p for name in names for p in read.parent_runs(name, tracking_uri)]
    return max(parents, key=read.last_active, default=None)


def sweep_urls(base: str, parent: Any | None) -> list[str]:
    """The sweep's experiment in its chart view (the machine-learning view; the parent run's
    per-method curves are its charts) and the parent run's own charts; the experiments list
    when nothing is tracked yet."""
    if parent is None:
        return [f"{base}/#/experiments?workflowType=machine_learning"]
    exp, run = parent.info.experiment_id, parent.info.run_id
    return [f"{base}/#/experiments/{exp}/runs?workflowType=machine_learning&compareRunsMode=CHART",
            f"{base}/#/experiments/{exp}/runs/{run}/model-metrics?workflowType=machine_learning"]


def stop(proc: subprocess.Popen, grace_s: float = 5.0) -> int:
    """SIGTERM to the server's process group, SIGKILL after ``grace_s``; its exit code."""
    for sig, wait in ((signal.SIGTERM, grace_s), (signal.SIGKILL, grace_s)):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
    return proc.returncode if proc.returncode is not None else -9


def serve(host: str = "127.0.0.1", port: int = 5000, workers: int = 1,
          sweep: str | None = None, tracking_uri: str | None = None) -> int:
    """Run the server until it exits or Ctrl-C; returns an exit code."""
    from tte.platform.locations import runs_artifacts_dir
    from tte.platform.track.store import default_tracking_uri

    uri = tracking_uri or default_tracking_uri()
    base = f"http://{host}:{port}"
    if answers(base):
        print(f"[tte] something already answers on {base}; pass --port", file=sys.stderr)
        return 1
    cmd = server_command(uri, str(runs_artifacts_dir()), host, port, workers)
    print(f"[tte] starting the MLflow UI on store {uri} ({workers} worker"
          f"{'s' if workers != 1 else ''}); waiting for it to answer", flush=True)
    proc = subprocess.Popen(cmd, env={**os.environ, **LEAN_ENV}, start_new_session=True)
    previous = _stop_on_signals()
    try:
        if not wait_until_answers(base, proc):
            print("[tte] the MLflow server did not come up", file=sys.stderr)
            return stop(proc) or 1
        urls = sweep_urls(base, newest_parent(uri, sweep))
        print(f"[tte] MLflow UI: {urls[0]}", flush=True)
        if len(urls) > 1:
            print(f"[tte] the sweep's comparison (its parent run's charts): {urls[1]}", flush=True)
        print("[tte] Ctrl-C stops it", flush=True)
        return proc.wait()
    except KeyboardInterrupt:
        stop(proc)
        print("[tte] MLflow UI stopped", flush=True)
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _stop_on_signals() -> dict[int, Any]:
    """Ctrl-C, a closed terminal and ``kill`` all stop the server: it runs in a session of
    its own (so that its workers stop together), which none of these signals reaches."""
    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    return {sig: signal.signal(sig, interrupt)
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
