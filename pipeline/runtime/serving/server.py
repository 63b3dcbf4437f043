"""The policy server: OpenPI's websocket protocol in front of a :class:`PolicyInference`.

The protocol is exactly the one ``openpi_client.websocket_client_policy`` speaks (and
``openpi/serving/websocket_policy_server.py`` serves), so OpenPI's stock client works
unchanged, as does :class:`pipeline.runtime.serving.client.PolicyClient`:

1. on connect the server sends the packed metadata (:mod:`pipeline.runtime.serving.protocol`);
2. every binary message is one packed observation dict, answered by the packed result of
   ``inference.infer(obs)`` plus ``"server_timing": {"infer_ms": ..., "prev_total_ms": ...}``
   (``infer_ms`` around ``infer``; ``prev_total_ms``, from the second reply of a connection
   on, is the previous cycle from the start of waiting for its observation to its reply
   being sent, as OpenPI measures it);
3. ``GET /healthz`` answers 200 OK (OpenPI's health check).

Where OpenPI's server sends a traceback and closes the connection, this one answers
*every* bad message (text frame, malformed msgpack, invalid array, invalid observation,
an exception in inference, a message over ``max_message_bytes``) with a text frame
saying what was wrong, the stock client's error signal (it raises RuntimeError on a
str reply), and keeps serving that connection and the others.  Frames beyond the
transport cap (``2 * max_message_bytes``) are not read: websockets closes that
connection with code 1009.  Inference runs on one worker thread, so calls from all
connections are served one at a time in arrival order while the event loop keeps
answering pings and other connections; an observation not answered within
``request_timeout_s`` (its wait in that queue included) gets a "timed out" reply, so one
slow request cannot stall every client for long (the validation's cap on the prompt's
length keeps single requests short in the first place).

An exception inside inference is answered with one line naming its type and a request id
(``inference failed (request 3f2a9c01): KeyError``); the traceback, which names the
server's files, goes only to the server's log under the same id.

The server binds 127.0.0.1 by default.  Any other address needs a ``token``: then every
websocket handshake must carry ``Authorization: Api-Key <token>`` (what
``openpi_client``'s ``WebsocketClientPolicy(api_key=...)`` and :class:`PolicyClient`'s
``api_key`` send) or is refused with HTTP 401; ``/healthz`` stays open.
``uam-serve`` serves a verified bundle's policy with it; ``python -m
pipeline.cli.serve_checkpoint --policy DIR`` a checkpoint folder, ``--lerobot-policy DIR`` a
stock LeRobot ``pretrained_model`` folder (:mod:`pipeline.runtime.serving.serving`).
"""

from __future__ import annotations

import asyncio
import hmac
import http
import ipaddress
import logging
import os
import signal
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import websockets
from websockets.asyncio.server import Request, Response, ServerConnection, serve

from pipeline.runtime.serving.protocol import MAX_MESSAGE_BYTES, ProtocolError, pack, unpack

logger = logging.getLogger(__name__)

_START_TIMEOUT_S = 30.0


REQUEST_TIMEOUT_S = 30.0  # an observation's deadline, queueing behind others included
TOKEN_ENV = "UAM_SERVE_TOKEN"  # where ``uam-serve`` reads the token when --token is not given


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and the loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name other than localhost may resolve anywhere
        return False


def check_binding(host: str, token: str | None) -> None:
    """ValueError unless ``host`` is loopback or a non-empty ``token`` guards it."""
    if token is not None and not token.strip():
        raise ValueError("the API token must not be empty")
    if token is None and not is_loopback(host):
        raise ValueError(
            f"binding {host!r} beyond loopback needs a token (--token, or ${TOKEN_ENV}): "
            "without one anybody who reaches the port can drive the robot"
        )


def server_token(host: str, given: str | None) -> str | None:
    """The token a server on ``host`` uses: ``given``, else ``$UAM_SERVE_TOKEN``, else none;
    ValueError where :func:`check_binding` refuses it (a command checks before loading)."""
    token = given or os.environ.get(TOKEN_ENV) or None
    check_binding(host, token)
    return token


def _authorized(request: Request, token: str | None) -> bool:
    if token is None:
        return True
    given = request.headers.get("Authorization", "")
    return hmac.compare_digest(given.encode(), f"Api-Key {token}".encode())


class PolicyServer:
    """Serves ``inference`` (anything with ``metadata`` and ``infer(obs) -> dict``) (module doc).

    ``port=0`` picks a free port; :attr:`port` is the bound one once listening.  Run it with
    :meth:`serve_forever` (blocking) or :meth:`start` / :meth:`stop` (a background thread;
    also a context manager).
    """

    def __init__(
        self,
        inference: Any,
        host: str = "127.0.0.1",
        port: int = 8000,
        metadata: dict | None = None,
        max_message_bytes: int = MAX_MESSAGE_BYTES,
        token: str | None = None,
        request_timeout_s: float = REQUEST_TIMEOUT_S,
    ):
        if max_message_bytes < 1:
            raise ValueError(f"max_message_bytes must be >= 1, got {max_message_bytes}")
        check_binding(host, token)
        if not request_timeout_s > 0:
            raise ValueError(f"request_timeout_s must be > 0, got {request_timeout_s}")
        self._token = token
        self.request_timeout_s = float(request_timeout_s)
        self.inference = inference
        self.host = host
        self.port = port  # the bound port once listening
        self._requested_port = port
        self.max_message_bytes = max_message_bytes
        self.metadata = dict(metadata if metadata is not None else inference.metadata)
        self._metadata_bytes = pack(self.metadata)  # a metadata that cannot be packed fails here
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop_event: asyncio.Event | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    # -- one connection ---------------------------------------------------------------------
    async def _answer(self, message: str | bytes, pool: ThreadPoolExecutor, prev: float | None):
        """The reply to one message: packed bytes, or a str saying what was wrong."""
        if isinstance(message, str):
            return "protocol error: expected a binary msgpack frame, got a text frame"
        try:
            obs = unpack(message, max_bytes=self.max_message_bytes)
        except ProtocolError as exc:
            return f"protocol error: {exc}"
        if not isinstance(obs, dict):
            return f"protocol error: expected an observation map, got {type(obs).__name__}"
        start = time.monotonic()
        job = asyncio.get_running_loop().run_in_executor(pool, self.inference.infer, obs)
        try:
            result = await asyncio.wait_for(job, self.request_timeout_s)
        except TimeoutError:
            return f"inference timed out: no answer within {self.request_timeout_s:g} s"
        except ValueError as exc:
            return f"invalid observation: {exc}"
        except Exception as exc:
            request = uuid.uuid4().hex[:8]
            logger.exception("inference failed (request %s)", request)
            return f"inference failed (request {request}): {type(exc).__name__}"
        infer_s = time.monotonic() - start
        if not isinstance(result, dict):
            return f"server error: inference returned {type(result).__name__}, not a dict"
        result = dict(result)
        result["server_timing"] = {"infer_ms": infer_s * 1e3}
        if prev is not None:
            result["server_timing"]["prev_total_ms"] = prev * 1e3
        try:
            return pack(result)
        except ProtocolError as exc:
            return f"server error: cannot pack the result: {exc}"

    async def _handler(self, ws: ServerConnection, pool: ThreadPoolExecutor) -> None:
        peer = ws.remote_address
        logger.info("connection from %s opened", peer)
        prev_total: float | None = None
        try:
            await ws.send(self._metadata_bytes)
            while True:
                start = time.monotonic()
                message = await ws.recv()
                reply = await self._answer(message, pool, prev_total)
                if isinstance(reply, str):
                    logger.warning("%s: %s", peer, reply.splitlines()[0][:300])
                await ws.send(reply)
                if isinstance(reply, bytes):
                    prev_total = time.monotonic() - start
        except websockets.ConnectionClosed as exc:
            logger.info("connection from %s closed (%s)", peer, exc)

    def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        """``GET /healthz`` -> 200 OK; a handshake without the token -> 401; else go on."""
        if request.path == "/healthz":
            return connection.respond(http.HTTPStatus.OK, "OK\n")
        if not _authorized(request, self._token):
            logger.warning("%s: refused, missing or wrong API key", connection.remote_address)
            return connection.respond(http.HTTPStatus.UNAUTHORIZED, "missing or wrong API key\n")
        return None

    # -- running ----------------------------------------------------------------------------
    async def _serve(self, *, on_sigterm: bool = False) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop_event = asyncio.Event()
        if on_sigterm:  # a clean shutdown on SIGTERM too (Ctrl-C already cancels asyncio.run)
            self._loop.add_signal_handler(signal.SIGTERM, self._stop_event.set)
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="policy-infer") as pool:
            async with serve(
                lambda ws: self._handler(ws, pool),
                self.host,
                self._requested_port,
                compression=None,
                max_size=2 * self.max_message_bytes,
                process_request=self._process_request,
            ) as server:
                self.port = server.sockets[0].getsockname()[1]
                logger.info("serving policy on ws://%s:%d", self.host, self.port)
                self._ready.set()
                await self._stop_event.wait()
        logger.info("server on port %d stopped", self.port)

    def serve_forever(self) -> None:
        """Serve in this thread until :meth:`stop` (from another thread), SIGTERM or Ctrl-C."""
        asyncio.run(self._serve(on_sigterm=threading.current_thread() is threading.main_thread()))

    def _run_in_thread(self) -> None:
        try:
            asyncio.run(self._serve())
        except BaseException as exc:  # reported by start(); the thread must not die silently
            self._error = exc
            logger.exception("policy server thread failed")
        finally:
            self._ready.set()

    def start(self) -> PolicyServer:
        """Serve in a background thread; returns once listening (RuntimeError if it cannot)."""
        if self._thread is not None and self._thread.is_alive():
            raise RuntimeError("server already running")
        self._ready.clear()
        self._error = None
        self._thread = threading.Thread(target=self._run_in_thread, name="policy-server")
        self._thread.daemon = True
        self._thread.start()
        if not self._ready.wait(_START_TIMEOUT_S):
            raise RuntimeError(f"server did not start listening in {_START_TIMEOUT_S} s")
        if self._error is not None:
            raise RuntimeError(
                f"server failed to start on {self.host}:{self.port}: {self._error}"
            ) from self._error
        return self

    def stop(self, timeout: float = 10.0) -> None:
        """Close the listener and every connection, and wait for the thread (idempotent)."""
        loop, event = self._loop, self._stop_event
        if loop is not None and event is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(event.set)
            except RuntimeError:  # the loop closed in between
                pass
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise RuntimeError(f"server thread did not stop in {timeout} s")
            self._thread = None

    def __enter__(self) -> PolicyServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
