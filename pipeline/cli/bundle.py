"""``uam-bundle``: sign a runtime bundle and check its signature (Ed25519).

    uam-bundle keygen --private signing.pem --public signing.pub.pem
    uam-bundle sign --key signing.pem models/bundle.tar        # writes models/bundle.tar.sig
    uam-bundle verify --pubkey signing.pub.pem models/bundle.tar

``sign`` and ``verify`` load and check the bundle first (manifest, hashes, versions); the
signature covers the manifest, and so every file it hashes
(:mod:`pipeline.runtime.bundle.sign`).  ``uam-serve --require-signature --pubkey PEM``
serves only a bundle that verifies.  Exit status 0 on success, 2 with one ``uam-bundle:
error:`` line otherwise.  ``python -m pipeline.cli.bundle`` is the same command.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from pipeline.cli import fail
from pipeline.runtime.bundle.core import BundleError, load_bundle
from pipeline.runtime.bundle.sign import generate_keys, sign_bundle, verify_bundle

PROG = "uam-bundle"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Sign runtime bundles and verify them.")
    sub = p.add_subparsers(dest="command", required=True)
    keygen = sub.add_parser("keygen", help="make an Ed25519 key pair (PEM files)")
    keygen.add_argument("--private", required=True, help="private key file to write (0600)")
    keygen.add_argument("--public", required=True, help="public key file to write")
    sign = sub.add_parser("sign", help="sign a bundle's manifest (writes <bundle>.sig)")
    sign.add_argument("bundle", help="runtime bundle folder or .tar")
    sign.add_argument("--key", required=True, help="the private key (PEM)")
    sign.add_argument("--out", default=None, help="signature file (default: <bundle>.sig)")
    verify = sub.add_parser("verify", help="check a bundle and its signature")
    verify.add_argument("bundle", help="runtime bundle folder or .tar")
    verify.add_argument("--pubkey", required=True, help="the public key to trust (PEM)")
    verify.add_argument("--signature", default=None, help="default: <bundle>.sig")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(list(argv) if argv is not None else None)
    try:
        if args.command == "keygen":
            generate_keys(args.private, args.public)
            print(f"wrote {args.private} (keep it secret) and {args.public}")
            return 0
        with load_bundle(args.bundle) as bundle:
            if args.command == "sign":
                print(f"wrote {sign_bundle(bundle, args.key, args.out)}")
            else:
                verify_bundle(bundle, args.pubkey, args.signature)
                print(f"{args.bundle}: signature good ({len(bundle.manifest.files)} files)")
    except BundleError as exc:
        return fail(PROG, exc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
