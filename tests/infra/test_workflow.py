"""A stage's command line: a bad configuration is one line on stderr and exit status 2."""

from __future__ import annotations

from stages import scenes


def test_a_misspelt_key_is_one_line_naming_it_and_exit_2(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing may be written if the config is refused
    assert scenes.main(["preset=smoke", "scene.n_per_skil=3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err  # one line, no traceback
    assert err.startswith("python -m stages.scenes: error: override 'scene.n_per_skil=3'")
    assert "scene.n_per_skil: unknown key" in err
    assert "did you mean 'n_per_skill'" in err
    assert list(tmp_path.iterdir()) == []


def test_a_missing_params_file_is_named(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert scenes.main(["--params", "nowhere.yaml"]) == 2
    assert "nowhere.yaml" in capsys.readouterr().err


def test_the_headline_keeps_the_named_figures_time_and_memory_in_order():
    from pipeline.infra.workflow import headline

    metrics = {
        "rounds": 2,
        "round1_success_rate": 0.4,
        "round1_loss": 1.0,
        "round2_success_rate": 0.5,
        "seconds": 3.0,
        "peak_memory_mb": 9.0,
        "other": 1,
    }
    got = headline(metrics, ("rounds", "round*_success_rate", "absent"))
    assert list(got) == [
        "rounds",
        "round1_success_rate",
        "round2_success_rate",
        "seconds",
    ]
    assert headline({"x": 1}, ()) == {}
