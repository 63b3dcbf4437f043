"""``uam-stats``: recompute a dataset's exact statistics in place.

    uam-stats ROOT [--repo-id ID]          # or python -m pipeline.cli.stats ROOT

Rewrites ``ROOT/meta/stats.json``'s entries of the state, action, anchor and chunk with
:func:`~pipeline.data.lerobot_export.write_exact_stats` (the images' are kept), as the
export writes them.  Stock LeRobot tools (``lerobot-edit-dataset`` delete_episodes, split,
recompute_stats) rewrite the file with their own estimates and without the chunk's
per-action entry that training normalises with; this puts them back.  Prints the file
written, or exits 2 with one ``stats: error:`` line.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.cli import fail
from pipeline.data.lerobot_export import write_exact_stats
from pipeline.data.lerobot_read import load_dataset

PROG = "python -m pipeline.cli.stats"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__)
    p.add_argument("root", type=Path, help="a LeRobot dataset folder written by the export")
    p.add_argument("--repo-id", default="local/dataset", help="LeRobot's name for it")
    args = p.parse_args(argv)
    if not (args.root / "meta" / "info.json").is_file():
        return fail("stats", f"{args.root}: not a LeRobot dataset (no meta/info.json)")
    try:
        path = write_exact_stats(load_dataset(args.root, args.repo_id))
    except (OSError, ValueError, KeyError) as exc:
        return fail("stats", f"{args.root}: {exc}")
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
