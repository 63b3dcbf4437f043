"""``uam-demo``: the foundation demo into a folder, its summary printed as JSON.

    uam-demo --out outputs/demo [demo.seed=7 demo.task=grasp_bottle ...]
    python -m pipeline.cli.demo --out outputs/demo      # the same (``make demo``)

The settings are the typed configuration with the given Hydra overrides
(:func:`pipeline.config.load_config`); the demo itself is :func:`pipeline.demo.run_demo`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pipeline.config import load_config
from pipeline.demo import run_demo

DESCRIPTION = "The foundation demo (``make demo``; outside the DVC pipeline)."


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=DESCRIPTION)
    p.add_argument("--out", type=Path, default=Path("outputs/demo"), help="output folder")
    p.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. demo.seed=3")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the demo of the composed configuration and print its summary; the exit status."""
    args = parser().parse_args(argv)
    summary = run_demo(load_config(args.overrides), args.out)
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
