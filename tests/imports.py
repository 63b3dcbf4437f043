"""Which pipeline files a module imports, transitively (static, from the AST): the code a
stage or a shard's fingerprint must list."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
# Workflow scaffolding a stage imports that never changes what it computes.
INFRA = {"infra", "config"}  # pipeline.infra (the package) and pipeline.config


def _file(name: str) -> Path:
    path = REPO / (name.replace(".", "/") + ".py")
    return path if path.is_file() else REPO / name.replace(".", "/") / "__init__.py"


def pipeline_imports(module: str) -> set[Path]:
    """Repository-relative files of the pipeline modules ``module`` imports (INFRA left out)."""
    seen: set[str] = set()
    todo = [module]
    while todo:
        name = todo.pop()
        path = _file(name)
        if name in seen or not path.is_file():
            continue
        seen.add(name)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                todo += [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                todo += [a.name for a in node.names]
    files = set()
    for name in seen:
        parts = name.split(".")
        if parts[0] == "pipeline" and len(parts) > 1 and parts[1] not in INFRA:
            files.add(_file(name))
    return {f.relative_to(REPO) for f in files}
