"""The layer rule of docs/DESIGN: imports inside the package run one way only.

geo/energy → world → plan/sim → mission → link → companion → experiments → cli/commands;
``config`` and ``errors`` sit below everything. A module may import its own layer and the
layers below it, never one above. Checked statically (every import statement, including the
ones inside functions), so a lazy import cannot hide a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "gdgaco_mav"

#: rank of each top-level part of the package; equal ranks may not import each other
#: unless they are the same part.
RANK = {
    "errors": 0, "fileio": 0.25, "config": 0.5,
    "geo": 1, "energy": 1,
    "world": 2,
    "plan": 3, "sim": 3.5,  # sim runs the planner in closed loop, so it sits just above plan
    "mission": 4,
    "link": 5,
    "companion": 6,
    "experiments": 6.5,  # composes the daemon's policy with a simulated vehicle (DESIGN.md "One policy")
    "commands": 7, "cli": 7,
}


def _part(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "gdgaco_mav" or len(parts) < 2:
        return None
    return parts[1]


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), filename=str(path))
    own = ".".join(("gdgaco_mav", *path.relative_to(PACKAGE).with_suffix("").parts))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative import: resolve against this module's package
                base = own.split(".")[: -node.level]  # own ends in the module (or __init__) name
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.append((node.lineno, name))
    return found


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_every_package_part_has_a_rank():
    parts = {p.relative_to(PACKAGE).parts[0].removesuffix(".py") for p in _modules()}
    parts.discard("__init__")
    parts.discard("__main__")
    assert parts <= set(RANK), f"unranked parts: {sorted(parts - set(RANK))}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_run_down_the_layers(path):
    rel = path.relative_to(PACKAGE).parts
    here = rel[0].removesuffix(".py")
    if here in ("__init__", "__main__"):
        return
    bad = []
    for lineno, module in _imports(path):
        there = _part(module)
        if there is None or there == here:
            continue
        if RANK[there] >= RANK[here]:
            bad.append(f"{path.relative_to(PACKAGE)}:{lineno} imports {module} ({here} may not import {there})")
    assert not bad, "\n".join(bad)
