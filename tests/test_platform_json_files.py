"""The JSON files a sweep rewrites after each trial: atomic writes, and an unreadable file
set aside (with a warning) rather than taken for an empty one and overwritten."""

from __future__ import annotations

import json

from tte.platform.report.evaluate import earlier_entries
from tte.platform.report.json_files import read_json, write_json


def test_write_is_atomic_and_leaves_no_temporary_file(tmp_path):
    path = tmp_path / "sub" / "evaluation.json"
    write_json(path, {"a": 1})
    write_json(path, {"b": [1, 2]})
    assert json.loads(path.read_text()) == {"b": [1, 2]}
    assert [p.name for p in path.parent.iterdir()] == ["evaluation.json"]


def test_a_truncated_file_is_set_aside_not_emptied(tmp_path, capsys):
    path = tmp_path / "evaluation.json"
    whole = json.dumps({"td3-s0": {"episodes": 20, "first_seed": 10_000, "mean": 1.0}})
    path.write_text(whole[:25])  # a write cut short
    assert read_json(path) == {}
    assert not path.exists() and (tmp_path / "evaluation.json.unreadable").read_text() == whole[:25]
    assert "moved to" in capsys.readouterr().err
    assert read_json(path) == {}  # no file: nothing to set aside
    path.write_text("[1, 2]")  # valid JSON, not an object
    assert read_json(path) == {} and "not an object" in capsys.readouterr().err


def test_earlier_entries_of_a_readable_file_are_kept(tmp_path):
    path = tmp_path / "evaluation.json"
    entry = {"episodes": 20, "first_seed": 10_000, "mean": 1.0}
    write_json(path, {"td3-s0": entry, "td3-s1": {**entry, "first_seed": 7}})
    assert earlier_entries(path, {}, 20, 10_000) == {"td3-s0": entry}
