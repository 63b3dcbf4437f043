"""The runtime bundle's ``manifest.json``: what is inside, who made it, and how to check it.

A bundle is only trusted after :func:`verify_tree` and :func:`check_versions`
agree with its manifest: the format version matches exactly, every listed file
is present as a plain file with the recorded size and sha256, nothing unlisted
is present, and the software that built it matches the software loading it
(this package exactly; torch, mujoco and numpy to major.minor).  A model that
runs on mismatched numerics fails silently, so a mismatch is an error unless
the caller opts out.  Every failure is a :class:`BundleError` naming the file
and the problem.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import logging
import os
import platform
import re
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import pipeline

FORMAT = "uam-runtime-bundle"
FORMAT_VERSION = 1
MANIFEST_FILE = "manifest.json"
PACKAGE = "uam-pipeline"
# Distributions whose major.minor must match (numerics of the policy and the physics).
STRICT = ("torch", "mujoco", "numpy")
RECORDED = ("numpy", "torch", "mujoco", "lerobot", "safetensors")

log = logging.getLogger(__name__)


class BundleError(ValueError):
    """A runtime bundle that cannot be built, is incomplete, tampered with or mismatched."""


@dataclass(frozen=True)
class FileEntry:
    """One file of the bundle: its path relative to the bundle root (POSIX), size and hash."""

    path: str
    size: int
    sha256: str


@dataclass(frozen=True)
class BundleManifest:
    """The parsed ``manifest.json`` (module doc); ``contents`` names the roles' paths."""

    format_version: int
    created: dict
    versions: dict
    contents: dict
    files: tuple[FileEntry, ...] = field(default=())

    @property
    def n_bytes(self) -> int:
        return sum(f.size for f in self.files)

    def to_json(self) -> dict:
        return {
            "format": FORMAT,
            "format_version": self.format_version,
            "created": self.created,
            "versions": self.versions,
            "contents": self.contents,
            "files": [{"path": f.path, "size": f.size, "sha256": f.sha256} for f in self.files],
        }

    def dumps(self) -> str:
        """The manifest's exact text (sorted keys: the same manifest, the same bytes)."""
        return json.dumps(self.to_json(), indent=2, sort_keys=True, allow_nan=False) + "\n"

    @classmethod
    def from_json(cls, data, where: str = MANIFEST_FILE) -> BundleManifest:
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            found = data.get("format") if isinstance(data, dict) else type(data).__name__
            raise BundleError(f"{where}: not a runtime bundle manifest (format {found!r})")
        if data.get("format_version") != FORMAT_VERSION:
            raise BundleError(
                f"{where}: bundle format version {data.get('format_version')!r}, this runtime "
                f"reads version {FORMAT_VERSION} only"
            )
        for key in ("created", "versions", "contents"):
            if not isinstance(data.get(key), dict):
                raise BundleError(f"{where}: {key!r} must be a mapping")
        for role, value in data["contents"].items():
            items = value if isinstance(value, list) else [value]
            if not all(v is None or isinstance(v, str) for v in items):
                raise BundleError(
                    f"{where}: contents.{role} must be a path, a list of paths or null"
                )
            for v in items:
                if v is not None:
                    check_relpath(v, f"{where}: contents.{role}")
        if not isinstance(data.get("files"), list):
            raise BundleError(f"{where}: 'files' must be a list")
        files, seen = [], set()
        for i, e in enumerate(data["files"]):
            ok = isinstance(e, dict) and isinstance(e.get("path"), str)
            ok = ok and isinstance(e.get("size"), int) and isinstance(e.get("sha256"), str)
            if not ok:
                raise BundleError(f"{where}: files[{i}] needs path (str), size (int), sha256 (str)")
            check_relpath(e["path"], where)
            if e["path"] in seen or e["path"] == MANIFEST_FILE:
                raise BundleError(f"{where}: file {e['path']!r} listed twice or reserved")
            seen.add(e["path"])
            files.append(FileEntry(e["path"], e["size"], e["sha256"]))
        return cls(
            FORMAT_VERSION, data["created"], data["versions"], data["contents"], tuple(files)
        )

    @classmethod
    def read(cls, root: Path, where: str | None = None) -> BundleManifest:
        """The manifest of the bundle folder ``root`` (messages name it ``where``)."""
        path = Path(root) / MANIFEST_FILE
        where = str(path) if where is None else where
        if not path.is_file() or path.is_symlink():
            raise BundleError(f"{where}: no manifest (incomplete bundle, or not a bundle)")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise BundleError(f"{where}: manifest is not valid JSON ({exc})") from None
        return cls.from_json(data, where=where)


def check_relpath(rel: str, where: str) -> PurePosixPath:
    """``rel`` as a safe relative POSIX path (no absolute path, ``..``, empty or odd parts)."""
    p = PurePosixPath(rel)
    if (
        not rel
        or p.is_absolute()
        or "\\" in rel
        or any(part in ("", ".", "..") for part in p.parts)
    ):
        raise BundleError(f"{where}: unsafe path {rel!r} (absolute, '..' or empty parts)")
    if str(p) != rel:
        raise BundleError(f"{where}: path {rel!r} is not in normal form ({str(p)!r})")
    return p


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def entries(root: Path) -> tuple[FileEntry, ...]:
    """The :class:`FileEntry` of every file under ``root`` but the manifest, sorted by path."""
    out = []
    for path in sorted(_walk(root)):
        if path != MANIFEST_FILE:
            full = root / path
            out.append(FileEntry(path, full.stat().st_size, sha256_file(full)))
    return tuple(out)


def verify_tree(root: Path, manifest: BundleManifest, label: str | None = None) -> None:
    """Every listed file present with its size and sha256, and nothing else (module doc).

    Messages name files as ``<label>/<path>`` (``label`` defaults to ``root``).
    """
    root = Path(root)
    label = str(root) if label is None else label
    for f in manifest.files:
        full, name = root / f.path, f"{label}/{f.path}"
        if full.is_symlink() or (full.exists() and not full.is_file()):
            raise BundleError(f"{name}: not a plain file (bundle files may not be links)")
        if not full.is_file():
            raise BundleError(f"{name}: missing (incomplete bundle; listed in the manifest)")
        size = full.stat().st_size
        if size != f.size:
            raise BundleError(f"{name}: size {size} != {f.size} in the manifest (tampered)")
        digest = sha256_file(full)
        if digest != f.sha256:
            raise BundleError(
                f"{name}: sha256 mismatch (tampered): {digest} != {f.sha256} in the manifest"
            )
    listed = {f.path for f in manifest.files} | {MANIFEST_FILE}
    extra = sorted(set(_walk(root, label)) - listed)
    if extra:
        raise BundleError(f"{label}: files not listed in the manifest: {', '.join(extra)}")
    for role, rel in _content_paths(manifest.contents):
        if rel not in listed:
            raise BundleError(f"{label}: contents.{role} names {rel!r}, not a listed file")


def _content_paths(contents: dict):
    for role, value in contents.items():
        if role == "policy_dir":
            continue
        for rel in value if isinstance(value, list) else [value]:
            if rel is not None:
                yield role, rel


def _walk(root: Path, label: str | None = None):
    """Relative POSIX paths of all non-directories under ``root`` (links refused)."""
    for dirpath, dirnames, filenames in os.walk(root):
        for name in [*dirnames, *filenames]:
            full = Path(dirpath, name)
            if full.is_symlink():
                rel = full.relative_to(root).as_posix()
                raise BundleError(f"{label or root}/{rel}: a link inside the bundle (refused)")
        for name in filenames:
            yield Path(dirpath, name).relative_to(root).as_posix()


def current_versions() -> dict[str, str | None]:
    """This process's versions: the package, python and the distributions of :data:`RECORDED`."""
    out: dict[str, str | None] = {
        PACKAGE: pipeline.__version__,
        "python": platform.python_version(),
    }
    for dist in RECORDED:
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def _major_minor(version: str | None) -> tuple[int, ...] | None:
    m = re.match(r"(\d+)\.(\d+)", "" if version is None else str(version))
    return (int(m[1]), int(m[2])) if m else None


def check_versions(recorded: dict, where: str, *, strict: bool = True) -> None:
    """Refuse a bundle built by another package version, or other torch/mujoco/numpy
    major.minor (``strict=False``: log those instead); other differences are logged."""
    now = current_versions()
    if recorded.get(PACKAGE) != now[PACKAGE]:
        raise BundleError(
            f"{where}: built by {PACKAGE} {recorded.get(PACKAGE)!r}, this is {now[PACKAGE]!r}"
        )
    for dist in ("python", *RECORDED):
        built, here = recorded.get(dist), now.get(dist)
        if built == here or (_major_minor(built) or 0) == _major_minor(here):
            continue
        msg = f"{where}: built with {dist} {built}, running {dist} {here}"
        if dist in STRICT and strict:
            raise BundleError(f"{msg} (major.minor differs; strict_versions=False to accept)")
        log.warning("%s", msg)
