"""Ed25519 signatures of a bundle's manifest: who built it, not only whether it is whole.

The manifest lists the size and sha256 of every file and :func:`~.core.load_bundle`
checks them, so a signature of the manifest's bytes covers the whole bundle: a flipped
weight fails the hashes, and a tampered bundle whose hashes were recomputed changes the
manifest and fails the signature.  The signature is a sidecar JSON file beside the bundle
(``<bundle>.sig``: ``models/bundle.tar.sig``, ``models/bundle.sig``), so signing changes
neither the folder nor the tar's bytes::

    {"format": 1, "algorithm": "ed25519", "manifest_sha256": "...",
     "public_key": "<base64 raw key>", "signature": "<base64>"}

Keys are PEM files (PKCS#8 private key, SubjectPublicKeyInfo public key) made by
:func:`generate_keys`; the private one is written 0600.  The cryptography is the
``cryptography`` package's; nothing here is home-made.  Every failure is a
:class:`~.manifest.BundleError` naming the file.
"""

from __future__ import annotations

import base64
import hashlib
import json
from pathlib import Path

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from pipeline.infra.atomic import write_json, write_with
from pipeline.runtime.bundle.manifest import MANIFEST_FILE, BundleError

SIGNATURE_FORMAT = 1
ALGORITHM = "ed25519"


def signature_path(bundle: str | Path) -> Path:
    """The sidecar signature file of the bundle folder or tar at ``bundle``."""
    bundle = Path(bundle)
    return bundle.with_name(bundle.name + ".sig")


def generate_keys(private_path: str | Path, public_path: str | Path) -> None:
    """A new Ed25519 key pair as PEM files (the private one 0600; neither overwritten)."""
    private_path, public_path = Path(private_path), Path(public_path)
    for path in (private_path, public_path):
        if path.exists():
            raise BundleError(f"{path}: exists already (a key is never overwritten)")
    key = Ed25519PrivateKey.generate()
    private = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    public = key.public_key().public_bytes(
        serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
    )

    write_with(private_path, lambda tmp: Path(tmp).write_bytes(private), mode=0o600)
    write_with(public_path, lambda tmp: Path(tmp).write_bytes(public))


def _load_key(path: str | Path, private: bool):
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise BundleError(f"{path}: cannot read the key ({exc.strerror or exc})") from None
    try:
        if private:
            key = serialization.load_pem_private_key(data, password=None)
        else:
            key = serialization.load_pem_public_key(data)
    except (ValueError, TypeError) as exc:
        kind = "private" if private else "public"
        raise BundleError(f"{path}: not a PEM {kind} key ({exc})") from None
    want = Ed25519PrivateKey if private else Ed25519PublicKey
    if not isinstance(key, want):
        raise BundleError(f"{path}: a {type(key).__name__}, expected an Ed25519 key")
    return key


def _raw_public(key) -> bytes:

    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


def sign_manifest(manifest: bytes, private_key: str | Path) -> dict:
    """The signature record (module doc) of the manifest bytes ``manifest``."""
    key = _load_key(private_key, private=True)
    return {
        "format": SIGNATURE_FORMAT,
        "algorithm": ALGORITHM,
        "manifest_sha256": hashlib.sha256(manifest).hexdigest(),
        "public_key": base64.b64encode(_raw_public(key.public_key())).decode(),
        "signature": base64.b64encode(key.sign(manifest)).decode(),
    }


def sign_bundle(bundle, private_key: str | Path, out: str | Path | None = None) -> Path:
    """Sign the verified :class:`~.core.Bundle` ``bundle`` loaded from ``bundle.source``;
    writes and returns the sidecar (``out``, default :func:`signature_path`)."""
    record = sign_manifest((bundle.root / MANIFEST_FILE).read_bytes(), private_key)
    return write_json(out or signature_path(bundle.source), record)


def verify_manifest(manifest: bytes, signature: str | Path, public_key: str | Path) -> None:
    """BundleError unless ``signature`` (a sidecar file) is ``public_key``'s of ``manifest``."""
    signature = Path(signature)
    if not signature.is_file():
        raise BundleError(f"{signature}: no signature (sign the bundle with uam-bundle sign)")
    try:
        record = json.loads(signature.read_text(encoding="utf-8"))
        if record.get("format") != SIGNATURE_FORMAT or record.get("algorithm") != ALGORITHM:
            raise ValueError(f"format/algorithm {record.get('format')}/{record.get('algorithm')}")
        sig = base64.b64decode(record["signature"], validate=True)
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise BundleError(f"{signature}: not a bundle signature ({exc})") from None
    key = _load_key(public_key, private=False)
    if record.get("manifest_sha256") != hashlib.sha256(manifest).hexdigest():
        raise BundleError(f"{signature}: signs another manifest (the bundle was changed)")
    try:
        key.verify(sig, manifest)
    except InvalidSignature:
        raise BundleError(
            f"{signature}: the signature does not verify with {public_key} "
            "(another key signed it, or the manifest was changed)"
        ) from None


def verify_bundle(bundle, public_key: str | Path, signature: str | Path | None = None) -> None:
    """BundleError unless the loaded ``bundle``'s manifest carries ``public_key``'s signature."""
    manifest = (bundle.root / MANIFEST_FILE).read_bytes()
    verify_manifest(manifest, signature or signature_path(bundle.source), public_key)
