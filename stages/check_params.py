"""DVC stage ``check_params``: ``params.yaml`` checked against the schema, before anything runs.

Every other stage depends on this stage's metrics file, and it depends on every
parameter (``params: - params.yaml:``), so any parameter change runs it first: DVC
deletes a stage's previous outputs just before it runs the stage, and a bad value (``dvc
exp run -S train.steps=abc``) must stop the pipeline here, while those outputs are still
there.  On a bad value it prints the one line ``python -m pipeline.config`` prints and
exits 2, after recording a FAILED pipeline run in MLflow with the error (tag
``pipeline.error``; :func:`pipeline.infra.tracking.record_refused_params`), so a failed
experiment is in the experiment list beside the ones that ran.  Its metrics file says
only ``{"params_valid": 1}``: the same bytes for every valid ``params.yaml``, so the
stages downstream run again only for their own params.

    python -m stages.check_params                # what dvc repro runs
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

from pipeline.config import PARAMS_FILE, ConfigError, load_params
from pipeline.infra import tracking
from pipeline.infra.atomic import write_json
from pipeline.infra.workflow import GATE_STAGE

STAGE = GATE_STAGE
PARAMS = ()  # dvc.yaml: the whole params.yaml (``- params.yaml:``), not a list of keys
ALL_PARAMS = True
CODE = ("pipeline/constants.py", "pipeline/config", "pipeline/infra")  # schema, tracking


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code): none."""
    return []


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file: none."""
    return []


def main(argv: list[str] | None = None) -> int:
    prog = f"python -m stages.{STAGE}"
    try:
        cfg = load_params(PARAMS_FILE)
    except (ConfigError, FileNotFoundError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        record(str(exc))
        return 2
    for path in (cfg.paths.metrics_file(STAGE), cfg.paths.headline_file(STAGE)):
        write_json(path, {"params_valid": 1})
    return 0


def record(error: str) -> None:
    """The refused run in MLflow (module doc); a tracking failure is one more line, not a
    second error in place of the first."""
    try:
        raw = yaml.safe_load(Path(PARAMS_FILE).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return
    try:
        tracking.record_refused_params(STAGE, raw, error)
    except Exception as exc:  # the refusal above is what the user must see
        print(f"python -m stages.{STAGE}: could not record the run: {exc}", file=sys.stderr)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
