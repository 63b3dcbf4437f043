"""Atomic writes and the temporaries a killed writer leaves (pipeline.infra.atomic)."""

from __future__ import annotations

import pytest

from pipeline.infra.atomic import replace_dir, temp_sibling, write_json, write_with


def test_temp_sibling_removes_only_the_leftovers_of_its_own_output(tmp_path, caplog):
    final = tmp_path / "dataset"
    (tmp_path / ".dataset.tmp-0123abcd" / "meta").mkdir(parents=True)  # killed mid-export
    (tmp_path / ".dataset.old-4242").mkdir()  # killed inside replace_dir
    (tmp_path / ".dataset.json.abc.tmp").write_text("{")  # another file's: not ours
    (tmp_path / ".datasets.tmp-0123abcd").mkdir()  # another output's
    (tmp_path / "dataset").mkdir()  # the output itself stays
    with caplog.at_level("WARNING"):
        tmp = temp_sibling(final)
    assert tmp.parent == tmp_path and tmp.name.startswith(".dataset.tmp-") and not tmp.exists()
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == [".dataset.json.abc.tmp", ".datasets.tmp-0123abcd", "dataset"]
    assert "left by an interrupted earlier run" in caplog.text
    assert temp_sibling(final) != tmp  # fresh each time


def test_write_with_and_replace_dir_leave_the_old_content_on_failure(tmp_path):
    path = write_json(tmp_path / "a.json", {"x": 1})

    def broken(tmp: str) -> None:
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        write_with(path, broken)
    assert path.read_text() == '{\n  "x": 1\n}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    new, dst = tmp_path / "new", tmp_path / "dst"
    new.mkdir()
    (new / "f").write_text("2")
    dst.mkdir()
    (dst / "f").write_text("1")
    replace_dir(new, dst)
    assert (dst / "f").read_text() == "2" and not new.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "dst"]


def test_files_written_atomically_get_the_umask_mode_not_mkstemps_0600(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        a = write_json(tmp_path / "a.json", {})
        assert a.stat().st_mode & 0o777 == 0o644
        os.umask(0o027)
        b = write_with(tmp_path / "b.bin", lambda p: open(p, "wb").close())
        assert b.stat().st_mode & 0o777 == 0o640
        secret = write_with(tmp_path / "key.pem", lambda p: open(p, "wb").close(), mode=0o600)
        assert secret.stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)
