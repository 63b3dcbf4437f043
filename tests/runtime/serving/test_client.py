"""``PolicyClient`` and ``InProcessClient``: one interface, the same timing keys, clear errors."""

from __future__ import annotations

import time

import numpy as np
import pytest
import websockets

from pipeline.runtime.serving import server as S
from pipeline.runtime.serving.client import InProcessClient, PolicyClient, RemoteError
from tests.runtime.serving.test_server import StubInference

X = {"x": np.ones(3, np.float32)}


class SlowStub(StubInference):
    def infer(self, obs: dict) -> dict:
        time.sleep(0.5)
        return super().infer(obs)


@pytest.fixture(scope="module")
def server():
    with S.PolicyServer(StubInference(), port=0) as srv:
        yield srv


def _keys(out: dict) -> dict[str, set[str]]:
    return {k: set(v) if isinstance(v, dict) else set() for k, v in out.items()}


def test_remote_and_in_process_clients_give_the_same_keys(server):
    with PolicyClient(port=server.port) as remote, InProcessClient(StubInference()) as local:
        assert remote.metadata == local.metadata == remote.get_server_metadata()
        firsts = remote.infer(X), local.infer(X)
        seconds = remote.infer(X), local.infer(X)
    assert _keys(firsts[0]) == _keys(firsts[1])
    assert _keys(seconds[0]) == _keys(seconds[1])
    assert "prev_total_ms" not in firsts[1]["server_timing"]
    assert seconds[1]["server_timing"]["prev_total_ms"] >= 0
    for out in (*firsts, *seconds):
        assert out["actions"].shape == (10, 8) and out["actions"][0, 0] == 3.0
        assert out["client_timing"]["round_trip_ms"] >= out["server_timing"]["infer_ms"] >= 0


def test_errors_raise_remote_error_with_the_message(server):
    with PolicyClient(port=server.port) as remote:
        with pytest.raises(RemoteError, match="x: expected a"):
            remote.infer({"x": np.ones(2)})
        assert remote.infer(X)["actions"].shape == (10, 8)  # still connected
    local = InProcessClient(StubInference())
    with pytest.raises(RemoteError, match="x: expected a") as info:
        local.infer({"x": 1})
    assert isinstance(info.value.__cause__, ValueError)
    assert issubclass(RemoteError, RuntimeError)


def test_uri_forms_and_refused_connection(server):
    with PolicyClient(host=f"ws://127.0.0.1:{server.port}", port=None) as client:
        assert client.infer(X)["actions"].shape == (10, 8)
    with PolicyClient(host="127.0.0.1", port=server.port) as client:
        assert client.uri == f"ws://127.0.0.1:{server.port}"
    with pytest.raises(ConnectionError, match="cannot connect"):
        PolicyClient(port=1, timeout=2)


def test_a_late_reply_times_out_and_closes_the_connection():
    with S.PolicyServer(SlowStub(), port=0) as srv, PolicyClient(port=srv.port, timeout=0.1) as c:
        with pytest.raises(TimeoutError, match="no reply within"):
            c.infer(X)
        with pytest.raises(websockets.ConnectionClosed):  # closed, not answered by a late reply
            c.infer(X)
