"""Each config is stated once (issue 21): no library ``*Settings`` / ``*Config`` dataclass
repeats a schema class's fields, and no schema field is a free-form ``dict``.

The walk imports every module under ``pipeline/`` but :mod:`pipeline.cli` (torch and
mujoco included), so it runs in a child process and hands back the field sets as JSON.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import json
import pkgutil
import subprocess
import sys
import typing
from collections.abc import Mapping

import pytest

from pipeline.config.schema import Config
from tests.imports import REPO

SUFFIXES = ("Settings", "Config")


def schema_classes() -> set[type]:
    """Every dataclass in the tree of :class:`Config` (the schema), Config included."""
    seen: set[type] = set()
    todo = [Config]
    while todo:
        cls = todo.pop()
        if cls in seen:
            continue
        seen.add(cls)
        for hint in typing.get_type_hints(cls).values():
            todo += [a for a in (hint, *typing.get_args(hint)) if dataclasses.is_dataclass(a)]
    return seen


def _name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _fields(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def library_report() -> dict:
    """{"schema": {name: fields}, "library": {name: fields}} of the library's dataclasses
    named ``*Settings`` or ``*Config`` (each in the module that defines it)."""
    import pipeline

    found = {}
    for info in pkgutil.walk_packages(pipeline.__path__, "pipeline."):
        if info.name == "pipeline.cli" or info.name.startswith("pipeline.cli."):
            continue
        module = importlib.import_module(info.name)
        for obj in vars(module).values():
            if (
                isinstance(obj, type)
                and dataclasses.is_dataclass(obj)
                and obj.__module__ == module.__name__
                and obj.__name__.endswith(SUFFIXES)
            ):
                found[_name(obj)] = _fields(obj)
    return {"schema": {_name(c): _fields(c) for c in schema_classes()}, "library": found}


def duplicates(report: dict) -> list[str]:
    """A library class sharing 2+ field names, and at least half of its own, with a schema
    class it is not (module doc)."""
    out = []
    for name, own in report["library"].items():
        if name in report["schema"]:
            continue
        for twin, theirs in report["schema"].items():
            shared = sorted(set(own) & set(theirs))
            if len(shared) >= 2 and 2 * len(shared) >= len(own):
                out.append(f"{name} repeats {twin}: {shared}")
    return out


@pytest.fixture(scope="module")
def report() -> dict:
    code = "import json; from tests.config.test_stated_once import library_report as r; "
    code += "print(json.dumps(r()))"
    run = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout.splitlines()[-1])


def test_no_library_settings_class_repeats_a_schema_class(report):
    assert len(report["library"]) >= 5  # the walk saw the library (scenegraph's settings, ...)
    assert duplicates(report) == []


def test_the_check_sees_a_duplicate_and_spares_the_class_itself():
    report = {
        "schema": {"s.ProjectionConfig": ["back", "ahead", "min_improvement"]},
        "library": {
            "m.ProjectionSettings": ["back", "ahead", "step"],  # 2 of 3 shared: a duplicate
            "m.WideSettings": ["back", "ahead", "a", "b", "c"],  # 2 of 5: its own record
            "s.ProjectionConfig": ["back", "ahead", "min_improvement"],
        },
    }
    assert duplicates(report) == [
        "m.ProjectionSettings repeats s.ProjectionConfig: ['ahead', 'back']"
    ]


def test_no_schema_field_is_a_dict():
    """Every config value is typed: no ``dict`` (or ``Mapping``) field anywhere in the tree."""
    untyped = []
    for cls in schema_classes():
        for name, hint in typing.get_type_hints(cls).items():
            kinds = (hint, typing.get_origin(hint), *typing.get_args(hint))
            if any(k is dict or k is typing.Any or _is_mapping(k) for k in kinds):
                untyped.append(f"{_name(cls)}.{name}: {hint}")
    assert untyped == []


def _is_mapping(kind) -> bool:
    return isinstance(kind, type) and issubclass(kind, Mapping)


# The command lines and the stages' shared entry compose or read the config; the library is
# handed the groups it needs.
MAY_LOAD = ("pipeline/cli/", "pipeline/config/", "pipeline/infra/workflow.py")


def test_no_library_module_loads_the_config_from_disk():
    loaders = {"load_config", "load_params", "compose_dict"}
    found = []
    for path in sorted((REPO / "pipeline").rglob("*.py")):
        rel = path.relative_to(REPO).as_posix()
        if rel.startswith(MAY_LOAD):
            continue
        for node in ast.walk(ast.parse(path.read_text(), rel)):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                "pipeline.config"
            ):
                found += [f"{rel}:{node.lineno} {a.name}" for a in node.names if a.name in loaders]
    assert found == []
