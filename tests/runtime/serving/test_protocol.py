"""The wire format (``pipeline.runtime.serving.protocol``): round trips, OpenPI byte equality,
refusals."""

from __future__ import annotations

import subprocess
import sys

import msgpack
import numpy as np
import pytest
from openpi_client import msgpack_numpy

from pipeline.runtime.serving import protocol as P

DTYPES = (
    "bool",
    "int8",
    "int16",
    "int32",
    "int64",
    "uint8",
    "uint16",
    "uint32",
    "uint64",
    "float16",
    "float32",
    "float64",
    ">f4",
    ">i8",
    "<u2",
)
SHAPES = ((), (0,), (1,), (5,), (2, 3), (0, 4), (3, 0, 2), (2, 1, 3, 2))


def _arrays(rng: np.random.Generator) -> dict[str, np.ndarray]:
    out = {}
    for dt in DTYPES:
        for shape in SHAPES:
            a = rng.integers(0, 100, size=shape).astype(dt)
            out[f"{dt}/{shape}"] = a
    return out


def _assert_same(a, b) -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b)
        for k in a:
            _assert_same(a[k], b[k])
    elif isinstance(a, list | tuple):
        assert isinstance(b, list) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()
    elif isinstance(a, np.generic):
        assert type(a) is type(b) and a == b
    else:
        assert a == b and type(a) is type(b)


def _nested(rng: np.random.Generator) -> dict:
    return {
        "arrays": _arrays(rng),
        "scalars": [
            np.float32(1.5),
            np.int8(-3),
            np.uint64(2**64 - 1),
            np.bool_(True),
            np.float16(0.25),
            np.int64(-(2**63)),
        ],
        "nested": {"deep": [{"x": np.arange(3.0)}, [np.zeros((2, 2), np.uint8), "text"]]},
        "plain": {"int": 7, "float": 0.5, "str": "ü", "bytes": b"\x00\x01", "none": None},
        "non_contiguous": np.arange(24, dtype=np.int32).reshape(4, 6)[:, ::2],
        "fortran": np.asfortranarray(np.arange(6.0).reshape(2, 3)),
    }


def test_round_trip_nested_many_dtypes_and_shapes():
    obj = _nested(np.random.default_rng(0))
    back = P.unpack(P.pack(obj))
    expected = dict(obj)
    expected["non_contiguous"] = np.ascontiguousarray(obj["non_contiguous"])
    _assert_same(expected, back)
    arr = back["arrays"]["float32/(2, 3)"]
    assert arr.flags.writeable and arr.flags.c_contiguous  # a copy, not a view of the message
    assert np.array_equal(back["fortran"], obj["fortran"])


def test_bytes_equal_to_openpi_and_readable_by_it():
    obj = _nested(np.random.default_rng(1))
    data = P.pack(obj)
    assert data == msgpack_numpy.packb(obj)
    theirs = msgpack_numpy.unpackb(data)
    ours = P.unpack(msgpack_numpy.packb(obj))
    for key in ("float32/(2, 3)", "bool/()", "uint64/(0, 4)"):
        a, b = theirs["arrays"][key], ours["arrays"][key]
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_python_float64_scalars_and_tuples_as_openpi():
    assert P.pack({"v": np.float64(2.0)}) == msgpack.packb({"v": 2.0})  # float subclass
    assert P.unpack(P.pack((1, 2))) == [1, 2]
    assert P.unpack(P.pack(np.str_("x"))) == "x"  # a str subclass: plain msgpack str
    arr = np.zeros((2, 3), np.float32)
    spec = msgpack.unpackb(P.pack(arr), raw=False)
    assert spec == {b"__ndarray__": True, b"data": arr.tobytes(), b"dtype": "<f4", b"shape": [2, 3]}


def test_str_marker_keys_are_read_too():
    data = msgpack.packb({"__ndarray__": True, "data": b"\x01\x00", "dtype": "<i2", "shape": [1]})
    assert P.unpack(data).tolist() == [1]


@pytest.mark.parametrize(
    "obj",
    [
        np.array(["a"]),
        np.array([object()]),
        np.zeros(2, "V4"),
        np.zeros(2, np.complex64),
        np.zeros(2, "datetime64[s]"),
        np.complex128(1j),
        object(),
        {1j: 1},
    ],
    ids=["str", "object", "void", "complex", "datetime", "np_complex", "obj", "key"],
)
def test_pack_refuses_unsupported(obj):
    with pytest.raises(P.ProtocolError):
        P.pack({"x": obj})


def _spec(over: dict) -> bytes:
    """A packed array map (2 float32 zeros) with some entries replaced (``...``: dropped)."""
    spec = {b"__ndarray__": True, b"data": b"\x00" * 8, b"dtype": "<f4", b"shape": [2]}
    spec.update(over)
    return msgpack.packb({k: v for k, v in spec.items() if v is not ...})


MALFORMED = {
    "not_msgpack": b"\xc1",
    "truncated": P.pack({"a": np.zeros(4)})[:-5],
    "extra_data": P.pack({"a": 1}) + b"\x00",
    "empty": b"",
    "ext_type": msgpack.packb(msgpack.ExtType(5, b"xx")),
    "bad_utf8": b"\xa2\xff\xfe",
    "list_key": b"\x81\x91\x01\x02",
    "short_data": _spec({b"data": b"\x00" * 7}),
    "long_data": _spec({b"data": b"\x00" * 9}),
    "huge_shape": _spec({b"shape": [2**40, 2**40]}),
    "zero_with_huge_dim": _spec({b"data": b"", b"shape": [0, 2**62, 2**62]}),
    "negative_dim": _spec({b"shape": [-2]}),
    "float_dim": _spec({b"shape": [2.0]}),
    "bool_dim": _spec({b"shape": [True, 2]}),
    "shape_not_list": _spec({b"shape": 2}),
    "too_many_dims": _spec({b"data": b"\x00" * 4, b"shape": [1] * 40}),
    "object_dtype": _spec({b"dtype": "|O"}),
    "void_dtype": _spec({b"dtype": "|V8"}),
    "struct_dtype": _spec({b"dtype": "f4,f4"}),
    "str_dtype": _spec({b"dtype": "<U1", b"data": b"\x00" * 8}),
    "nonsense_dtype": _spec({b"dtype": "banana"}),
    "int_dtype_field": _spec({b"dtype": 4}),
    "data_not_bytes": _spec({b"data": "x" * 8}),
    "missing_data": _spec({b"data": ...}),
    "extra_key": _spec({b"extra": 1}),
    "scalar_overflow": msgpack.packb({b"__npgeneric__": True, b"data": 300, b"dtype": "|u1"}),
    "scalar_float_for_int": msgpack.packb({b"__npgeneric__": True, b"data": 1.5, b"dtype": "<i4"}),
    "scalar_str": msgpack.packb({b"__npgeneric__": True, b"data": "1", b"dtype": "<i4"}),
    "scalar_object": msgpack.packb({b"__npgeneric__": True, b"data": 1, b"dtype": "|O"}),
    "deep_nesting": b"\x91" * 5000 + b"\x00",
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_unpack_refuses_malformed(name):
    with pytest.raises(P.ProtocolError):
        P.unpack(MALFORMED[name])


def test_unpack_size_limit_and_types():
    data = P.pack({"a": np.zeros(100, np.uint8)})
    assert P.unpack(data, max_bytes=len(data))["a"].shape == (100,)
    with pytest.raises(P.ProtocolError, match="exceeds the limit"):
        P.unpack(data, max_bytes=len(data) - 1)
    with pytest.raises(P.ProtocolError, match="must be bytes"):
        P.unpack("text")  # type: ignore[arg-type]
    assert P.unpack(bytearray(data))["a"].shape == (100,)


def test_errors_name_the_problem():
    with pytest.raises(P.ProtocolError, match="needs 8 bytes, 'data' has 7"):
        P.unpack(MALFORMED["short_data"])
    with pytest.raises(P.ProtocolError, match=r"unsupported dtype '\|O'"):
        P.unpack(MALFORMED["object_dtype"])
    assert issubclass(P.ProtocolError, ValueError)


def test_protocol_and_client_import_no_torch():
    code = (
        "import sys, pipeline.runtime.serving.client, pipeline.runtime.serving.protocol;"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('torch', 'mujoco', 'lerobot')"
        " or m.startswith(('pipeline.policy', 'pipeline.data'))];"
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
