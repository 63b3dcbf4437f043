"""``uam-expert-demo``: one planned and executed expert episode per skill, with image strips.

    uam-expert-demo --out data/expert_demo [--seed 0] [--skills grasp_bottle ...] [--size 224]
    python -m pipeline.cli.expert_demo --out data/expert_demo      # the same

Writes a PNG strip per skill and ``summary.json`` to ``--out``
(:func:`pipeline.expert_demo.run_expert_demo`) and prints one line per skill as it ends.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline import constants as C
from pipeline.expert_demo import run_expert_demo

DESCRIPTION = (
    "Plan and execute one expert episode of every local skill, with image strips (issue 3)."
)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=DESCRIPTION)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--skills", nargs="+", default=list(C.SKILLS), choices=C.SKILLS)
    p.add_argument("--size", type=int, default=224, help="camera image size (pixels)")
    return p


def _print_entry(skill: str, entry: dict) -> None:
    times = f"plan {entry['planning_s']:.2f}s exec {entry['execution_s']:.2f}s"
    print(f"{skill:<18} {entry['reason']:<40} {times}", flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run the expert demo, printing each skill's outcome; the exit status."""
    args = parser().parse_args(argv)
    run_expert_demo(args.out, args.seed, args.skills, args.size, on_skill=_print_entry)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
