"""What the perception modules may load: the estimators never the truth, and the numpy-only
ones no MuJoCo (``pipeline/perception/__init__.py``)."""

from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from tests.imports import REPO

ESTIMATORS = ("estimate", "camera", "visibility", "observe")
NUMPY_ONLY = ("estimate", "camera", "visibility")


def _imports(module: str) -> list[str]:
    path = REPO / "pipeline" / "perception" / f"{module}.py"
    names = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module:
            names += [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names += [a.name for a in node.names]
    return names


@pytest.mark.parametrize("module", ESTIMATORS)
def test_the_estimators_never_import_the_truth(module):
    names = _imports(module)
    assert names and not [n for n in names if n.startswith("pipeline.perception.truth")]


def test_the_numpy_only_modules_load_no_mujoco():
    modules = ", ".join(f"pipeline.perception.{m}" for m in NUMPY_ONLY)
    code = f"import sys, {modules}; sys.exit('mujoco' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, check=False)
    assert done.returncode == 0


def test_the_package_init_imports_nothing():
    init = REPO / "pipeline" / "perception" / "__init__.py"
    body = ast.parse(init.read_text()).body
    assert not [n for n in body if isinstance(n, ast.Import | ast.ImportFrom)]
