"""The light onboard policy client, and an in-process stand-in with the same interface.

:class:`PolicyClient` talks to :mod:`pipeline.runtime.serving.server` (or any OpenPI policy
server) over OpenPI's websocket protocol: it reads the server's metadata on connect and
sends one packed observation per :meth:`~PolicyClient.infer`, returning the server's
dict plus ``"client_timing": {"round_trip_ms": ...}``.  A text reply is the server's
error message and raises :class:`RemoteError`.  Like OpenPI's client it imports only
numpy, msgpack and websockets (through :mod:`pipeline.runtime.serving.protocol`), so it runs on
the robot without torch or the rest of the pipeline.

:class:`InProcessClient` calls an inference object directly (no sockets, no
serialisation) and adds the same timing keys (``server_timing`` around ``infer``,
``client_timing`` around the whole call), so experiments can switch between the two.
"""

from __future__ import annotations

import time
from typing import Any

import websockets
from websockets.sync.client import connect

from pipeline.runtime.serving.protocol import MAX_MESSAGE_BYTES, ProtocolError, pack, unpack


class RemoteError(RuntimeError):
    """The server answered an observation with an error message (a text frame)."""


def _uri(host: str, port: int | None) -> str:
    uri = host if host.startswith(("ws://", "wss://")) else f"ws://{host}"
    return uri if port is None else f"{uri}:{port}"


class PolicyClient:
    """A websocket connection to a policy server (module doc).

    ``timeout`` (s) bounds connecting, the metadata and each reply; a reply that does not
    come in time closes the connection (a late reply would answer the next call) and
    raises TimeoutError.  ``api_key``: the server's token, sent as ``Authorization: Api-Key
    <key>`` on the handshake (as openpi-client's ``api_key``); a refused one raises
    ConnectionError.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int | None = 8000,
        timeout: float = 30.0,
        max_message_bytes: int = MAX_MESSAGE_BYTES,
        api_key: str | None = None,
    ):
        self.uri = _uri(host, port)
        self.timeout = timeout
        self.max_message_bytes = max_message_bytes
        try:
            self._ws = connect(
                self.uri,
                compression=None,
                open_timeout=timeout,
                max_size=max_message_bytes,
                proxy=None,  # the robot talks to its server directly
                additional_headers={"Authorization": f"Api-Key {api_key}"} if api_key else None,
                legacy=True,  # a plain connection object (websockets 17's non-deprecated form)
            )
        except (OSError, websockets.InvalidHandshake, TimeoutError) as exc:
            raise ConnectionError(
                f"cannot connect to the policy server at {self.uri}: {exc}"
            ) from exc
        try:
            self.metadata: dict[str, Any] = self._receive("metadata")
        except BaseException:
            self._ws.close()
            raise

    def _receive(self, what: str) -> dict[str, Any]:
        try:
            reply = self._ws.recv(timeout=self.timeout)
        except TimeoutError:
            self._ws.close()
            raise TimeoutError(f"{self.uri}: no {what} within {self.timeout} s") from None
        if isinstance(reply, str):
            raise RemoteError(f"policy server at {self.uri}: {reply}")
        data = unpack(reply, max_bytes=self.max_message_bytes)
        if not isinstance(data, dict):
            raise ProtocolError(f"{self.uri}: {what} is a {type(data).__name__}, not a map")
        return data

    def get_server_metadata(self) -> dict[str, Any]:
        """OpenPI's name for :attr:`metadata`."""
        return self.metadata

    def infer(self, obs: dict[str, Any]) -> dict[str, Any]:
        """Send one observation; the server's result plus ``client_timing``.

        RemoteError with the server's message if it refused the observation;
        websockets.ConnectionClosed if the connection is gone.
        """
        data = pack(obs)
        start = time.perf_counter()
        self._ws.send(data)
        result = self._receive("reply")
        result["client_timing"] = {"round_trip_ms": (time.perf_counter() - start) * 1e3}
        return result

    def reset(self) -> None:
        """OpenPI's policy interface; nothing to reset."""

    def close(self) -> None:
        self._ws.close()

    def __enter__(self) -> PolicyClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InProcessClient:
    """:class:`PolicyClient`'s interface over a local inference object (module doc).

    An exception in ``infer`` is raised as :class:`RemoteError` (the original as its
    ``__cause__``), as the server would report it.
    """

    def __init__(self, inference: Any):
        self.inference = inference
        self.metadata: dict[str, Any] = dict(inference.metadata)
        self._prev_total_s: float | None = None

    def get_server_metadata(self) -> dict[str, Any]:
        return self.metadata

    def infer(self, obs: dict[str, Any]) -> dict[str, Any]:
        start = time.perf_counter()
        try:
            result = dict(self.inference.infer(obs))
        except Exception as exc:
            raise RemoteError(f"{type(exc).__name__}: {exc}") from exc
        infer_ms = (time.perf_counter() - start) * 1e3
        result["server_timing"] = {"infer_ms": infer_ms}
        if self._prev_total_s is not None:
            result["server_timing"]["prev_total_ms"] = self._prev_total_s * 1e3
        total = time.perf_counter() - start
        self._prev_total_s = total
        result["client_timing"] = {"round_trip_ms": total * 1e3}
        return result

    def reset(self) -> None:
        """OpenPI's policy interface; nothing to reset."""

    def close(self) -> None:
        """Nothing to close (the interface of :class:`PolicyClient`)."""

    def __enter__(self) -> InProcessClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
