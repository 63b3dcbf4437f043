"""pipeline.infra imports no domain package, not even lazily or through pipeline.config."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.imports import pipeline_imports

INFRA_DIR = Path(__file__).resolve().parents[2] / "pipeline" / "infra"
DOMAIN = (
    "scene",
    "planning",
    "sim",
    "tasks",
    "policy",
    "runtime",
    "scenegraph",
    "eval",
    "aggregate",
    "train",
    "data",
)
MODULES = sorted(p.stem for p in INFRA_DIR.glob("*.py") if p.stem != "__init__")


def test_the_moved_modules_are_all_there():
    expected = {"atomic", "executor", "executor_ray", "memwatch", "progress", "shards"}
    assert {*expected, "tracking", "workflow"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_an_infra_module_imports_no_domain_package(name):
    files = pipeline_imports(f"pipeline.infra.{name}")
    domain = sorted(str(f) for f in files if f.parts[1] in DOMAIN)
    assert domain == [], f"pipeline.infra.{name} imports domain code: {domain}"
