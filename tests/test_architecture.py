"""The package's shape: data flows one way, so no two modules import each other.

Every import counts, also those inside functions (a loop "closed" by a late import is still a
loop); imports under ``if TYPE_CHECKING:`` are for annotations only and do not run.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "dcdp_capture"


def _modules() -> dict[str, Path]:
    mods = {}
    for f in PACKAGE.rglob("*.py"):
        parts = list(f.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = f
    return mods


def _imports(module: str, path: Path, known: dict[str, Path]) -> set[str]:
    tree = ast.parse(path.read_text())
    typing_only = {id(n) for node in ast.walk(tree)
                   if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING" for n in ast.walk(node)}
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    found = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            name = ".".join(base + ([node.module] if node.module else []))
            found.update(f"{name}.{a.name}" if f"{name}.{a.name}" in known else name for a in node.names)
    return {m for m in found if m in known and m != module}


def test_no_two_modules_import_each_other():
    mods = _modules()
    graph = {m: _imports(m, p, mods) for m, p in mods.items()}
    loops = sorted({tuple(sorted((a, b))) for a, deps in graph.items() for b in deps if a in graph[b]})
    assert not loops, f"modules importing each other: {loops}"


def test_the_checker_sees_imports_inside_functions():
    mods = _modules()
    # trainer imports the CmTL loader at the top, cmtl imports the trainer: one direction each
    assert "dcdp_capture.difuse.checkpoint" in _imports("dcdp_capture.difuse.trainer", mods["dcdp_capture.difuse.trainer"], mods)
    # get_backend builds the fused backend from inside a function
    assert "dcdp_capture.stereo.fused" in _imports("dcdp_capture.stereo.backends", mods["dcdp_capture.stereo.backends"], mods)
