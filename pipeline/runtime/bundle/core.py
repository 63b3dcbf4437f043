"""The deployable runtime bundle: one checked folder (or tar) holding all the runtime needs.

The robot-side runtime should not need the repository, the dataset or the
training run, only this folder::

    manifest.json        format version, creation info, versions, size + sha256 of every file
    policy/              the checkpoint load_policy reads (config, weights, processor);
                         the training-only state (optimizer, trainer state) is left out
    stats.json           the dataset's meta/stats.json (quantile normalisation)
    robot/uam.xml        the UAM's MJCF (pipeline.robot.model.uam_xml)
    robot/params.json    the UAMParams, when they round-trip through JSON
    runtime.json         the runtime group of the configuration (realization, MPAR, ...)
    scene_graphs/*.json  optional scene graphs

:func:`build_bundle` writes it into a temporary sibling renamed into place, so
the folder is whole or absent; :func:`write_tar` packs it deterministically;
:func:`load_bundle` accepts either and trusts nothing it has not checked
(:mod:`.manifest`, :mod:`.tar`).  A tar is extracted once into a cache folder
named by the tar's sha256 (:func:`cache_root`: ``$UAM_BUNDLE_CACHE``, else
``$XDG_CACHE_HOME/uam/bundles`` or ``~/.cache/uam/bundles``), renamed into place whole, and
verified on every load like a folder; a copy that fails is extracted again.  So a killed
server leaves nothing in the system's temporary folder, and restarts do not re-extract.
Every failure is a :class:`BundleError` (a ``ValueError``) naming the file and the problem.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
import typing
from collections.abc import Collection, Sequence
from pathlib import Path

from pipeline.infra.atomic import replace_dir, temp_sibling
from pipeline.robot.model import uam_xml
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.runtime.bundle.manifest import (
    FORMAT_VERSION,
    MANIFEST_FILE,
    BundleError,
    BundleManifest,
    check_versions,
    current_versions,
    entries,
    sha256_file,
    verify_tree,
)
from pipeline.runtime.bundle.tar import extract_tar, write_tar_files

__all__ = ["Bundle", "BundleError", "BundleManifest", "build_bundle", "load_bundle", "write_tar"]

POLICY_DIR = "policy"
STATS_FILE = "stats.json"
RUNTIME_FILE = "runtime.json"
ROBOT_XML = "robot/uam.xml"
ROBOT_PARAMS = "robot/params.json"
SCENE_GRAPH_DIR = "scene_graphs"
REQUIRED = ("policy_dir", "stats", "runtime", "robot_xml")


def _json_text(data, what: str) -> str:
    try:
        return json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n"
    except (TypeError, ValueError) as exc:
        raise BundleError(f"{what}: not JSON-serialisable ({exc})") from None


def _read_json(path: Path, what: str):
    if not Path(path).is_file():
        raise BundleError(f"{what} {path}: not found")
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BundleError(f"{what} {path}: not valid JSON ({exc})") from None


# -- building --------------------------------------------------------------------------------


def build_bundle(
    out_dir: str | Path,
    *,
    policy_dir: str | Path,
    stats_path: str | Path,
    runtime: dict,
    params: UAMParams = DEFAULT_PARAMS,
    scene_graphs: Sequence[str | Path] = (),
    extra_info: dict | None = None,
    commit: str | None = None,
    leave_out: Collection[str] = (),
) -> BundleManifest:
    """Write the bundle folder ``out_dir`` (replacing an older one whole); its manifest.

    ``policy_dir`` is a checkpoint folder of :func:`pipeline.policy.registry.load_policy`
    whose top-level files named in ``leave_out`` are not copied (a training checkpoint's
    optimizer state: the caller, which knows the checkpoint's format, names them),
    ``runtime`` the plain mapping of the runtime config group, ``extra_info`` more
    creation info (e.g. ``config_hash``), recorded with ``commit``, the git commit of the
    code that built it (None: unknown).  The same inputs give the same bytes (no timestamps).
    """
    from pipeline.policy.registry import read_policy_type  # lazy: the policy package loads torch

    out_dir, policy_dir = Path(out_dir), Path(policy_dir)
    try:
        policy_type = read_policy_type(policy_dir)
    except (FileNotFoundError, ValueError) as exc:
        raise BundleError(f"policy_dir: {exc}") from None
    _read_json(stats_path, "stats")
    created = {"git_commit": commit, "policy_type": policy_type}
    created.update(extra_info or {})
    texts = {RUNTIME_FILE: _json_text(runtime, "runtime"), ROBOT_XML: uam_xml(params)}
    _json_text(created, "extra_info")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(out_dir)
    tmp.mkdir()
    try:
        tmp.chmod(0o755)
        _copy_policy(policy_dir, tmp / POLICY_DIR, frozenset(leave_out))
        shutil.copyfile(stats_path, tmp / STATS_FILE)
        params_text = params_json(params)
        if params_text is not None:
            texts[ROBOT_PARAMS] = params_text
        for rel, text in texts.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_text(text, encoding="utf-8")
        graphs = _copy_scene_graphs(scene_graphs, tmp)
        contents = {
            "policy_dir": POLICY_DIR,
            "stats": STATS_FILE,
            "runtime": RUNTIME_FILE,
            "robot_xml": ROBOT_XML,
            "robot_params": ROBOT_PARAMS if params_text is not None else None,
            "scene_graphs": graphs,
        }
        manifest = BundleManifest(
            FORMAT_VERSION, created, current_versions(), contents, entries(tmp)
        )
        (tmp / MANIFEST_FILE).write_text(manifest.dumps(), encoding="utf-8")
        replace_dir(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest


def _copy_policy(src: Path, dst: Path, leave_out: frozenset[str]) -> None:
    def ignore(folder: str, names: list[str]) -> list[str]:
        return [n for n in names if Path(folder) == src and n in leave_out]

    shutil.copytree(src, dst, ignore=ignore, copy_function=shutil.copyfile)


def indexed_scene_graphs(folder: str | Path, key: str = "missions") -> list[Path]:
    """The graph files an ``index.json`` in ``folder`` names (``{key: [{"graph": rel}, ...]}``,
    the missions stage's index); ``BundleError`` naming a missing or malformed index."""
    path = Path(folder) / "index.json"
    data = _read_json(path, "scene graph index")
    try:
        return [Path(folder) / e["graph"] for e in data[key]]
    except (KeyError, TypeError) as exc:
        raise BundleError(f"{path}: not a scene graph index (no {key}[*].graph: {exc})") from exc


def _copy_scene_graphs(paths: Sequence[str | Path], root: Path) -> list[str]:
    out = []
    for path in map(Path, paths):
        rel = f"{SCENE_GRAPH_DIR}/{path.name}"
        if path.suffix != ".json":
            raise BundleError(f"scene graph {path}: must be a .json file")
        if rel in out:
            raise BundleError(f"scene graph {path}: another scene graph is also named {path.name}")
        _read_json(path, "scene graph")
        (root / SCENE_GRAPH_DIR).mkdir(exist_ok=True)
        shutil.copyfile(path, root / rel)
        out.append(rel)
    return out


def write_tar(bundle_dir: str | Path, tar_path: str | Path) -> Path:
    """The verified bundle folder as a deterministic tar at ``tar_path`` (atomic)."""
    bundle_dir = Path(bundle_dir)
    manifest = BundleManifest.read(bundle_dir)
    verify_tree(bundle_dir, manifest)
    files = [MANIFEST_FILE, *(f.path for f in manifest.files)]
    return write_tar_files(bundle_dir, files, Path(tar_path))


# -- UAMParams <-> JSON ----------------------------------------------------------------------


def params_json(params: UAMParams) -> str | None:
    """``params`` as JSON text, or None when they do not come back equal from it."""
    try:
        text = _json_text(dataclasses.asdict(params), "params")
        return text if params_from_json(json.loads(text)) == params else None
    except (BundleError, TypeError, ValueError, KeyError):
        return None


def params_from_json(data: dict) -> UAMParams:
    """The :class:`UAMParams` of :func:`params_json`'s mapping."""
    return _typed(UAMParams, data)


def _typed(tp, value):
    if dataclasses.is_dataclass(tp):
        hints = typing.get_type_hints(tp)
        names = [f.name for f in dataclasses.fields(tp)]
        if not isinstance(value, dict) or set(value) != set(names):
            raise ValueError(f"{tp.__name__}: fields {names}, got {value!r}")
        return tp(**{n: _typed(hints[n], value[n]) for n in names})
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_typed(args[0], v) for v in value)
        return tuple(_typed(a, v) for a, v in zip(args, value, strict=True))
    if tp is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if tp in (int, str, bool) and type(value) is tp:
        return value
    raise TypeError(f"cannot read {value!r} as {tp}")


# -- loading ---------------------------------------------------------------------------------


@dataclasses.dataclass
class Bundle:
    """A verified bundle; for a tar, ``root`` is its cached extraction (module doc)."""

    root: Path
    manifest: BundleManifest
    source: Path | None = None  # the folder or tar it was loaded from

    def _path(self, role: str) -> Path:
        return self.root / self.manifest.contents[role]

    @property
    def policy_dir(self) -> Path:
        return self._path("policy_dir")

    @property
    def stats_path(self) -> Path:
        return self._path("stats")

    @property
    def runtime_path(self) -> Path:
        return self._path("runtime")

    @property
    def robot_xml_path(self) -> Path:
        return self._path("robot_xml")

    @property
    def robot_params_path(self) -> Path | None:
        rel = self.manifest.contents.get("robot_params")
        return self.root / rel if rel else None

    @property
    def scene_graph_paths(self) -> tuple[Path, ...]:
        return tuple(self.root / rel for rel in self.manifest.contents.get("scene_graphs") or ())

    @property
    def runtime(self) -> dict:
        """The runtime configuration the bundle was built with."""
        return json.loads(self.runtime_path.read_text(encoding="utf-8"))

    @property
    def stats(self) -> dict:
        return json.loads(self.stats_path.read_text(encoding="utf-8"))

    @property
    def robot_xml(self) -> str:
        return self.robot_xml_path.read_text(encoding="utf-8")

    def robot_params(self) -> UAMParams | None:
        """The robot's :class:`UAMParams` (None if the bundle holds only the MJCF)."""
        path = self.robot_params_path
        return params_from_json(json.loads(path.read_text(encoding="utf-8"))) if path else None

    def load_policy(self, device: str = "cpu"):
        """``(policy, processor)`` of the bundled checkpoint (eval mode)."""
        from pipeline.policy.registry import load_policy  # lazy: loads torch

        policy, processor = load_policy(self.policy_dir, device=device)
        return policy.eval(), processor

    def close(self) -> None:
        """Nothing to release (a tar's extraction stays cached); kept for ``with``."""

    def __enter__(self) -> Bundle:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


CACHE_ENV = "UAM_BUNDLE_CACHE"


def cache_root() -> Path:
    """Where tars are extracted (module doc)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "uam" / "bundles"


def _extract_cached(tar: Path, *, fresh: bool = False) -> Path:
    """The bundle folder of ``tar`` in the cache, extracted whole if absent (or ``fresh``)."""
    home = cache_root() / sha256_file(tar)[:32]
    if fresh and home.exists():
        shutil.rmtree(home)
    if not home.is_dir():
        home.parent.mkdir(parents=True, exist_ok=True)
        tmp = temp_sibling(home)
        tmp.mkdir()
        try:
            extract_tar(tar, tmp)
            os.replace(tmp, home)
        except OSError:  # another process renamed its copy first: keep that one
            shutil.rmtree(tmp, ignore_errors=True)
            if not home.is_dir():
                raise
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    tops = [p for p in home.iterdir() if p.is_dir()]
    if len(tops) != 1:
        raise BundleError(f"{home}: the cached extraction of {tar} is not one bundle folder")
    return tops[0]


def load_bundle(path: str | Path, *, strict_versions: bool = True) -> Bundle:
    """The bundle folder or tar at ``path``, verified (module doc); BundleError otherwise.

    ``strict_versions=False`` accepts another torch/mujoco/numpy major.minor (logged);
    the format and package versions must always match.
    """
    path = Path(path)
    if path.is_dir():
        return _verified(path, str(path), strict_versions, path)
    if not path.is_file():
        raise BundleError(f"{path}: no such bundle folder or tar file")
    root = _extract_cached(path)
    label = f"{path}:{root.name}"
    try:
        return _verified(root, label, strict_versions, path)
    except BundleError:  # the cached copy may have been altered since: extract it again
        return _verified(_extract_cached(path, fresh=True), label, strict_versions, path)


def timed_load(path: str | Path) -> tuple[float, float]:
    """Seconds to load and verify the bundle at ``path`` as a robot would (hashes, versions),
    then to load its policy on the CPU."""
    t0 = time.perf_counter()
    with load_bundle(path) as bundle:
        verify_s = time.perf_counter() - t0
        bundle.load_policy(device="cpu")
        return verify_s, time.perf_counter() - t0 - verify_s


def _verified(root: Path, label: str, strict_versions: bool, source: Path) -> Bundle:
    manifest = BundleManifest.read(root, f"{label}/{MANIFEST_FILE}")
    missing = [r for r in REQUIRED if not isinstance(manifest.contents.get(r), str)]
    if missing:
        raise BundleError(f"{label}/{MANIFEST_FILE}: contents lack {missing}")
    policy = manifest.contents["policy_dir"] + "/"
    if not any(f.path.startswith(policy) for f in manifest.files):
        raise BundleError(f"{label}/{MANIFEST_FILE}: no files listed under {policy}")
    verify_tree(root, manifest, label)
    check_versions(manifest.versions, f"{label}/{MANIFEST_FILE}", strict=strict_versions)
    return Bundle(root, manifest, source)
