"""Serve a bare policy checkpoint folder over OpenPI's websocket protocol (no bundle).

    python -m pipeline.cli.serve_checkpoint --policy DIR [--host 127.0.0.1] [--port 8000]
    python -m pipeline.cli.serve_checkpoint --lerobot-policy DIR      # a stock LeRobot folder

The policy (:func:`pipeline.runtime.serving.serving.checkpoint_inference`) is served by
:class:`pipeline.runtime.serving.server.PolicyServer` until Ctrl-C or SIGTERM, unverified: a robot
serves a verified bundle with ``uam-serve`` instead.  Exit status 2 when the policy cannot
be loaded or a non-loopback ``--host`` has no ``--token``, 1 when the address cannot be
served on (all logged).
"""

from __future__ import annotations

import argparse
import logging

from pipeline.runtime.serving.server import TOKEN_ENV, PolicyServer, server_token
from pipeline.runtime.serving.serving import checkpoint_inference

PROG = "python -m pipeline.cli.serve_checkpoint"
log = logging.getLogger(__name__)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description="Serve a policy checkpoint over OpenPI's websocket protocol."
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--policy", help="checkpoint folder (config.json, ...)")
    which.add_argument("--lerobot-policy", help="a stock LeRobot pretrained_model folder")
    p.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (0: a free one)")
    p.add_argument("--token", default=None, help=f"API key (default ${TOKEN_ENV}; beyond loopback)")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--seed", type=int, default=0, help="seed of the flow noise")
    p.add_argument("--num-steps", type=int, default=None, help="flow steps (default: config)")
    p.add_argument("--log-level", default="INFO")
    return p


def main(argv: list[str] | None = None) -> int:
    """Load the checkpoint and serve it until interrupted; the exit status."""
    args = parser().parse_args(argv)
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    try:
        token = server_token(args.host, args.token)
    except ValueError as exc:
        log.error("%s", exc)
        return 2
    try:
        inference = checkpoint_inference(
            args.policy,
            lerobot_policy=args.lerobot_policy,
            device=args.device,
            seed=args.seed,
            num_steps=args.num_steps,
        )
    except (OSError, ValueError, ImportError, TypeError) as exc:
        log.error("cannot load the policy in %s: %s", args.policy or args.lerobot_policy, exc)
        return 2
    server = PolicyServer(inference, host=args.host, port=args.port, token=token)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        log.info("interrupted")
    except OSError as exc:
        log.error("cannot serve on %s:%d: %s", args.host, args.port, exc)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
