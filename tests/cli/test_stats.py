"""``uam-stats`` (``python -m pipeline.cli.stats``): the exact statistics back, one-line errors.

Its use after a stock LeRobot tool is ``tests/stages/test_export_lerobot_tools.py``'s.
"""

from __future__ import annotations

import json
import shutil

from pipeline import constants as C
from pipeline.cli.stats import main
from tests.data.publish_support import (  # noqa: F401 (fixtures)
    dataset_fixture,
)


def test_rewrites_the_exact_entries_and_keeps_the_images(dataset, tmp_path, capsys):
    root = tmp_path / "copy"
    shutil.copytree(dataset[0], root)
    path = root / "meta" / "stats.json"
    before = json.loads(path.read_text())
    damaged = {k: v for k, v in before.items() if k != C.TARGET_CHUNK_STATS}
    damaged[C.OBS_STATE] = {**damaged[C.OBS_STATE], "q01": [0.0] * C.STATE_DIM}
    path.write_text(json.dumps(damaged))
    assert main([str(root)]) == 0
    assert capsys.readouterr().out.strip() == str(path)
    assert json.loads(path.read_text()) == before  # exactly what the export wrote


def test_not_a_dataset_is_one_line(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a LeRobot dataset" in err and err.startswith("stats:")
