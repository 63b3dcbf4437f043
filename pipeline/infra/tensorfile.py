"""safetensors files whose bytes depend only on their content.

The safetensors writer keeps the header's ``__metadata__`` in a hash map whose order
changes from one process (even one call) to the next, so two saves of the same tensors
and metadata differ byte for byte, and so do every hash and manifest over them.
:func:`write_safetensors` writes atomically and then rewrites the header with the
metadata keys sorted (the tensors' entries keep the writer's order, which is already
deterministic); readers see an ordinary safetensors file.
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Callable, Mapping
from pathlib import Path

from pipeline.infra.atomic import write_with

_LEN = struct.Struct("<Q")  # the header's byte length, little-endian u64


def canonical_header(path: str | os.PathLike) -> None:
    """Rewrite ``path``'s header in place with its ``__metadata__`` keys sorted.

    The new header has the same length (the same strings, reordered, padded with spaces as
    the format allows), so the tensor data and its offsets are untouched.
    """
    path = Path(path)
    with path.open("r+b") as f:
        head = f.read(_LEN.size)
        if len(head) != _LEN.size:
            raise ValueError(f"{path}: not a safetensors file (shorter than its 8-byte header)")
        (n,) = _LEN.unpack(head)
        raw = f.read(n)
        if len(raw) != n:
            raise ValueError(f"{path}: header of {n} bytes announced, {len(raw)} present")
        header = json.loads(raw)
        meta = header.get("__metadata__")
        if not meta:
            return
        tensors = {k: v for k, v in header.items() if k != "__metadata__"}
        header = {"__metadata__": dict(sorted(meta.items())), **tensors}
        new = json.dumps(header, separators=(",", ":"), ensure_ascii=False).encode()
        if len(new) > n:  # cannot happen for the writer's own escaping; never truncate data
            raise ValueError(f"{path}: the sorted header is longer ({len(new)} > {n} bytes)")
        f.seek(_LEN.size)
        f.write(new + b" " * (n - len(new)))


def write_safetensors(
    path: str | os.PathLike,
    save_file: Callable,
    tensors: Mapping,
    metadata: Mapping[str, str] | None = None,
) -> Path:
    """``save_file(tensors, tmp, metadata=...)`` (safetensors' torch or numpy writer) to a
    temporary sibling, its header made canonical, then renamed to ``path``."""

    def write(tmp: str) -> None:
        save_file(dict(tensors), tmp, metadata=dict(metadata) if metadata else None)
        canonical_header(tmp)

    return write_with(path, write)
