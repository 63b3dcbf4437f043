"""The wire format of policy serving: msgpack with numpy arrays, as OpenPI writes it.

Byte-compatible with ``openpi_client.msgpack_numpy`` (so OpenPI's stock
``WebsocketClientPolicy`` talks to :mod:`pipeline.runtime.serving.server` unchanged):

* an array is the map ``{b"__ndarray__": True, b"data": <raw C-order bytes>,
  b"dtype": dtype.str, b"shape": [...]}`` (keys are msgpack *bin*, in this order);
* a numpy scalar is ``{b"__npgeneric__": True, b"data": scalar.item(), b"dtype": dtype.str}``;
* everything else is plain msgpack (``use_bin_type``; str keys and values as str;
  numpy float64 scalars, a float subclass, go as plain floats, as in OpenPI).

Unlike OpenPI's reader, :func:`unpack` trusts nothing it receives: it checks the
message size, refuses msgpack extension types, accepts only plain bool / integer /
float dtypes of 1-8 bytes (never object, void, string or complex: nothing that could
need pickle) and checks that the declared shape matches the byte length before
making an array.  Every problem is a :class:`ProtocolError` (a ValueError) saying
what was wrong.  Decoded arrays are writable copies, independent of the message.

This module imports only numpy, msgpack and the standard library: it is shared by
the server and the light onboard client (:mod:`pipeline.runtime.serving.client`).
"""

from __future__ import annotations

import math
from typing import Any

import msgpack
import numpy as np

MAX_MESSAGE_BYTES = 32 * 2**20  # default limit of one message (32 MiB)
MAX_NDIM = 32

_ND, _NG = b"__ndarray__", b"__npgeneric__"
_ARRAY_KEYS = {"__ndarray__", "data", "dtype", "shape"}
_SCALAR_KEYS = {"__npgeneric__", "data", "dtype"}
# dtype.str of every allowed dtype in every byte order (e.g. '|b1', '<f4', '>i8', '|u1').
_DTYPE_NAMES = "bool int8 int16 int32 int64 uint8 uint16 uint32 uint64 float16 float32 float64"
_ALLOWED = frozenset(
    np.dtype(name).newbyteorder(order).str for name in _DTYPE_NAMES.split() for order in "<>"
)


class ProtocolError(ValueError):
    """A message that cannot be packed or is not a valid message of this protocol."""


def check_dtype(dtype: np.dtype, where: str = "array") -> None:
    """ProtocolError unless ``dtype`` is a plain bool / int / float dtype of 1-8 bytes."""
    if dtype.str not in _ALLOWED:
        raise ProtocolError(
            f"{where}: unsupported dtype {dtype.str!r} (only bool, int8-64, uint8-64 and "
            "float16/32/64 are allowed)"
        )


def _encode(obj: Any) -> Any:
    """msgpack's ``default`` hook: numpy arrays and scalars to OpenPI's maps."""
    if isinstance(obj, np.ndarray):
        check_dtype(obj.dtype)
        return {_ND: True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": obj.shape}
    if isinstance(obj, np.generic):
        check_dtype(obj.dtype, "numpy scalar")
        return {_NG: True, b"data": obj.item(), b"dtype": obj.dtype.str}
    raise ProtocolError(f"cannot pack an object of type {type(obj).__name__}")


def pack(obj: Any) -> bytes:
    """``obj`` (dicts, lists, str, bytes, numbers, numpy arrays and scalars) as msgpack bytes.

    Gives the same bytes as ``openpi_client.msgpack_numpy.packb(obj)`` for every object
    both accept; ProtocolError for unsupported dtypes or types.
    """
    try:
        return msgpack.packb(obj, default=_encode)
    except ProtocolError:
        raise
    except (TypeError, ValueError, OverflowError) as exc:
        raise ProtocolError(f"cannot pack message: {exc}") from exc


def _spec_dtype(value: Any, where: str) -> np.dtype:
    if isinstance(value, bytes):
        value = value.decode("utf-8", errors="replace")
    if not isinstance(value, str):
        raise ProtocolError(
            f"{where}: 'dtype' must be a str like '<f4', got {type(value).__name__}"
        )
    if value not in _ALLOWED:
        raise ProtocolError(
            f"{where}: unsupported dtype {value[:40]!r} (only bool, int8-64, uint8-64 and "
            "float16/32/64 are allowed, as numpy's dtype.str, e.g. '<f4')"
        )
    return np.dtype(value)


def _spec_keys(obj: dict, expected: set[str], where: str) -> dict[str, Any]:
    """The map's entries by str key; ProtocolError if the keys are not exactly ``expected``."""
    named = {
        (k.decode("utf-8", "replace") if isinstance(k, bytes) else k): v for k, v in obj.items()
    }
    if set(named) != expected or len(named) != len(obj):
        got = sorted(str(k) for k in named)
        raise ProtocolError(f"{where}: keys {got}, expected exactly {sorted(expected)}")
    return named


def _decode_array(obj: dict) -> np.ndarray:
    spec = _spec_keys(obj, _ARRAY_KEYS, "array")
    dtype = _spec_dtype(spec["dtype"], "array")
    data, shape = spec["data"], spec["shape"]
    if not isinstance(data, bytes):
        raise ProtocolError(f"array: 'data' must be bytes, got {type(data).__name__}")
    if not isinstance(shape, list | tuple) or len(shape) > MAX_NDIM:
        raise ProtocolError(f"array: 'shape' must be a list of at most {MAX_NDIM} ints")
    if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape):
        raise ProtocolError(f"array: 'shape' must hold non-negative ints, got {shape!r}")
    expected = math.prod(shape) * dtype.itemsize
    if expected != len(data):
        raise ProtocolError(
            f"array: shape {list(shape)} of dtype {dtype.str} needs {expected} bytes, "
            f"'data' has {len(data)}"
        )
    try:
        return np.frombuffer(data, dtype=dtype).reshape(shape).copy()
    except ValueError as exc:  # e.g. a zero-size shape with a dimension numpy cannot index
        raise ProtocolError(f"array: shape {list(shape)[:8]} is not representable ({exc})") from exc


def _decode_scalar(obj: dict) -> np.generic:
    spec = _spec_keys(obj, _SCALAR_KEYS, "numpy scalar")
    dtype = _spec_dtype(spec["dtype"], "numpy scalar")
    value = spec["data"]
    if not isinstance(value, bool | int | float):
        raise ProtocolError(f"numpy scalar: 'data' must be a number, got {type(value).__name__}")
    if isinstance(value, float) and dtype.kind in "biu":
        raise ProtocolError(f"numpy scalar: float data {value!r} for dtype {dtype.str}")
    try:
        return dtype.type(value)
    except (OverflowError, ValueError, TypeError) as exc:
        raise ProtocolError(f"numpy scalar: {value!r} is not a {dtype.str} ({exc})") from exc


def _decode(obj: dict) -> Any:
    """msgpack's ``object_hook``: OpenPI's array and scalar maps back to numpy."""
    if _ND in obj or "__ndarray__" in obj:
        return _decode_array(obj)
    if _NG in obj or "__npgeneric__" in obj:
        return _decode_scalar(obj)
    return obj


def _no_ext(code: int, data: bytes) -> Any:
    raise ProtocolError(f"msgpack extension type {code} is not supported")


def unpack(data: bytes, max_bytes: int | None = MAX_MESSAGE_BYTES) -> Any:
    """The object packed in ``data``; ProtocolError naming the problem if it is not valid.

    Checks, in order: ``data`` is bytes of at most ``max_bytes`` (None: no limit), it is
    exactly one msgpack object without extension types, and every array / scalar map is
    well formed (module doc).  Both bin and str spellings of the marker keys are read.
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise ProtocolError(f"a message must be bytes, got {type(data).__name__}")
    if max_bytes is not None and len(data) > max_bytes:
        raise ProtocolError(f"message of {len(data)} bytes exceeds the limit of {max_bytes} bytes")
    try:
        return msgpack.unpackb(data, object_hook=_decode, ext_hook=_no_ext, raw=False)
    except ProtocolError:
        raise
    except Exception as exc:  # msgpack raises many types (ExtraData, FormatError, ValueError..)
        why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        raise ProtocolError(f"not a valid msgpack message ({why})") from exc
