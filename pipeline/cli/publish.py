"""``uam-publish``: publish an exported dataset as a local copy, a ``datasets`` table or to the Hub.

    uam-publish ROOT (--to DIR | --hf-dataset DIR | --hub REPO_ID [--token TOKEN]) [--overwrite]
    python -m pipeline.cli.publish ROOT ...      # the same

One of :func:`~pipeline.data.publish.publish_local`,
:func:`~pipeline.data.publish.export_hf_dataset` or :func:`~pipeline.data.publish.push_to_hub`
(the help text is :mod:`pipeline.data.publish`'s); prints where the dataset went, or exits 2
with one ``publish: error:`` line.  The Hub endpoint is read at import: set ``HF_ENDPOINT``
before the process starts.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from pipeline.data import publish
from pipeline.data.publish import PublishError, export_hf_dataset, publish_local, push_to_hub

PROG = "python -m pipeline.cli.publish"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=publish.__doc__)
    p.add_argument("root", type=Path, help="the exported LeRobot dataset folder")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--to", type=Path, metavar="DIR", help="copy the dataset folder to DIR")
    where.add_argument(
        "--hf-dataset", type=Path, metavar="DIR", help="save the whole dataset as a datasets table"
    )
    where.add_argument("--hub", metavar="REPO_ID", help="push to the Hugging Face Hub")
    p.add_argument("--token", default=os.environ.get("HF_TOKEN"), help="default: env HF_TOKEN")
    p.add_argument("--overwrite", action="store_true", help="replace an existing DIR")
    return p


def main(argv: list[str] | None = None) -> int:
    """Publish the dataset where the arguments say and print where it went; the exit status."""
    args = parser().parse_args(argv)
    try:
        if args.to is not None:
            out = publish_local(args.root, args.to, overwrite=args.overwrite)
        elif args.hf_dataset is not None:
            out = export_hf_dataset(args.root, args.hf_dataset, overwrite=args.overwrite)
        else:
            out = push_to_hub(args.root, args.hub, args.token)
    except (PublishError, OSError, ValueError) as exc:
        print(f"publish: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
