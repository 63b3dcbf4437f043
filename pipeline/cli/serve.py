"""``uam-serve``: serve the policy of a verified runtime bundle.

    uam-serve --bundle models/bundle.tar [--host 127.0.0.1] [--port 8000] [--device cpu] \\
        [--lerobot-policy PATH] [--token KEY] [--require-signature --pubkey PEM]

The bundle (folder or tar) is loaded and checked first (manifest, hashes,
versions; :func:`pipeline.runtime.bundle.core.load_bundle`), so a robot never serves
a tampered, incomplete or mismatched policy; then its policy is served over
the websocket protocol of :class:`pipeline.runtime.serving.server.PolicyServer`, with
the bundle's provenance and runtime parameters added to the metadata a client
receives on connect (:func:`pipeline.runtime.serving.serving.make_server`).  ``--lerobot-policy``
serves a stock LeRobot ``pretrained_model`` folder (:mod:`pipeline.runtime.serving.lerobot_stock`)
in place of the bundle's policy, with the bundle's runtime parameters and provenance beside
it in the metadata.  A ``--host`` other than loopback needs ``--token`` (or
``$UAM_SERVE_TOKEN``), which every client must then send.  ``--require-signature
--pubkey PEM`` serves only a bundle whose manifest that key signed (``uam-bundle sign``;
:mod:`pipeline.runtime.bundle.sign`).  Exit status 2 with one
``uam-serve: error:`` line when the bundle or the policy cannot be loaded.  ``python -m
pipeline.cli.serve`` is the same command.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence

from pipeline.cli import fail
from pipeline.runtime.bundle.core import BundleError, load_bundle
from pipeline.runtime.bundle.sign import verify_bundle
from pipeline.runtime.serving.server import TOKEN_ENV, server_token
from pipeline.runtime.serving.serving import make_server

PROG = "uam-serve"
log = logging.getLogger(__name__)


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in [0, 65535] (0: a free one), got {port}")
    return port


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description="Serve the policy of a verified runtime bundle."
    )
    p.add_argument("--bundle", required=True, help="runtime bundle folder or .tar (stage bundle)")
    p.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    p.add_argument(
        "--token",
        default=None,
        help=f"API key every client must send (default ${TOKEN_ENV}); needed beyond loopback",
    )
    p.add_argument("--port", type=_port, default=8000, help="port (default 8000; 0: a free one)")
    p.add_argument("--device", default="cpu", help="torch device of the policy (default cpu)")
    p.add_argument("--seed", type=int, default=0, help="seed of the flow noise (default 0)")
    p.add_argument("--num-steps", type=_positive, default=None, help="flow steps (default: config)")
    p.add_argument(
        "--lerobot-policy",
        default=None,
        metavar="PATH",
        help="serve this stock LeRobot pretrained_model folder, not the bundle's policy",
    )
    p.add_argument(
        "--no-strict-versions",
        action="store_true",
        help="accept a bundle built with another torch/mujoco/numpy major.minor (logged)",
    )
    p.add_argument(
        "--require-signature",
        action="store_true",
        help="serve only a bundle signed by --pubkey's key (uam-bundle sign)",
    )
    p.add_argument("--pubkey", default=None, help="the Ed25519 public key (PEM) to trust")
    p.add_argument("--signature", default=None, help="the signature file (default: <bundle>.sig)")
    p.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Load and verify the bundle, then serve its policy until Ctrl-C; the exit status."""
    args = parser().parse_args(list(argv) if argv is not None else None)
    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    if args.require_signature and not args.pubkey:
        return fail(PROG, "--require-signature needs --pubkey (the key to trust)")
    try:
        token = server_token(args.host, args.token)
    except ValueError as exc:
        return fail(PROG, str(exc))
    try:
        bundle = load_bundle(args.bundle, strict_versions=not args.no_strict_versions)
        if args.require_signature:
            verify_bundle(bundle, args.pubkey, args.signature)
    except BundleError as exc:
        return fail(PROG, f"invalid bundle: {exc}")
    with bundle:
        try:
            server = make_server(
                bundle,
                host=args.host,
                port=args.port,
                device=args.device,
                seed=args.seed,
                num_steps=args.num_steps,
                lerobot_policy=args.lerobot_policy,
                token=token,
            )
        except (OSError, ValueError, ImportError, TypeError, RuntimeError) as exc:
            return fail(
                PROG, f"cannot load the policy of {args.lerobot_policy or args.bundle}: {exc}"
            )
        log.info("bundle %s verified (%d files)", args.bundle, len(bundle.manifest.files))
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            log.info("interrupted; stopping")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
