"""``PolicyServer``: OpenPI's stock client, our client, error replies and a seeded fuzz.

The transport tests use :class:`StubInference` (instant); the OpenPI-client test and the
fuzz run the real tiny ``compact`` policy, so malformed observations meet the real
validation.  Every server listens on 127.0.0.1 with ``port=0``.
"""

from __future__ import annotations

import re
import time
import urllib.request

import numpy as np
import pytest
import websockets
from openpi_client import msgpack_numpy
from openpi_client.websocket_client_policy import WebsocketClientPolicy
from websockets.sync.client import connect

from pipeline import constants as C
from pipeline.runtime.serving import inference as I
from pipeline.runtime.serving import server as S
from pipeline.runtime.serving.client import PolicyClient, RemoteError
from pipeline.runtime.serving.protocol import pack, unpack
from tests.policy.compact_support import single_thread  # noqa: F401 (a fixture)
from tests.runtime.serving.test_inference import observation, tiny_inference

pytestmark = pytest.mark.usefixtures("single_thread")

STUB_LIMIT = 64 * 1024  # max_message_bytes of the stub server
FUZZ_LIMIT = 256 * 1024  # max_message_bytes of the fuzzed server (transport cap: twice that)


class StubInference:
    """A fixed-shape answer to ``{"x": (3,) float32}``; ValueError / RuntimeError on request."""

    def __init__(self):
        self.metadata = {"policy_type": "stub", "chunk_len": 10}
        self.calls = 0

    def infer(self, obs: dict) -> dict:
        self.calls += 1
        if "boom" in obs:
            raise RuntimeError("stub exploded")
        if "unpackable" in obs:
            return {"actions": object()}
        if "sleep" in obs:
            time.sleep(float(obs["sleep"]))
        x = obs.get("x")
        if not isinstance(x, np.ndarray) or x.dtype != np.float32 or x.shape != (3,):
            raise ValueError(f"x: expected a (3,) float32 array, got {x!r:.40}")
        return {"actions": np.full((10, 8), float(x.sum())), "policy_timing": {"infer_ms": 0.0}}


def _raw(port: int):
    """A plain websockets connection whose metadata has been read."""
    ws = connect(f"ws://127.0.0.1:{port}", compression=None, max_size=None, proxy=None, legacy=True)
    unpack(ws.recv(timeout=10))
    return ws


@pytest.fixture(scope="module")
def stub_server():
    with S.PolicyServer(StubInference(), port=0, max_message_bytes=STUB_LIMIT) as server:
        yield server


@pytest.fixture(scope="module")
def policy_server():
    with S.PolicyServer(tiny_inference(), port=0, max_message_bytes=FUZZ_LIMIT) as server:
        yield server


# OpenPI's client calls websockets' connect() directly, which websockets 17 deprecates.
@pytest.mark.filterwarnings("ignore:connect\\(\\) must be used as a context manager")
def test_openpi_client_unchanged_against_the_real_policy(policy_server):
    client = WebsocketClientPolicy(host="127.0.0.1", port=policy_server.port)
    try:
        assert client.get_server_metadata() == tiny_inference().metadata
        first = client.infer(observation(0))
        assert first[I.ACTIONS].shape == (10, 8) and first[I.ACTIONS].dtype == np.float64
        assert first[I.ACTIONS_TRAINED].shape == (10, 8)
        assert (
            first["server_timing"]["infer_ms"] > 0 and "prev_total_ms" not in first["server_timing"]
        )
        second = client.infer(observation(0, seed=3))
        assert second["server_timing"]["prev_total_ms"] >= first["server_timing"]["infer_ms"]
        with pytest.raises(RuntimeError, match=C.OBS_STATE):
            client.infer({k: v for k, v in observation(0).items() if k != C.OBS_STATE})
        again = client.infer(observation(0, seed=3))  # the connection survived the error
        assert np.array_equal(again[I.ACTIONS], second[I.ACTIONS])
    finally:
        client._ws.close()


def test_our_client_against_the_real_policy(policy_server):
    with PolicyClient(port=policy_server.port, timeout=30) as client:
        assert client.metadata["action_names"] == list(C.WORLD_ACTION_NAMES)
        out = client.infer(observation(1, seed=2))
        assert out[I.ACTIONS].shape == (10, 8)
        assert set(out) >= {"server_timing", "client_timing", "policy_timing"}
        assert out["client_timing"]["round_trip_ms"] >= out["server_timing"]["infer_ms"]
        local = tiny_inference().infer(observation(1, seed=2))
        assert np.array_equal(out[I.ACTIONS], local[I.ACTIONS])
        with pytest.raises(RemoteError, match="image size"):
            client.infer(observation(1) | {C.OBS_IMAGE_BASE: np.zeros((8, 8, 3), np.uint8)})


def test_errors_are_text_replies_and_the_connection_survives(stub_server):
    good = pack({"x": np.ones(3, np.float32)})
    with _raw(stub_server.port) as ws:
        cases = {
            "text frame": "hello",
            "protocol error": b"\xc1",
            "observation map": pack([1, 2]),
            "invalid observation: x": pack({"x": np.ones(3)}),
            "inference failed (request ": pack({"boom": 1}),
            "cannot pack the result": pack({"unpackable": 1}),
        }
        for needle, message in cases.items():
            ws.send(message)
            reply = ws.recv(timeout=10)
            assert isinstance(reply, str) and needle in reply, (needle, reply)
            ws.send(good)
            assert unpack(ws.recv(timeout=10))["actions"].shape == (10, 8)


def test_an_inference_error_is_one_line_with_a_request_id_and_the_traceback_stays_here(
    stub_server, caplog
):
    with _raw(stub_server.port) as ws, caplog.at_level("ERROR", logger=S.__name__):
        ws.send(pack({"boom": 1}))
        reply = ws.recv(timeout=10)
    assert re.fullmatch(r"inference failed \(request [0-9a-f]{8}\): RuntimeError", reply), reply
    request = reply.split("request ")[1][:8]
    [record] = [r for r in caplog.records if request in r.getMessage()]
    assert record.exc_info and "stub exploded" in str(record.exc_info[1])  # logged, not sent


@pytest.mark.filterwarnings("ignore:connect\\(\\) must be used as a context manager")
def test_a_token_guards_every_handshake_but_the_health_check():
    """With a token, OpenPI's client (api_key) and ours connect; a missing or wrong key is
    refused with 401 before any metadata is sent; beyond loopback the token is required."""
    token = "correct horse"
    with S.PolicyServer(StubInference(), port=0, token=token) as server:
        port = server.port
        with PolicyClient(port=port, api_key=token) as client:
            assert client.infer({"x": np.ones(3, np.float32)})["actions"][0, 0] == 3.0
        openpi = WebsocketClientPolicy("127.0.0.1", port, api_key=token)
        assert openpi.get_server_metadata()["policy_type"] == "stub"
        openpi._ws.close()
        for key in (None, "wrong", token + "x"):
            with pytest.raises(ConnectionError, match="401"):
                PolicyClient(port=port, api_key=key, timeout=5)
        with pytest.raises(websockets.InvalidStatus, match="401"):
            WebsocketClientPolicy("127.0.0.1", port, api_key="wrong")
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=10) as response:
            assert response.status == 200
    for host in ("0.0.0.0", "10.0.0.2", "example.org"):
        with pytest.raises(ValueError, match="beyond loopback needs a token"):
            S.PolicyServer(StubInference(), host=host, port=0)
    with pytest.raises(ValueError, match="must not be empty"):
        S.PolicyServer(StubInference(), port=0, token="")
    assert S.is_loopback("127.0.0.1") and S.is_loopback("::1") and S.is_loopback("localhost")
    assert not S.is_loopback("0.0.0.0") and not S.is_loopback("127.example.org")


def test_a_request_past_its_deadline_gets_an_error_and_the_server_goes_on():
    with S.PolicyServer(StubInference(), port=0, request_timeout_s=0.3) as server:
        with PolicyClient(port=server.port) as slow, PolicyClient(port=server.port) as other:
            start = time.monotonic()
            with pytest.raises(RemoteError, match=r"inference timed out: no answer within 0.3 s"):
                slow.infer({"sleep": 1.0})
            assert time.monotonic() - start < 0.9  # answered at the deadline, not at the end
            time.sleep(0.8)  # the worker finishes the late call; the queue is free again
            assert other.infer({"x": np.ones(3, np.float32)})["actions"][0, 0] == 3.0
            assert slow.infer({"x": np.ones(3, np.float32)})["actions"][0, 0] == 3.0
    with pytest.raises(ValueError, match="request_timeout_s must be > 0"):
        S.PolicyServer(StubInference(), port=0, request_timeout_s=0)


def test_oversized_messages(stub_server):
    limit = stub_server.max_message_bytes
    with _raw(stub_server.port) as ws:
        ws.send(pack({"x": np.zeros(limit // 8 + 1)}))  # over the limit, under the cap
        assert "exceeds the limit" in ws.recv(timeout=10)
    with _raw(stub_server.port) as ws:
        ws.send(b"\x00" * (2 * limit + 1))  # beyond the transport cap: closed with 1009
        with pytest.raises(websockets.ConnectionClosedError) as info:
            ws.recv(timeout=10)
        assert info.value.rcvd is not None and info.value.rcvd.code == 1009
    with PolicyClient(port=stub_server.port) as client:  # still serving
        assert client.infer({"x": np.ones(3, np.float32)})["actions"][0, 0] == 3.0


def test_concurrent_connections_and_health_check(stub_server):
    a, b = PolicyClient(port=stub_server.port), PolicyClient(port=stub_server.port)
    with a, b:
        for k in range(3):
            for client, scale in ((a, 1.0), (b, 2.0)):
                out = client.infer({"x": np.full(3, scale * k, np.float32)})
                assert out["actions"][0, 0] == 3 * scale * k
    url = f"http://127.0.0.1:{stub_server.port}/healthz"
    with urllib.request.urlopen(url, timeout=10) as response:
        assert response.status == 200 and response.read() == b"OK\n"


def test_start_stop_and_port_in_use():
    server = S.PolicyServer(StubInference(), port=0).start()
    assert server.port > 0
    with pytest.raises(RuntimeError, match="failed to start"):
        S.PolicyServer(StubInference(), port=server.port).start()
    server.stop()
    server.stop()  # idempotent
    with pytest.raises(OSError):
        PolicyClient(port=server.port, timeout=2)


def _fuzz_messages(rng: np.random.Generator) -> list[tuple[str, str | bytes]]:
    """About 200 seeded malformed messages (kind, message) against the tiny policy."""
    valid = observation(5)
    packed = pack(valid)
    keys = list(valid)
    out: list[tuple[str, str | bytes]] = []
    for _ in range(30):
        out.append(("random", rng.bytes(int(rng.integers(0, 2000)))))
    for _ in range(30):
        out.append(("truncated", packed[: int(rng.integers(0, len(packed)))]))
    junk = [0, -1, 2.5, "", None, True, [1, 2], {"a": 1}, {1: 2}, b"raw", [{"x": []}]]
    for _ in range(30):
        obs = dict(valid)
        key = keys[int(rng.integers(len(keys)))]
        if rng.random() < 0.3:
            obs.pop(key)
        else:
            obs[key] = junk[int(rng.integers(len(junk)))]
        msg = pack(obs) if rng.random() < 0.8 else pack(junk[int(rng.integers(len(junk)))])
        out.append(("structure", msg))
    wrong = [
        np.zeros((64, 64, 3), np.float32),
        np.zeros((3, 64, 64), np.uint8),
        np.zeros((64, 64), np.uint8),
        np.zeros(9),
        np.zeros((2, 4)),
        np.full(8, np.nan),
        np.zeros(8, np.int32),
        np.zeros((0,)),
        np.array(1.0),
    ]
    for _ in range(40):
        key = keys[int(rng.integers(4))]  # an image, the state or the anchor
        if rng.random() < 0.5:
            value: object = wrong[int(rng.integers(len(wrong)))]
        else:  # a hand-made array spec with a wrong dtype, shape or data length
            dtype = ["<f4", "|u1", "|O", "<c8", "<U4", "banana", 7][int(rng.integers(7))]
            n = int(rng.integers(0, 64))
            value = {
                b"__ndarray__": True,
                b"data": rng.bytes(n),
                b"dtype": dtype,
                b"shape": [int(rng.integers(0, 9)), int(rng.integers(0, 9))],
            }
        out.append(("array", msgpack_numpy.packb(valid | {key: value})))
    for _ in range(15):
        shape = [int(v) for v in rng.integers(2**20, 2**40, size=int(rng.integers(2, 5)))]
        spec = {b"__ndarray__": True, b"data": b"\x00" * 16, b"dtype": "|u1", b"shape": shape}
        out.append(("huge_shape", msgpack_numpy.packb(valid | {C.OBS_IMAGE_BASE: spec})))
    for _ in range(25):
        flipped = bytearray(packed)
        for pos in rng.integers(0, 80, size=3):  # mostly the header: keys, markers, lengths
            flipped[int(pos)] ^= 1 << int(rng.integers(8))
        out.append(("bitflip", bytes(flipped)))
    for _ in range(15):
        out.append(("text", "".join(chr(int(c)) for c in rng.integers(32, 0x2FF, size=20))))
    for _ in range(10):
        out.append(("oversized", rng.bytes(FUZZ_LIMIT + int(rng.integers(1, FUZZ_LIMIT)))))
    for _ in range(5):
        out.append(("beyond_cap", b"\x00" * (2 * FUZZ_LIMIT + int(rng.integers(1, 1000)))))
    return out


def test_fuzz_malformed_messages_get_error_replies_or_a_clean_close(policy_server):
    messages = _fuzz_messages(np.random.default_rng(20240611))
    assert len(messages) == 200
    replies = {"error": 0, "closed": 0, "valid": 0}
    ws = _raw(policy_server.port)
    try:
        for kind, message in messages:
            try:
                ws.send(message)
                reply = ws.recv(timeout=30)
            except websockets.ConnectionClosed as exc:  # only for frames beyond the cap
                assert kind == "beyond_cap", exc
                assert exc.rcvd is None or exc.rcvd.code == 1009, exc
                replies["closed"] += 1
                ws = _raw(policy_server.port)
                continue
            assert kind != "beyond_cap"
            if isinstance(reply, str):
                replies["error"] += 1
            else:  # a bit flip may leave a valid observation (e.g. a changed pixel)
                assert kind == "bitflip" and unpack(reply)[I.ACTIONS].shape == (10, 8)
                replies["valid"] += 1
        assert replies["closed"] == 5 and replies["error"] >= 170
        ws.send(pack(observation(6, seed=1)))  # the same connection still serves
        assert unpack(ws.recv(timeout=30))[I.ACTIONS].shape == (10, 8)
    finally:
        ws.close()
    with PolicyClient(port=policy_server.port) as client:  # and so do new ones
        assert client.infer(observation(6, seed=1))[I.ACTIONS].shape == (10, 8)
