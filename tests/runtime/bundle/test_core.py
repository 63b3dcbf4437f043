"""The runtime bundle: build, tar, load back and run; every way a bundle must be refused."""

from __future__ import annotations

import io
import json
import logging
import shutil
import tarfile
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline import constants as C
from pipeline.robot.model import uam_xml
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.runtime.bundle import core as B
from pipeline.runtime.bundle.core import BundleError, load_bundle, write_tar
from pipeline.runtime.bundle.manifest import MANIFEST_FILE, sha256_file
from pipeline.train.checkpoint import OPTIM_JSON, OPTIM_TENSORS, TRAINER_STATE
from tests.policy.compact_support import make_batch, shared_policy, single_thread  # noqa: F401
from tests.runtime.bundle_support import (  # noqa: F401 (fixtures)
    RUNTIME,
    build,
    built_fixture,
    copy_bundle,
    inputs_fixture,
)

pytestmark = pytest.mark.usefixtures("single_thread")


def _edit_manifest(root: Path, edit) -> None:
    path = root / MANIFEST_FILE
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


# -- what a bundle holds ---------------------------------------------------------------------


def test_the_bundle_holds_the_policy_stats_robot_and_runtime_and_lists_every_file(built, inputs):
    m = built.manifest
    paths = {f.path for f in m.files}
    assert paths == {
        "policy/config.json",
        "policy/model.safetensors",
        "policy/processor.json",
        "stats.json",
        "runtime.json",
        "robot/uam.xml",
        "robot/params.json",
    }
    assert not {OPTIM_JSON, OPTIM_TENSORS, TRAINER_STATE} & {Path(p).name for p in paths}
    for f in m.files:
        assert f.size == (built.dir / f.path).stat().st_size
        assert f.sha256 == sha256_file(built.dir / f.path)
    for name in ("config.json", "model.safetensors", "processor.json"):
        assert (built.dir / "policy" / name).read_bytes() == (inputs.policy_dir / name).read_bytes()
    manifest = json.loads((built.dir / MANIFEST_FILE).read_text())
    assert manifest["format_version"] == 1 and manifest["created"]["config_hash"] == "abc123"
    assert manifest["created"]["policy_type"] == "compact"
    assert set(manifest["versions"]) >= {"uam-pipeline", "python", "numpy", "torch", "mujoco"}
    assert set(manifest["versions"]) >= {"lerobot", "safetensors"}
    assert manifest["versions"]["torch"] == torch.__version__.split("+")[0]


def test_a_loaded_bundle_exposes_its_parts_and_runs_its_policy(built, inputs):
    with load_bundle(built.dir) as bundle:
        assert bundle.runtime == RUNTIME
        assert bundle.robot_xml == uam_xml(DEFAULT_PARAMS)
        assert bundle.robot_params() == DEFAULT_PARAMS
        assert bundle.stats == json.loads(inputs.stats_path.read_text())
        assert bundle.scene_graph_paths == ()
        policy, processor = bundle.load_policy(device="cpu")
    assert processor.image_size == (64, 64) and not policy.training
    batch = make_batch(1, target=False)
    got = policy.sample_chunk(batch, generator=torch.Generator().manual_seed(3))
    want = shared_policy().sample_chunk(batch, generator=torch.Generator().manual_seed(3))
    assert got.shape == (1, C.CHUNK_LEN, C.ACTION_DIM) and torch.equal(got, want)
    world = processor.decode(got[0], np.zeros(4), np.zeros(3))
    assert np.isfinite(world).all()


def test_the_robot_model_of_the_bundle_compiles(built):
    from pipeline.mj import mujoco

    model = mujoco.MjModel.from_xml_string(load_bundle(built.dir).robot_xml)
    assert model.nu > 0


def test_scene_graphs_are_copied_and_listed(tmp_path, inputs):
    graphs = []
    for name in ("site_a.json", "site_b.json"):
        graphs.append(tmp_path / name)
        graphs[-1].write_text(json.dumps({"nodes": [name]}))
    build(tmp_path / "bundle", inputs, scene_graphs=graphs)
    bundle = load_bundle(tmp_path / "bundle")
    assert [p.name for p in bundle.scene_graph_paths] == ["site_a.json", "site_b.json"]
    assert json.loads(bundle.scene_graph_paths[1].read_text()) == {"nodes": ["site_b.json"]}
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "site_a.json").write_text("{}")
    with pytest.raises(BundleError, match=r"also named site_a\.json"):
        build(tmp_path / "b2", inputs, scene_graphs=[graphs[0], tmp_path / "other" / "site_a.json"])


# -- the tar -----------------------------------------------------------------------------------


def test_the_tar_round_trips_through_a_cached_extraction(built):
    with tarfile.open(built.tar) as tar:
        names = tar.getnames()
        assert names == sorted(names) and names[0] == "bundle"
        assert {m.mtime for m in tar} == {0} and {(m.uid, m.gid) for m in tar} == {(0, 0)}
    bundle = load_bundle(built.tar)
    assert bundle.manifest == built.manifest
    for f in built.manifest.files:
        assert (bundle.root / f.path).read_bytes() == (built.dir / f.path).read_bytes()
    policy, _ = bundle.load_policy()
    assert policy.policy_type == "compact"
    root = bundle.root
    bundle.close()
    assert root.is_dir()  # kept: a restarted server reads it, nothing is left in /tmp


def test_the_cache_is_keyed_by_the_tars_sha_reused_and_repaired(built, tmp_path, monkeypatch):
    from pipeline.runtime.bundle.core import cache_root
    from pipeline.runtime.bundle.manifest import sha256_file

    monkeypatch.setenv("UAM_BUNDLE_CACHE", str(tmp_path / "cache"))
    assert cache_root() == tmp_path / "cache"
    first = load_bundle(built.tar).root
    assert first.parent == tmp_path / "cache" / sha256_file(built.tar)[:32]
    assert [p.name for p in (tmp_path / "cache").iterdir()] == [first.parent.name]  # no temps
    weights = next(f for f in built.manifest.files if f.path.endswith(".safetensors"))
    marker = (first / weights.path).stat().st_mtime_ns
    assert load_bundle(built.tar).root == first  # reused, not extracted again
    assert (first / weights.path).stat().st_mtime_ns == marker
    (first / weights.path).write_bytes(b"tampered in the cache")
    again = load_bundle(built.tar)  # verification fails, so the tar is extracted afresh
    assert (again.root / weights.path).read_bytes() == (built.dir / weights.path).read_bytes()
    stale = tmp_path / "cache" / f".{first.parent.name}.tmp-0badc0de"
    stale.mkdir()  # a killed extraction's leftover
    shutil.rmtree(first.parent)
    load_bundle(built.tar)
    assert not stale.exists()  # an extraction of the same tar removes its own leftovers
    monkeypatch.delenv("UAM_BUNDLE_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_root() == tmp_path / "xdg" / "uam" / "bundles"


def test_the_same_inputs_give_the_same_tar_bytes(tmp_path, built, inputs):
    build(tmp_path / "again", inputs)
    tar = write_tar(tmp_path / "again", tmp_path / "again.tar")
    assert tar.read_bytes() == built.tar.read_bytes()


def test_a_tampered_tar_names_the_file(tmp_path, built):
    with tarfile.open(built.tar) as tar:
        at = tar.getmember("bundle/policy/config.json").offset_data
    data = bytearray(built.tar.read_bytes())
    data[at] ^= 0x01
    (tmp_path / "t.tar").write_bytes(bytes(data))
    with pytest.raises(BundleError, match=r"t\.tar:bundle/policy/config\.json: sha256 mismatch"):
        load_bundle(tmp_path / "t.tar")


def _tar_with(path: Path, members: list[tuple[tarfile.TarInfo, bytes]]) -> Path:
    with tarfile.open(path, "w") as tar:
        for info, data in members:
            info.size = len(data) if info.isreg() else 0
            tar.addfile(info, io.BytesIO(data) if info.isreg() else None)
    return path


def _member(name: str, kind=tarfile.REGTYPE, link: str = "") -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.type, info.linkname = kind, link
    return info


@pytest.mark.parametrize(
    ("member", "message"),
    [
        (_member("bundle/../x"), "unsafe path 'bundle/../x'"),
        (_member("../x"), "unsafe path '../x'"),
        (_member("/etc/x"), "unsafe path '/etc/x'"),
        (_member("bundle/link", tarfile.SYMTYPE, "/etc/passwd"), "'bundle/link' is a link"),
        (_member("bundle/hard", tarfile.LNKTYPE, "bundle/manifest.json"), "is a link"),
        (_member("bundle/dev", tarfile.CHRTYPE), "'bundle/dev' is a device or special file"),
        (_member("other/x"), "one top folder"),
        (_member("bundle/manifest.json"), "appears twice"),
    ],
)
def test_an_unsafe_tar_member_is_refused_before_anything_is_written(tmp_path, member, message):
    tar = _tar_with(
        tmp_path / "bad.tar",
        [
            (_member("bundle", tarfile.DIRTYPE), b""),
            (_member("bundle/manifest.json"), b"{}"),
            (member, b"payload"),
        ],
    )
    with pytest.raises(BundleError, match=message):
        load_bundle(tar)
    assert not (tmp_path / "x").exists()


def test_a_file_that_is_not_a_tar_is_refused(tmp_path):
    (tmp_path / "x.tar").write_bytes(b"definitely not a tar" * 40)
    with pytest.raises(BundleError, match="not a readable tar"):
        load_bundle(tmp_path / "x.tar")
    with pytest.raises(BundleError, match="no such bundle"):
        load_bundle(tmp_path / "absent")


# -- a bundle folder that must be refused --------------------------------------------------


def test_a_changed_byte_is_a_hash_mismatch_naming_the_file(tmp_path, built):
    root = copy_bundle(built, tmp_path / "b")
    weights = root / "policy" / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(BundleError, match=r"policy/model\.safetensors: sha256 mismatch \(tamper"):
        load_bundle(root)
    weights.write_bytes(bytes(data) + b"x")
    with pytest.raises(BundleError, match=r"model\.safetensors: size \d+ != \d+ in the manifest"):
        load_bundle(root)


def test_a_removed_file_makes_the_bundle_incomplete(tmp_path, built):
    root = copy_bundle(built, tmp_path / "b")
    (root / "policy" / "processor.json").unlink()
    with pytest.raises(BundleError, match=r"policy/processor\.json: missing \(incomplete"):
        load_bundle(root)
    (root / MANIFEST_FILE).unlink()
    with pytest.raises(BundleError, match="no manifest"):
        load_bundle(root)


def test_an_extra_file_or_a_link_is_refused(tmp_path, built):
    root = copy_bundle(built, tmp_path / "b")
    (root / "policy" / "extra.txt").write_text("hello")
    with pytest.raises(BundleError, match=r"not listed in the manifest: policy/extra\.txt"):
        load_bundle(root)
    (root / "policy" / "extra.txt").unlink()
    (root / "robot" / "link.xml").symlink_to(root / "robot" / "uam.xml")
    with pytest.raises(BundleError, match=r"robot/link\.xml: a link"):
        load_bundle(root)


def test_another_format_version_is_refused(tmp_path, built):
    root = copy_bundle(built, tmp_path / "b")
    _edit_manifest(root, lambda d: d.update(format_version=2))
    with pytest.raises(BundleError, match="bundle format version 2, this runtime reads version 1"):
        load_bundle(root)
    _edit_manifest(root, lambda d: d.update(format="something-else", format_version=1))
    with pytest.raises(BundleError, match="not a runtime bundle manifest"):
        load_bundle(root)


def test_another_package_version_is_refused_even_when_not_strict(tmp_path, built):
    root = copy_bundle(built, tmp_path / "b")
    _edit_manifest(root, lambda d: d["versions"].update({"uam-pipeline": "9.9.9"}))
    for strict in (True, False):
        with pytest.raises(
            BundleError, match=r"built by uam-pipeline '9\.9\.9', this is '0\.1\.0'"
        ):
            load_bundle(root, strict_versions=strict)


@pytest.mark.parametrize("dist", ["torch", "mujoco", "numpy"])
def test_another_major_minor_of_torch_mujoco_numpy_is_refused_unless_not_strict(
    tmp_path, built, caplog, dist
):
    root = copy_bundle(built, tmp_path / "b")
    here = built.manifest.versions[dist]
    _edit_manifest(root, lambda d: d["versions"].update({dist: "0.1.0"}))
    with pytest.raises(BundleError, match=rf"built with {dist} 0\.1\.0, running {dist} {here}"):
        load_bundle(root)
    with caplog.at_level(logging.WARNING):
        load_bundle(root, strict_versions=False)
    assert f"built with {dist} 0.1.0" in caplog.text
    patch = ".".join(here.split(".")[:2]) + ".999"  # the same major.minor: accepted
    _edit_manifest(root, lambda d: d["versions"].update({dist: patch}))
    load_bundle(root)


def test_a_manifest_listing_an_unsafe_path_is_refused(tmp_path, built):
    root = copy_bundle(built, tmp_path / "b")
    _edit_manifest(root, lambda d: d["files"][0].update(path="../outside.json"))
    with pytest.raises(BundleError, match=r"unsafe path '\.\./outside\.json'"):
        load_bundle(root)
    _edit_manifest(root, lambda d: d["files"][0].update(path=built.manifest.files[0].path))
    _edit_manifest(root, lambda d: d["contents"].update(policy_dir="../elsewhere"))
    with pytest.raises(BundleError, match=r"contents\.policy_dir: unsafe path '\.\./elsewhere'"):
        load_bundle(root)
    _edit_manifest(root, lambda d: d["contents"].update(policy_dir="policy", scene_graphs={}))
    with pytest.raises(BundleError, match=r"contents\.scene_graphs must be a path"):
        load_bundle(root)


# -- building ----------------------------------------------------------------------------------


def test_a_failed_build_leaves_no_output_and_no_temporary_folder(tmp_path, inputs):
    bad = tmp_path / "graph.json"
    bad.write_text("{not json")
    with pytest.raises(BundleError, match=r"scene graph .*graph\.json: not valid JSON"):
        build(tmp_path / "out" / "bundle", inputs, scene_graphs=[bad])
    assert list((tmp_path / "out").iterdir()) == []


def test_a_failed_rebuild_keeps_the_older_bundle_whole(tmp_path, inputs, monkeypatch):
    build(tmp_path / "bundle", inputs)
    before = (tmp_path / "bundle" / MANIFEST_FILE).read_bytes()

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(B, "entries", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        build(tmp_path / "bundle", inputs, extra_info={"other": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bundle"]
    assert (tmp_path / "bundle" / MANIFEST_FILE).read_bytes() == before
    load_bundle(tmp_path / "bundle")


def test_bad_inputs_are_refused_naming_them(tmp_path, inputs):
    with pytest.raises(BundleError, match=r"policy_dir: .*not a policy checkpoint folder"):
        B.build_bundle(
            tmp_path / "b", policy_dir=tmp_path, stats_path=inputs.stats_path, runtime={}
        )
    with pytest.raises(BundleError, match=r"stats .*missing\.json: not found"):
        B.build_bundle(
            tmp_path / "b",
            policy_dir=inputs.policy_dir,
            stats_path=tmp_path / "missing.json",
            runtime={},
        )
    with pytest.raises(BundleError, match="runtime: not JSON-serialisable"):
        B.build_bundle(
            tmp_path / "b",
            policy_dir=inputs.policy_dir,
            stats_path=inputs.stats_path,
            runtime={"x": float("nan")},
        )
    assert list(tmp_path.iterdir()) == []


def test_robot_params_round_trip_through_json():
    text = B.params_json(DEFAULT_PARAMS)
    assert text is not None and B.params_from_json(json.loads(text)) == DEFAULT_PARAMS
    with pytest.raises(ValueError, match="UAMParams: fields"):
        B.params_from_json({"base_mass": 1.0})


def test_an_index_names_the_scene_graphs_and_a_bad_one_is_refused(tmp_path):
    (tmp_path / "index.json").write_text(json.dumps({"missions": [{"graph": "graphs/a.json"}]}))
    assert B.indexed_scene_graphs(tmp_path) == [tmp_path / "graphs" / "a.json"]
    (tmp_path / "index.json").write_text(json.dumps({"missions": [{"stage": "x"}]}))
    with pytest.raises(BundleError, match=r"not a scene graph index \(no missions\[\*\]\.graph"):
        B.indexed_scene_graphs(tmp_path)
    with pytest.raises(BundleError, match=r"scene graph index .*other/index\.json: not found"):
        B.indexed_scene_graphs(tmp_path / "other")
