"""``python -m pipeline.cli.serve_checkpoint``: a bare checkpoint folder behind the server.

``PolicyServer.serve_forever`` is replaced by a recorder, so no socket is opened; the
server itself is ``tests/runtime/serving/test_server.py``'s.
"""

from __future__ import annotations

import pytest

from pipeline.cli import serve_checkpoint
from pipeline.runtime.serving.server import PolicyServer
from tests.policy.compact_support import single_thread  # noqa: F401 (a fixture)
from tests.runtime.lerobot_support import save_tiny_act

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture
def served(monkeypatch):
    servers = []
    monkeypatch.setattr(PolicyServer, "serve_forever", lambda self: servers.append(self))
    return servers


def test_a_folder_that_is_not_a_checkpoint_is_refused(tmp_path, caplog, served):
    assert serve_checkpoint.main(["--policy", str(tmp_path), "--port", "0"]) == 2
    assert "not a policy checkpoint folder" in caplog.text and not served


def test_a_checkpoint_is_loaded_and_served(tmp_path, served):
    from tests.policy.compact_support import shared_policy
    from tests.runtime.serving.test_inference import tiny_processor

    shared_policy().save_pretrained(tmp_path)
    tiny_processor().save(tmp_path)
    assert (
        serve_checkpoint.main(["--policy", str(tmp_path), "--port", "0", "--num-steps", "3"]) == 0
    )
    (server,) = served
    assert server.host == "127.0.0.1" and server.metadata["policy_type"] == "compact"
    assert server.inference.num_steps == 3


def test_a_stock_lerobot_checkpoint_is_served_and_a_bad_one_refused(tmp_path, served):
    ckpt = save_tiny_act(tmp_path / "act" / "pretrained_model")
    assert serve_checkpoint.main(["--lerobot-policy", str(ckpt), "--port", "0"]) == 0
    assert served[0].metadata["policy_type"] == "lerobot.act"
    (tmp_path / "empty").mkdir()
    assert serve_checkpoint.main(["--lerobot-policy", str(tmp_path / "empty"), "--port", "0"]) == 2


def test_exactly_one_policy_folder_is_required(capsys):
    for argv in ([], ["--policy", "a", "--lerobot-policy", "b"]):
        with pytest.raises(SystemExit) as exc:
            serve_checkpoint.main(argv)
        assert exc.value.code == 2 and "--policy" in capsys.readouterr().err
