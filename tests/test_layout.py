"""The package map holds: each package (or subpackage) imports none of the packages its
``__init__`` says it must not, at a module's top or inside a function (``docs/architecture.md``,
"Packages").  Only the module's own import statements count, not what they import in turn."""

from __future__ import annotations

import ast

import pytest

from tests.imports import REPO

# package -> the packages none of its modules may import (dotted prefixes)
FORBIDDEN = {
    "pipeline.planning": (
        "pipeline.scene",
        "pipeline.tasks",
        "pipeline.expert",
        "pipeline.sim",
        "pipeline.runtime",
        "pipeline.scenegraph",
    ),
    "pipeline.expert": (
        "pipeline.sim",
        "pipeline.runtime",
        "pipeline.scenegraph",
        "pipeline.policy",
    ),
    "pipeline.scenegraph": (
        "pipeline.eval",
        "pipeline.aggregate",
        "pipeline.baseline",
        "pipeline.train",
        "pipeline.policy",
        "pipeline.cli",
    ),
    "pipeline.scenegraph.graph": ("pipeline.scenegraph.language", "pipeline.scenegraph.mission"),
    "pipeline.scenegraph.navigation": (
        "pipeline.scenegraph.language",
        "pipeline.scenegraph.mission",
    ),
    "pipeline.scenegraph.language": (
        "pipeline.scenegraph.navigation",
        "pipeline.scenegraph.mission",
    ),
    "pipeline.runtime": (
        "pipeline.scenegraph",
        "pipeline.baseline",
        "pipeline.eval",
        "pipeline.aggregate",
        "pipeline.cli",
    ),
    "pipeline.runtime.realization": ("pipeline.runtime.serving", "pipeline.runtime.bundle"),
    "pipeline.runtime.bundle": (
        "pipeline.runtime.episode",
        "pipeline.runtime.realization",
        "pipeline.train",
        "pipeline.infra.tracking",
    ),
    "pipeline.baseline": ("pipeline.eval", "pipeline.aggregate", "pipeline.train", "pipeline.cli"),
    "pipeline.perception": (
        "pipeline.scenegraph",
        "pipeline.eval",
        "pipeline.train",
        "pipeline.policy",
        "pipeline.cli",
        "pipeline.aggregate",
    ),
}


def _imports(source: str, label: str) -> list[tuple[int, str]]:
    """(line, dotted name) of every absolute import in ``source``, wherever it is, with the
    imported names of a ``from`` import."""
    out = []
    for node in ast.walk(ast.parse(source, label)):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out += [(node.lineno, node.module)]
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
    return out


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(f"{prefix}.")


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_a_package_imports_none_of_what_it_must_not(package):
    folder = REPO / package.replace(".", "/")
    files = sorted(folder.rglob("*.py"))
    assert files, f"{package}: no modules under {folder}"
    found = sorted(
        f"{p.relative_to(REPO)}:{line} -> {name}"
        for p in files
        for line, name in _imports(p.read_text(), str(p))
        if any(_under(name, bad) for bad in FORBIDDEN[package])
    )
    assert found == [], f"{package} imports what it must not:\n" + "\n".join(found)


def test_the_check_sees_a_lazy_import_and_a_from_import_of_a_module():
    source = (
        "import numpy as np\n"
        "from pipeline import sim\n"
        "def f():\n"
        "    from pipeline.sim.runner import EpisodeRunner\n"
    )
    names = [n for _, n in _imports(source, "probe.py")]
    hits = [n for n in names if _under(n, "pipeline.sim")]
    assert hits == ["pipeline.sim", "pipeline.sim.runner", "pipeline.sim.runner.EpisodeRunner"]
    assert not _under("pipeline.simulator", "pipeline.sim")
