"""The JSON files a sweep rewrites as its trials finish (``evaluation.json``, ``skip_map.json``).

Each is rewritten whole, from the driver, after every trial: a kill mid-write must not leave
half a file, and a file that cannot be read must not be taken for an empty one (the next
write would drop every entry it held).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any


def write_json(path: Path, content: Any, indent: int = 2) -> None:
    """``content`` as JSON at ``path``, atomically (a sibling temporary file, then renamed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(content, indent=indent))
    tmp.replace(path)


def read_json(path: Path) -> dict[str, Any]:
    """The JSON object at ``path`` (``{}`` if there is no file).  A file that is not a JSON
    object is moved aside to ``<name>.unreadable`` with a warning, so nothing rewrites it."""
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        content = json.loads(path.read_text())
        if isinstance(content, dict):
            return content
        problem = f"holds a {type(content).__name__}, not an object"
    except ValueError as exc:
        problem = f"is not valid JSON ({exc})"
    aside = path.with_name(f"{path.name}.unreadable")
    path.replace(aside)
    print(f"[tte] warning: {path} {problem}: moved to {aside}; its entries are not kept",
          file=sys.stderr, flush=True)
    return {}
