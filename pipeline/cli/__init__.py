"""The console entry points: thin argparse wrappers that parse, call, print and exit.

Each module here is one command, runnable as ``python -m pipeline.cli.<name>`` and named
in ``[project.scripts]`` of ``pyproject.toml`` where it has a ``uam-*`` name: ``demo``
(``uam-demo``), ``compare`` (``uam-compare``), ``serve`` (``uam-serve``), ``run_skill``
(``uam-run-skill``), ``run_mission`` (``uam-run-mission``), ``expert_demo``
(``uam-expert-demo``), ``publish`` (``uam-publish``), ``stats`` (``uam-stats``: a dataset's
exact statistics again), ``bundle`` (``uam-bundle``: sign and verify bundles) and
``serve_checkpoint`` (a bare checkpoint folder behind the policy server, ``python -m``
only).  A module holds its
parser and ``main(argv=None) -> int``, which parses the arguments, calls library
functions, prints their results and returns the exit status; anything that computes,
builds, writes files or runs trials is a library function outside this package.

The dependency goes one way: no library module imports pipeline.cli (nor do the DVC
stages in ``stages/``), so a command can change without touching what it calls;
``tests/cli/test_layering.py`` walks every import to hold the code to that.  :func:`fail`
is the one way a command refuses its input.
"""

from __future__ import annotations

import sys


def fail(prog: str, message: object) -> int:
    """Print ``<prog>: error: <message>`` to stderr (argparse's form); returns 2, the exit
    status of every command's refused input."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 2
