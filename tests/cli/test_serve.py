"""``uam-serve``: arguments, refused bundles and the wiring to the server.

The wiring tests replace the server and inference classes that
:mod:`pipeline.runtime.serving.serving` uses by recording stand-ins, so no socket is opened; one
real serve of a bundle is ``tests/runtime/serving/test_serving.py``'s.
"""

from __future__ import annotations

import hashlib
import json
from typing import ClassVar

import pytest

from pipeline.cli import serve
from pipeline.runtime.bundle.manifest import MANIFEST_FILE
from pipeline.runtime.serving import serving
from tests.policy.compact_support import single_thread  # noqa: F401 (a fixture)
from tests.runtime.bundle_support import (  # noqa: F401 (fixtures)
    RUNTIME,
    built_fixture,
    copy_bundle,
    inputs_fixture,
)

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "the following arguments are required: --bundle"),
        (["--bundle", "b", "--port", "70000"], "port must be in [0, 65535]"),
        (["--bundle", "b", "--port", "http"], "not a port number: 'http'"),
        (["--bundle", "b", "--num-steps", "0"], "must be >= 1, got 0"),
    ],
)
def test_bad_arguments_exit_2_saying_why(capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        serve.main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_defaults():
    args = serve.parser().parse_args(["--bundle", "x.tar"])
    assert (args.host, args.port, args.device, args.seed, args.num_steps) == (
        "127.0.0.1",
        8000,
        "cpu",
        0,
        None,
    )
    assert not args.no_strict_versions
    assert (
        serve.parser().parse_args(["--bundle", "b", "--lerobot-policy", "p"]).lerobot_policy == "p"
    )


def test_a_missing_or_tampered_bundle_is_refused_before_serving(tmp_path, capsys, built):
    assert serve.main(["--bundle", str(tmp_path / "absent.tar")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("uam-serve: error: invalid bundle:") and "no such bundle" in err
    root = copy_bundle(built, tmp_path / "b")
    (root / "runtime.json").write_text(json.dumps({**RUNTIME, "chunk_len": 5}))
    assert serve.main(["--bundle", str(root)]) == 2
    err = capsys.readouterr().err
    assert "b/runtime.json: size" in err and "(tampered)" in err


class _Inference:
    made: ClassVar[list] = []

    def __init__(self, policy, processor, *, seed=0, num_steps=None):
        self.policy, self.processor, self.seed, self.num_steps = policy, processor, seed, num_steps
        _Inference.made.append(self)

    @property
    def metadata(self):
        return {"policy_type": self.policy.policy_type}


class _Server:
    made: ClassVar[list] = []

    def __init__(self, inference, host="127.0.0.1", port=8000, metadata=None, token=None):
        self.inference, self.host, self.port, self.metadata = inference, host, port, metadata
        self.token = token
        self.served = False
        _Server.made.append(self)

    def serve_forever(self):
        self.served = True
        raise KeyboardInterrupt  # what Ctrl-C does; the CLI stops cleanly


@pytest.fixture
def stand_ins(monkeypatch):
    monkeypatch.setattr(serving, "PolicyInference", _Inference)
    monkeypatch.setattr(serving, "PolicyServer", _Server)
    _Inference.made, _Server.made = [], []
    return _Inference, _Server


def test_serve_loads_the_verified_bundle_and_serves_its_policy(built, stand_ins):
    argv = ["--bundle", str(built.tar), "--host", "0.0.0.0", "--port", "0", "--seed", "7"]
    assert serve.main([*argv, "--num-steps", "3", "--token", "s3cret"]) == 0
    [inference], [server] = _Inference.made, _Server.made
    assert server.served and server.inference is inference
    assert (server.host, server.port, server.token) == ("0.0.0.0", 0, "s3cret")
    assert (inference.seed, inference.num_steps) == (7, 3)
    assert inference.policy.policy_type == "compact" and not inference.policy.training
    meta = server.metadata
    assert meta["policy_type"] == "compact" and meta["bundle"]["runtime"] == RUNTIME
    sha = hashlib.sha256((built.dir / MANIFEST_FILE).read_bytes()).hexdigest()
    assert meta["bundle"]["manifest_sha256"] == sha
    assert meta["bundle"]["created"]["config_hash"] == "abc123"


def test_beyond_loopback_a_token_is_required_and_read_from_the_environment(
    built, stand_ins, capsys, monkeypatch
):
    monkeypatch.delenv("UAM_SERVE_TOKEN", raising=False)
    for host in ("0.0.0.0", "192.168.1.5", "robot.local"):
        assert serve.main(["--bundle", str(built.tar), "--host", host]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"uam-serve: error: binding '{host}' beyond loopback needs a token")
    assert not _Server.made  # refused before the bundle was even opened
    assert serve.main(["--bundle", str(built.tar), "--host", "0.0.0.0", "--token", " "]) == 2
    assert "the API token must not be empty" in capsys.readouterr().err
    monkeypatch.setenv("UAM_SERVE_TOKEN", "from-env")
    assert serve.main(["--bundle", str(built.tar), "--host", "0.0.0.0"]) == 0
    assert _Server.made[-1].token == "from-env"
    monkeypatch.delenv("UAM_SERVE_TOKEN")
    assert serve.main(["--bundle", str(built.tar), "--host", "::1"]) == 0  # loopback: none
    assert _Server.made[-1].token is None


def test_require_signature_serves_only_a_bundle_the_key_signed(built, stand_ins, capsys, tmp_path):
    from pipeline.runtime.bundle.core import load_bundle
    from pipeline.runtime.bundle.sign import generate_keys, sign_bundle

    generate_keys(tmp_path / "k.pem", tmp_path / "k.pub.pem")
    generate_keys(tmp_path / "other.pem", tmp_path / "other.pub.pem")
    root = copy_bundle(built, tmp_path / "b")
    argv = ["--bundle", str(root), "--require-signature"]
    assert serve.main(argv) == 2
    assert "--require-signature needs --pubkey" in capsys.readouterr().err
    argv += ["--pubkey", str(tmp_path / "k.pub.pem")]
    assert serve.main(argv) == 2
    assert "invalid bundle:" in (err := capsys.readouterr().err) and "no signature" in err
    sign_bundle(load_bundle(root), tmp_path / "other.pem")
    assert serve.main(argv) == 2
    assert "does not verify" in capsys.readouterr().err
    assert not _Server.made
    sign_bundle(load_bundle(root), tmp_path / "k.pem")
    assert serve.main(argv) == 0 and _Server.made[-1].served


def test_a_policy_that_cannot_load_exits_2(tmp_path, built, stand_ins, capsys):
    assert serve.main(["--bundle", str(built.dir), "--device", "no-such-device"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("uam-serve: error: cannot load the policy of") and not _Server.made
