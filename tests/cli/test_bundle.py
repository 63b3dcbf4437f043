"""``uam-bundle``: keygen, sign, verify, and the refusals (exit 2 with one error line)."""

from __future__ import annotations

import pytest

from pipeline.cli import bundle as cli
from tests.runtime.bundle_support import (  # noqa: F401 (fixtures)
    built_fixture,
    copy_bundle,
    inputs_fixture,
)


def test_keygen_sign_verify_and_refusals(built, tmp_path, capsys):
    priv, pub = tmp_path / "k.pem", tmp_path / "k.pub.pem"
    assert cli.main(["keygen", "--private", str(priv), "--public", str(pub)]) == 0
    assert "keep it secret" in capsys.readouterr().out
    assert cli.main(["keygen", "--private", str(priv), "--public", str(pub)]) == 2
    assert capsys.readouterr().err.startswith("uam-bundle: error: ")
    folder = copy_bundle(built, tmp_path / "bundle")
    assert cli.main(["verify", str(folder), "--pubkey", str(pub)]) == 2
    assert "no signature" in capsys.readouterr().err
    assert cli.main(["sign", str(folder), "--key", str(priv)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {tmp_path / 'bundle.sig'}"
    assert cli.main(["verify", str(folder), "--pubkey", str(pub)]) == 0
    assert "signature good" in capsys.readouterr().out
    (folder / "runtime.json").write_text("{}")  # plain tampering: refused before the signature
    assert cli.main(["verify", str(folder), "--pubkey", str(pub)]) == 2
    assert "(tampered)" in capsys.readouterr().err


def test_a_subcommand_is_required(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([])
    assert exc.value.code == 2 and "required" in capsys.readouterr().err
