"""safetensors files with a canonical header (pipeline.infra.tensorfile)."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
import torch
from safetensors import safe_open
from safetensors.numpy import save_file as save_numpy
from safetensors.torch import load_file
from safetensors.torch import save_file as save_torch

from pipeline.infra.tensorfile import canonical_header, write_safetensors

META = {f"key_{c}": f'value "{c}" \\ é\n' for c in "qwertyuiopasdfg"}


def _header(path) -> bytes:
    raw = path.read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    return raw[8 : 8 + n]


def test_the_writer_alone_orders_metadata_by_chance_and_ours_sorts_it(tmp_path):
    """The reason for the module: the writer's metadata order varies between calls; ours
    gives the same bytes every time, with the keys sorted and the content unchanged."""
    tensors = {"b": torch.arange(6.0).reshape(2, 3), "a": torch.ones(4, dtype=torch.int64)}
    plain = set()
    for i in range(12):
        save_torch(tensors, str(tmp_path / f"plain{i}.st"), metadata=META)
        plain.add((tmp_path / f"plain{i}.st").read_bytes())
    assert len(plain) > 1  # if the writer ever sorts, this module is no longer needed
    ours = set()
    for i in range(12):
        ours.add(
            write_safetensors(tmp_path / f"ours{i}.st", save_torch, tensors, META).read_bytes()
        )
    assert len(ours) == 1
    path = tmp_path / "ours0.st"
    meta = json.loads(_header(path))["__metadata__"]
    assert list(meta) == sorted(META) and meta == META
    got = load_file(str(path))
    assert set(got) == {"a", "b"} and all(torch.equal(got[k], tensors[k]) for k in tensors)
    with safe_open(str(path), "pt") as f:
        assert f.metadata() == META
    assert len(_header(path)) % 8 == 0  # the format's alignment is kept


def test_numpy_writer_and_files_without_metadata(tmp_path):
    arrays = {"x": np.arange(5, dtype=np.float32)}
    path = write_safetensors(tmp_path / "n.st", save_numpy, arrays, {"z": "1", "a": "2"})
    assert list(json.loads(_header(path))["__metadata__"]) == ["a", "z"]
    bare = write_safetensors(tmp_path / "bare.st", save_numpy, arrays)
    before = bare.read_bytes()
    canonical_header(bare)
    assert bare.read_bytes() == before


def test_a_file_that_is_not_safetensors_is_named(tmp_path):
    bad = tmp_path / "bad.st"
    bad.write_bytes(b"abc")
    with pytest.raises(ValueError, match=r"bad\.st: not a safetensors file"):
        canonical_header(bad)
    bad.write_bytes(struct.pack("<Q", 100) + b"{}")
    with pytest.raises(ValueError, match="header of 100 bytes announced, 2 present"):
        canonical_header(bad)


def test_a_failed_write_leaves_the_previous_file(tmp_path):
    path = write_safetensors(tmp_path / "w.st", save_numpy, {"x": np.zeros(2)}, {"a": "1"})
    before = path.read_bytes()

    def broken(tensors, filename, metadata=None):
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_safetensors(path, broken, {"x": np.ones(2)}, {"a": "2"})
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["w.st"]
