"""No module of pipeline/ or stages/ imports a private name (``_x``, or a module ``_x``) from
another package, at its top or inside a function: a package's private names are its own."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.imports import REPO, _file

ROOTS = ("pipeline", "stages")


def _private(part: str) -> bool:
    return part.startswith("_") and not part.startswith("__")


def _package(module: str) -> Path:
    """The folder of a module's file (a package's ``__init__`` is in its own folder)."""
    return _file(module).relative_to(REPO).parent


def private_imports(source: str, here: Path, label: str) -> list[str]:
    """``label:line -> imported`` for every private name that ``source``, a module of the
    package folder ``here``, takes from another package."""
    out = []
    for node in ast.walk(ast.parse(source, label)):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] not in ROOTS or not any(_private(p) for p in parts):
                continue
            owner = ".".join(parts[:-1]) if _file(".".join(parts[:-1])).is_file() else name
            if _package(owner) != here:
                out.append(f"{label}:{node.lineno} -> {name}")
    return out


def test_no_module_imports_a_private_name_of_another_package():
    found = []
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*.py")):
            rel = path.relative_to(REPO)
            found += private_imports(path.read_text(), rel.parent, str(rel))
    assert found == []


def test_the_check_sees_a_private_import_across_packages():
    """The rule itself: across packages refused, inside one allowed, public names allowed."""
    source = (
        "from pipeline.planning import jitswitch\n"
        "from pipeline.runtime.realization._tracking_jit import track_eval\n"
        "def f():\n"
        "    from pipeline.planning.penalties import _check_weight\n"
        "    import pipeline.planning._minco_jit\n"
    )
    hits = private_imports(source, Path("pipeline/runtime/realization"), "probe.py")
    assert [h.split(" -> ")[1] for h in hits] == [
        "pipeline.planning.penalties._check_weight",
        "pipeline.planning._minco_jit",
    ]
