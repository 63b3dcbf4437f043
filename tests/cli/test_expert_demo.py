"""``uam-expert-demo`` (``python -m pipeline.cli.expert_demo``): arguments in, a line per skill.

The demo itself is tested in ``tests/sim/test_expert_demo.py``; here it is a stand-in.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline import constants as C
from pipeline.cli import expert_demo

ENTRY = {"reason": "kept", "planning_s": 1.234, "execution_s": 0.5}


@pytest.fixture
def calls(monkeypatch):
    made = []

    def run_expert_demo(out, seed, skills, size, on_skill=None):
        made.append((out, seed, list(skills), size))
        for skill in skills:
            on_skill(skill, ENTRY)
        return {"seed": seed, "skills": dict.fromkeys(skills, ENTRY)}

    monkeypatch.setattr(expert_demo, "run_expert_demo", run_expert_demo)
    return made


def test_main_passes_the_arguments_and_prints_one_line_per_skill(calls, tmp_path, capsys):
    argv = ["--out", str(tmp_path), "--seed", "3", "--skills", "grasp_bottle", "water_plant"]
    assert expert_demo.main([*argv, "--size", "64"]) == 0
    assert calls == [(tmp_path, 3, ["grasp_bottle", "water_plant"], 64)]
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == ["grasp_bottle", "water_plant"]
    assert lines[0].split()[1:] == ["kept", "plan", "1.23s", "exec", "0.50s"]


def test_the_defaults_are_every_skill_seed_0_and_224_pixels(calls, tmp_path):
    assert expert_demo.main(["--out", str(tmp_path)]) == 0
    assert calls == [(Path(tmp_path), 0, list(C.SKILLS), 224)]


def test_out_is_required_and_an_unknown_skill_refused(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        expert_demo.main([])
    assert exc.value.code == 2 and "--out" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        expert_demo.main(["--out", str(tmp_path), "--skills", "juggle"])
    assert exc.value.code == 2 and "invalid choice: 'juggle'" in capsys.readouterr().err
