"""The command lines sit on top: no module of pipeline/ (outside pipeline/cli/) or stages/
imports ``pipeline.cli`` or anything under it, at its top or inside a function, and every
console script of ``pyproject.toml`` is a ``main`` of ``pipeline.cli``."""

from __future__ import annotations

import ast
import importlib
import tomllib
from pathlib import Path

from tests.imports import REPO

CLI = "pipeline.cli"
CLI_DIR = REPO / "pipeline" / "cli"
ROOTS = ("pipeline", "stages")


def _is_cli(name: str) -> bool:
    return name == CLI or name.startswith(f"{CLI}.")


def _absolute(node: ast.ImportFrom, package: str) -> str:
    """The module a ``from`` import names, a relative one resolved against ``package``."""
    if node.level == 0:
        return node.module or ""
    parts = package.split(".")
    base = parts[: len(parts) - node.level + 1]
    return ".".join([*base, node.module] if node.module else base)


def cli_imports(source: str, label: str, package: str = "") -> list[str]:
    """``label:line -> imported`` for every import of ``pipeline.cli`` (or below) in ``source``
    (a module of the dotted ``package``), wherever it is: ``import pipeline.cli.x``, ``from
    pipeline.cli import x``, ``from pipeline import cli``, ``from ..cli import x``."""
    out = []
    for node in ast.walk(ast.parse(source, label)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = _absolute(node, package)
            inside = _is_cli(module)  # from pipeline.cli(.x) import ...: the module itself
            names = [module] if inside else [f"{module}.{a.name}" for a in node.names]
        else:
            continue
        out += [f"{label}:{node.lineno} -> {n}" for n in names if _is_cli(n)]
    return out


def _library_files() -> list[Path]:
    files = [p for root in ROOTS for p in sorted((REPO / root).rglob("*.py"))]
    return [p for p in files if CLI_DIR not in p.parents]


def test_no_library_module_or_stage_imports_the_command_lines():
    files = _library_files()
    assert REPO / "pipeline" / "demo.py" in files and REPO / "stages" / "scenes.py" in files
    found = []
    for path in files:
        rel = path.relative_to(REPO)
        found += cli_imports(path.read_text(), str(rel), ".".join(rel.parent.parts))
    assert found == []


def test_the_check_sees_every_form_of_import():
    source = (
        "import pipeline.cli.demo\n"
        "from pipeline.cli import serve\n"
        "from pipeline import cli\n"
        "from pipeline.client import x\n"
        "import pipeline.runtime.serving.client\n"
        "from ..runtime import skill\n"
        "def f():\n"
        "    from pipeline.cli.run_skill import main\n"
        "    from ..cli import publish\n"
        "    from .. import cli\n"
    )
    hits = [h.split(" -> ")[1] for h in cli_imports(source, "probe.py", "pipeline.scenegraph")]
    assert hits == [
        "pipeline.cli.demo",
        "pipeline.cli",
        "pipeline.cli",
        "pipeline.cli.run_skill",
        "pipeline.cli",
        "pipeline.cli",
    ]


def test_every_console_script_is_a_main_of_pipeline_cli():
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert {"uam-demo", "uam-compare", "uam-serve", "uam-run-skill", "uam-run-mission"} <= set(
        scripts
    )
    for name, target in scripts.items():
        module, _, func = target.partition(":")
        assert module.startswith(f"{CLI}."), f"{name} = {target!r} is not in {CLI}"
        assert func == "main", f"{name} = {target!r} does not call main"
        assert callable(getattr(importlib.import_module(module), func)), f"{name}: {target}"


def test_every_command_module_runs_as_python_m():
    for path in sorted(CLI_DIR.glob("*.py")):
        if path.name == "__init__.py":
            continue
        tree = ast.parse(path.read_text(), str(path))
        guards = [
            n for n in tree.body if isinstance(n, ast.If) and "__main__" in ast.unparse(n.test)
        ]
        assert [ast.unparse(g.body[0]) for g in guards] == ["raise SystemExit(main())"], path.name
