"""The runtime bundle as one tar file: deterministic to write, refused when unsafe to read.

:func:`write_tar` stores the bundle's files under one top folder (``bundle/``)
with sorted members and fixed metadata (mtime 0, uid/gid 0, no owner names,
mode 0644 for files and 0755 for folders), uncompressed, so the same bundle
gives the same bytes and a hash of the tar identifies it.  :func:`extract_tar`
accepts only plain files and folders below one top folder: absolute names,
``..``, links, devices and duplicate members are refused before anything is
written, and files are copied out by hand (never ``extractall``).
"""

from __future__ import annotations

import os
import tarfile
from pathlib import Path, PurePosixPath

from pipeline.infra.atomic import write_with
from pipeline.runtime.bundle.manifest import BundleError, check_relpath

TOP = "bundle"  # the tar's top folder


def _info(name: str, *, size: int = 0, folder: bool = False) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.type = tarfile.DIRTYPE if folder else tarfile.REGTYPE
    info.size = 0 if folder else size
    info.mode = 0o755 if folder else 0o644
    info.mtime = 0
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    return info


def write_tar_files(root: Path, files: list[str], tar_path: Path) -> Path:
    """Tar ``files`` (relative POSIX paths under ``root``) to ``tar_path``, atomically."""
    root = Path(root)
    folders = {str(p) for f in files for p in PurePosixPath(f).parents if str(p) != "."}
    members = sorted([(f, False) for f in files] + [(d, True) for d in folders])

    def write(tmp: str) -> None:
        with tarfile.open(tmp, "w", format=tarfile.PAX_FORMAT) as tar:
            tar.addfile(_info(TOP, folder=True))
            for rel, folder in members:
                name = f"{TOP}/{rel}"
                if folder:
                    tar.addfile(_info(name, folder=True))
                    continue
                path = root / rel
                with open(path, "rb") as f:
                    tar.addfile(_info(name, size=path.stat().st_size), f)
        os.chmod(tmp, 0o644)  # readable like the folder (the temporary file starts 0600)

    return write_with(tar_path, write)


def extract_tar(tar_path: Path, dest: Path) -> Path:
    """Extract a bundle tar into the empty folder ``dest``; returns its top folder."""
    tar_path = Path(tar_path)
    try:
        tar = tarfile.open(tar_path, "r:")
    except (tarfile.TarError, OSError) as exc:
        raise BundleError(f"{tar_path}: not a readable tar file ({exc})") from None
    with tar:
        try:
            members = tar.getmembers()
            top = _check_members(tar_path, members)
            for m in members:
                _extract(tar, m, Path(dest, *PurePosixPath(m.name).parts))
        except (tarfile.TarError, OSError) as exc:
            raise BundleError(f"{tar_path}: cannot extract ({exc})") from None
    return Path(dest, top)


def _extract(tar: tarfile.TarFile, member: tarfile.TarInfo, target: Path) -> None:
    if member.isdir():
        target.mkdir(parents=True, exist_ok=True)
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    src = tar.extractfile(member)
    with src, open(target, "xb") as out:  # "x": never overwrite what an earlier member wrote
        while block := src.read(1 << 20):
            out.write(block)


def _check_members(tar_path: Path, members: list[tarfile.TarInfo]) -> str:
    """The one top folder of ``members``; BundleError for any unsafe or odd member."""
    if not members:
        raise BundleError(f"{tar_path}: empty tar")
    seen: set[str] = set()
    tops: set[str] = set()
    for m in members:
        name = m.name.rstrip("/") if m.isdir() else m.name
        if m.issym() or m.islnk():
            raise BundleError(f"{tar_path}: member {m.name!r} is a link (refused)")
        if not (m.isreg() or m.isdir()):
            raise BundleError(
                f"{tar_path}: member {m.name!r} is a device or special file (refused)"
            )
        check_relpath(name, f"{tar_path}: member")
        if name in seen:
            raise BundleError(f"{tar_path}: member {name!r} appears twice")
        seen.add(name)
        tops.add(PurePosixPath(name).parts[0])
    if len(tops) != 1:
        raise BundleError(f"{tar_path}: members must share one top folder, found {sorted(tops)}")
    (top,) = tops
    if top not in seen or not any(m.isdir() and m.name.rstrip("/") == top for m in members):
        raise BundleError(f"{tar_path}: the top entry {top!r} must be a folder")
    return top
