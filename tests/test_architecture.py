"""The architecture, checked statically from the ``import`` / ``from`` statements (those
inside functions too) of every module under algorithms/, envs/, experts/, platform/ and
sweeps/:

- no import cycle among the ``tte.*`` modules;
- the reporting side (``tte.platform.report``) and the checkpoint reader imports neither Ray
  (so no RLlib) nor the runner (``tte.platform.run``) nor ``tte.algorithms.rllib``;
- MLflow tracking (``tte.platform.track``) never imports the runner;
- no module is over 450 lines.

An edge ``a -> b`` is a statement in ``a`` that imports ``b`` (``from tte.x import y``: the
module ``tte.x.y`` if there is one, else ``tte.x``).  That importing ``tte.x.y`` also runs
``tte/x/__init__.py`` is not an edge here: a package's ``__init__`` may import its own
modules (its public API) without making every module of it depend on all the others.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = {"algorithms": "tte.algorithms", "envs": "tte.envs", "experts": "tte.experts",
            "platform": "tte.platform", "sweeps": "tte.sweeps"}
MAX_LINES = 450


@cache
def modules() -> dict[str, Path]:
    """Every ``tte.*`` module of the five folders -> its file."""
    out = {}
    for folder, package in PACKAGES.items():
        for path in sorted((REPO / folder).rglob("*.py")):
            parts = list(path.relative_to(REPO / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([package, *parts])] = path
    return out


def _package_of(module: str) -> str:
    return module if modules()[module].name == "__init__.py" else module.rpartition(".")[0]


@cache
def imports(module: str) -> tuple[tuple[str, int], ...]:
    """``(imported name, line)`` of every import statement of ``module``, anywhere in it:
    ``import a.b`` gives ``a.b``, ``from a.b import c`` gives ``a.b.c`` (a module or a
    name in ``a.b``); relative imports are made absolute."""
    tree = ast.parse(modules()[module].read_text(), str(modules()[module]))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = _package_of(module).split(".")
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out += [(f"{base}.{alias.name}", node.lineno) for alias in node.names]
    return tuple(out)


def _resolve(name: str) -> str | None:
    """The ``tte.*`` module an imported name is (or is in), None outside the project."""
    while name and name not in modules():
        name = name.rpartition(".")[0]
    return name or None


@cache
def graph() -> dict[str, frozenset[str]]:
    """``module -> the tte.* modules it imports``."""
    return {m: frozenset(t for name, _ in imports(m) if (t := _resolve(name)) and t != m)
            for m in modules()}


def find_cycle(edges: dict[str, frozenset[str]]) -> list[str] | None:
    """One cycle ``[a, b, ..., a]`` of the directed graph, or None (depth-first search)."""
    done: set[str] = set()
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if nxt in path:
                return path[path.index(nxt):] + [nxt]
            if nxt not in done and (cycle := visit(nxt)):
                return cycle
        done.add(path.pop())
        return None

    for root in sorted(edges):
        if root not in done and (cycle := visit(root)):
            return cycle
    return None


def reachable(start: str) -> set[str]:
    """``start`` and every tte.* module it imports, directly or not."""
    seen, todo = {start}, [start]
    while todo:
        for nxt in graph()[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def forbidden_imports(sources: list[str], forbidden: tuple[str, ...]) -> list[str]:
    """``"module:line imports name (via a -> b)"`` for each import of a ``forbidden``
    package by one of ``sources`` or by a tte.* module they import, directly or not."""
    found = []
    for source in sources:
        for module in sorted(reachable(source)):
            for name, line in imports(module):
                target = _resolve(name) or name
                if any(_under(target, f) or _under(name, f) for f in forbidden):
                    via = "" if module == source else f" (imported by {source})"
                    found.append(f"{module}:{line} imports {name}{via}")
    return sorted(set(found))


def under(prefix: str) -> list[str]:
    return sorted(m for m in modules() if _under(m, prefix))


# ----------------------------------------------------------------------------- the checker


def test_the_checker_finds_cycles_and_reads_every_import():
    assert find_cycle({"a": frozenset({"b"}), "b": frozenset({"c"}), "c": frozenset({"a"})}) \
        == ["a", "b", "c", "a"]
    assert find_cycle({"a": frozenset({"b", "c"}), "b": frozenset({"c"}), "c": frozenset()}) is None
    assert find_cycle({"a": frozenset({"a"})}) == ["a", "a"]
    # an import inside a function counts, `from x import module` names the module
    names = {n for n, _ in imports("tte.platform.cli")}
    assert "tte.platform.run.runner.run_sweep" in names  # inside cmd_sweep
    assert "tte.platform.run.runner" in graph()["tte.platform.cli"]
    assert "tte.platform.report.archive" in graph()["tte.platform.report.load"]
    assert {"tte.platform.report", "tte.platform.run", "tte.platform.track",
            "tte.platform.cli", "tte.platform.locations"} <= set(modules())


# ----------------------------------------------------------------------------- the rules


def test_no_import_cycle():
    cycle = find_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_reports_and_the_checkpoint_reader_import_neither_ray_nor_the_runner():
    """Figures, tables, the archive, evaluation and the skip map work from MLflow, the
    archive and checkpoints alone: no Ray (so no RLlib), no runner."""
    sources = under("tte.platform.report") + ["tte.algorithms.checkpoint", "tte.algorithms.policy"]
    assert len(sources) > 10
    found = forbidden_imports(sources, ("ray", "tte.platform.run", "tte.algorithms.rllib"))
    assert not found, "\n".join(found)


def test_tracking_never_imports_the_runner():
    sources = under("tte.platform.track")
    assert sources
    found = forbidden_imports(sources, ("tte.platform.run",))
    assert not found, "\n".join(found)


def test_no_module_is_over_the_line_limit():
    long = {str(path.relative_to(REPO)): n for path in modules().values()
            if (n := len(path.read_text().splitlines())) > MAX_LINES}
    assert not long, f"over {MAX_LINES} lines: " + ", ".join(
        f"{p} ({n})" for p, n in sorted(long.items(), key=lambda kv: -kv[1]))


@pytest.mark.parametrize("package", ["run", "track", "report"])
def test_platform_sub_packages_are_packages_and_platform_is_not(package):
    assert (REPO / "platform" / package / "__init__.py").is_file()
    assert not (REPO / "platform" / "__init__.py").exists()


def test_pyproject_lists_every_package():
    """A non-editable install ships exactly the packages pyproject.toml names, each from
    its folder, with the cluster configs."""
    import tomllib

    setup = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {m: str(path.parent.relative_to(REPO)) for m, path in modules().items()
               if path.name == "__init__.py"}
    folders["tte.platform"] = "platform"  # a namespace folder: no __init__.py
    assert sorted(setup["packages"]) == sorted(folders)
    assert setup["package-dir"] == folders
    assert setup["package-data"]["tte.platform"] == ["cluster/*.yaml"]
    assert list((REPO / "platform" / "cluster").glob("*.yaml"))
