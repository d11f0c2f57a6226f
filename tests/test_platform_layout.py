"""platform/ must stay a namespace folder: a platform/__init__.py would shadow the stdlib
``platform`` module whenever Python runs from the repo root (and break torch)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_no_init_in_platform():
    assert not (REPO / "platform" / "__init__.py").exists()


def test_stdlib_platform_and_torch_import_from_repo_root():
    code = ("import platform, torch; assert callable(platform.system), platform.__file__; "
            "import tte.platform.cli, tte.platform.run.runner, tte.platform.track.callback, "
            "tte.platform.report.plot; print(platform.__file__)")
    res = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "/work/main/platform" not in res.stdout and str(REPO / "platform") not in res.stdout


def test_cli_imports_and_has_main():
    import tte.platform.cli as cli

    assert callable(cli.main)
    text = (REPO / "pyproject.toml").read_text()
    assert 'tte = "tte.platform.cli:main"' in text


def test_a_path_under_the_runs_dir_is_stored_the_same_wherever_that_dir_is(tmp_path, monkeypatch):
    from tte.platform.locations import REPO_ROOT, from_repo, in_repo

    ckpt = tmp_path / "elsewhere" / "ray_results" / "half" / "trial_0" / "checkpoint_000005"
    monkeypatch.setenv("TTE_RUNS_DIR", str(tmp_path / "elsewhere"))
    assert in_repo(ckpt) == "runs/ray_results/half/trial_0/checkpoint_000005"
    assert from_repo(in_repo(ckpt)) == ckpt.resolve()
    monkeypatch.delenv("TTE_RUNS_DIR")
    assert in_repo(REPO_ROOT / "results" / "half") == "results/half"
    assert from_repo("runs/ray_results/x") == (REPO_ROOT / "runs" / "ray_results" / "x").resolve()
    assert in_repo(tmp_path / "other") == str((tmp_path / "other").resolve())  # outside: absolute
