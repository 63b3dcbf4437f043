"""Ed25519 signatures of runtime bundles: good, bad, missing, and a re-hashed tampering."""

from __future__ import annotations

import hashlib
import json
import os

import pytest

from pipeline.runtime.bundle.core import BundleError, load_bundle, write_tar
from pipeline.runtime.bundle.manifest import MANIFEST_FILE
from pipeline.runtime.bundle.sign import (
    generate_keys,
    sign_bundle,
    signature_path,
    verify_bundle,
)
from tests.runtime.bundle_support import (  # noqa: F401 (fixtures)
    built_fixture,
    copy_bundle,
    inputs_fixture,
)


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    folder = tmp_path_factory.mktemp("keys")
    generate_keys(folder / "a.pem", folder / "a.pub.pem")
    generate_keys(folder / "b.pem", folder / "b.pub.pem")
    return folder


def _rehash(root, rel: str) -> None:
    """Change a file and rewrite the manifest's size and sha256 of it: integrity holds."""
    path = root / rel
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    manifest = json.loads((root / MANIFEST_FILE).read_text())
    for entry in manifest["files"]:
        if entry["path"] == rel:
            entry["sha256"], entry["size"] = hashlib.sha256(data).hexdigest(), len(data)
    (root / MANIFEST_FILE).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")


def test_keys_are_pem_the_private_one_0600_and_never_overwritten(keys):
    assert (keys / "a.pem").read_bytes().startswith(b"-----BEGIN PRIVATE KEY-----")
    assert (keys / "a.pub.pem").read_bytes().startswith(b"-----BEGIN PUBLIC KEY-----")
    assert os.stat(keys / "a.pem").st_mode & 0o777 == 0o600
    with pytest.raises(BundleError, match=r"a\.pem: exists already"):
        generate_keys(keys / "a.pem", keys / "new.pub.pem")


def test_a_signed_folder_and_tar_verify_and_the_bytes_of_the_bundle_do_not_change(
    built, keys, tmp_path
):
    tar = tmp_path / "bundle.tar"
    tar.write_bytes(built.tar.read_bytes())
    before = tar.read_bytes()
    with load_bundle(tar) as bundle:
        sig = sign_bundle(bundle, keys / "a.pem")
    assert sig == signature_path(tar) == tmp_path / "bundle.tar.sig"
    assert tar.read_bytes() == before
    record = json.loads(sig.read_text())
    assert record["algorithm"] == "ed25519" and record["format"] == 1
    verify_bundle(load_bundle(tar), keys / "a.pub.pem")
    folder = copy_bundle(built, tmp_path / "folder")
    with load_bundle(folder) as bundle:
        sign_bundle(bundle, keys / "b.pem")
        verify_bundle(bundle, keys / "b.pub.pem", tmp_path / "folder.sig")


def test_another_key_a_missing_or_broken_signature_are_refused(built, keys, tmp_path):
    folder = copy_bundle(built, tmp_path / "bundle")
    bundle = load_bundle(folder)
    with pytest.raises(BundleError, match=r"bundle\.sig: no signature"):
        verify_bundle(bundle, keys / "a.pub.pem")
    sign_bundle(bundle, keys / "a.pem")
    with pytest.raises(BundleError, match=r"does not verify with .*b\.pub\.pem"):
        verify_bundle(bundle, keys / "b.pub.pem")
    record = json.loads(signature_path(folder).read_text())
    record["signature"] = record["signature"][:-4] + "AAA="
    signature_path(folder).write_text(json.dumps(record))
    with pytest.raises(BundleError, match="does not verify"):
        verify_bundle(bundle, keys / "a.pub.pem")
    signature_path(folder).write_text("{not json")
    with pytest.raises(BundleError, match="not a bundle signature"):
        verify_bundle(bundle, keys / "a.pub.pem")
    sign_bundle(bundle, keys / "a.pem")
    with pytest.raises(BundleError, match="not a PEM public key"):
        verify_bundle(bundle, keys / "a.pem")  # the private file as the public key
    with pytest.raises(BundleError, match="cannot read the key"):
        sign_bundle(bundle, tmp_path / "absent.pem")


def test_a_tampered_bundle_with_recomputed_hashes_loads_but_fails_its_signature(
    built, keys, tmp_path
):
    folder = copy_bundle(built, tmp_path / "bundle")
    with load_bundle(folder) as bundle:
        sign_bundle(bundle, keys / "a.pem")
    weights = next(f.path for f in built.manifest.files if f.path.endswith(".safetensors"))
    _rehash(folder, weights)
    tampered = load_bundle(folder)  # integrity alone cannot tell: the hashes match
    with pytest.raises(BundleError, match="signs another manifest"):
        verify_bundle(tampered, keys / "a.pub.pem")
    tar = write_tar(folder, tmp_path / "t.tar")  # the same through a tar
    signature_path(tar).write_bytes(signature_path(folder).read_bytes())
    with pytest.raises(BundleError, match="signs another manifest"):
        verify_bundle(load_bundle(tar), keys / "a.pub.pem")
