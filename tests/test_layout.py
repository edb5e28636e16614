"""The package's shape: stages import one way, no circles, no private names across subpackages,
modules of a readable size, and the walk runtime without sympy (read statically with ast)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "hybridwalk"

#: Stage of each top-level module or subpackage: a module may import from its own stage and below.
STAGES = {"errors": 0, "version": 0, "verdicts": 0, "files": 0, "records": 0, "model": 1, "derivation": 2, "walk": 3,
          "bounds": 4, "per_mode": 5, "switched": 6, "synthesis": 7, "tube": 7, "report": 8, "pipeline": 9, "stamps": 9, "walks": 9, "tubes": 9, "tube_tuning": 9, "tube_gains": 9, "tube_plants": 9, "tube_switch": 9, "campaign": 9, "commands": 10,
          "cli": 10}
MAX_LINES = 500
#: Modules still to be split by idea (and the private imports between them); this set only shrinks.
SPLIT_PENDING: set[str] = set()


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = p.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """(imported module, imported names) of every import statement, module- or function-level."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f"{path}: relative import (use absolute hybridwalk.* imports)")
            out.append((node.module or "", [a.name for a in node.names]))
    return out


def _stage(module: str) -> int:
    return STAGES[module.split(".")[1]]


MODULES = _modules()


def test_every_stage_is_known():
    tops = {m.split(".")[1] for m in MODULES if m != "hybridwalk"}
    assert tops <= set(STAGES), tops - set(STAGES)


@pytest.mark.parametrize("name", [m for m in MODULES if m != "hybridwalk"])
def test_imports_go_one_way(name):
    for target, names in _imports(MODULES[name]):
        if not target.startswith("hybridwalk.") and target != "hybridwalk":
            continue
        assert target != "hybridwalk", f"{name} imports the top-level package"
        assert _stage(target) <= _stage(name), f"{name} (stage {_stage(name)}) imports {target} (stage {_stage(target)})"
        private = [n for n in names if n.startswith("_") and n != "__version__"]
        if name not in SPLIT_PENDING and target not in SPLIT_PENDING:
            assert not private, f"{name} imports private {private} from {target}"


@pytest.mark.slow
def test_no_import_circle():
    graph = {m: {t for t, _ in _imports(p) if t in MODULES} for m, p in MODULES.items()}
    for m, deps in graph.items():  # from-imports of a module's names count as imports of the module
        graph[m] = {d for d in deps if d != m}
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in graph[m]:
            if state.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join(path[path.index(d):] + [d]))
            if d not in state:
                visit(d, path + [d])
        state[m] = 2
    for m in graph:
        if m not in state:
            visit(m, [m])


@pytest.mark.parametrize("name", list(MODULES))
def test_modules_are_readable_in_one_sitting(name):
    lines = len(MODULES[name].read_text().splitlines())
    if name in SPLIT_PENDING:
        pytest.skip(f"{name}: {lines} lines, to be split")
    assert lines <= MAX_LINES, f"{name}: {lines} lines (split it by idea)"


@pytest.mark.slow
def test_walk_runtime_loads_no_sympy():
    code = ("import sys, hybridwalk.walk.controller, hybridwalk.walk.sim, hybridwalk.walk.artifacts; "
            "print('sympy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_every_module_is_in_the_api_reference():
    """docs/api/*.md name every module (automodule), so the reference cannot fall behind the code."""
    pages = "".join(p.read_text() for p in (PACKAGE.parent / "docs" / "api").glob("*.md"))
    missing = [m for m, p in MODULES.items() if p.name != "__init__.py" and f".. automodule:: {m}\n" not in pages
               and m not in ("hybridwalk.version",)]
    assert not missing, missing
