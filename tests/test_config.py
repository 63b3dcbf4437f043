"""The typed Hydra configuration: presets, validation errors, the generated params.yaml."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
import yaml

from pipeline import constants as C
from pipeline.config import (
    CONFIG_DIR,
    Config,
    ConfigError,
    config_hash,
    load_config,
    load_params,
    params_text,
    to_dict,
)
from pipeline.config.__main__ import main as config_cli
from pipeline.config.seeds import evaluation_seeds, training_seeds
from pipeline.config.validate import build

REPO = Path(__file__).resolve().parent.parent


def test_the_default_preset_is_the_readme_job_on_a_cpu():
    cfg = load_config()
    assert isinstance(cfg, Config) and cfg.preset == "default"
    assert cfg.train.device == "cpu" and cfg.executor.kind == "process"
    assert cfg.task.skills == C.SKILLS
    assert cfg.paths.metrics_file("scenes") == "metrics/scenes.json"
    # a chunk runs about 1 s (4 of its 10 entries) before the next one takes over
    assert cfg.runtime.obs_period == 1.0 and cfg.runtime.obs_period >= 4 * cfg.runtime.chunk_dt
    assert load_config(["preset=smoke"]).runtime.obs_period == 0.25  # the group's default


def test_the_paper_preset_states_the_papers_scale_and_recipe():
    cfg = load_config(["preset=paper"])
    assert cfg.dataset.target_windows == 39_200
    assert (cfg.render.width, cfg.render.height) == (224, 224)
    assert cfg.policy.name == "pi05"
    assert (cfg.policy.lora_rank_language, cfg.policy.lora_rank_action_expert) == (16, 32)
    assert (cfg.train.steps, cfg.train.batch_size, cfg.train.warmup_steps) == (30_000, 32, 1_000)
    assert (cfg.train.lr_peak, cfg.train.lr_final) == (2.5e-5, 2.5e-6)
    assert cfg.train.device == "cuda"


def test_the_smoke_preset_is_small_and_overrides_apply_on_top_of_it():
    cfg = load_config(["preset=smoke", "scene.n_per_skill=3", "executor=serial"])
    assert cfg.preset == "smoke" and cfg.render.width == 64
    assert cfg.scene.n_per_skill == 3 and cfg.executor.kind == "serial"


def test_skills_get_disjoint_seeds_that_do_not_depend_on_the_skill_subset():
    cfg = load_config(["scene.n_per_skill=3"])
    seeds = [s for skill in C.SKILLS for s in cfg.scene.seeds(skill)]
    assert len(set(seeds)) == len(seeds) == 3 * len(C.SKILLS)
    assert cfg.scene.seeds("water_plant") == [300_000, 300_001, 300_002]


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("scene.n_per_skil=3", r"scene.n_per_skil: unknown key \(did you mean 'n_per_skill'\?\)"),
        ("scen.n_per_skill=3", r"scen.n_per_skill: unknown key \(did you mean 'scene'\?\)"),
        ("preset=smok", r"no option 'smok' in group 'preset' \(did you mean 'smoke'\?\)"),
        ("executor=rey", r"no option 'rey' in group 'executor' \(did you mean 'ray'\?\)"),
        ("scene.n_per_skill=many", r"scene.n_per_skill: expected int, got str 'many'"),
        ("render.preset=fastest", r"render.preset: 'fastest' is not one of .*did you mean 'fast'"),
        ("task.skills=[grasp_botle]", r"task.skills: unknown 'grasp_botle' \(did you mean"),
        ("train.device=true", r"train.device: True is not one of"),
        ("policy.velocity_dropout=1.5", r"policy.velocity_dropout must be in \[0, 1\], got 1.5"),
        ("policy.lora_rank_language=-1", r"policy.lora_rank_language must be >= 0 for compact"),
        ("policy.vision_grid=0", r"policy.vision_grid must be > 0, got 0"),
        ("policy.keypoints=-2", r"policy.keypoints must be >= 0 \(0: none\), got -2"),
        ("train.lr_peak=nan", r"train.lr_peak: expected a finite number, got nan"),
        ("train.lr_peak=inf", r"train.lr_peak: expected a finite number, got inf"),
        ("train.lr_final=-inf", r"train.lr_final: expected a finite number, got -inf"),
        ("render.width=1000000", r"render.width must be <= 4096 px, got 1000000"),
    ],
)
def test_a_bad_override_is_an_error_naming_the_key_with_a_suggestion(override, message):
    with pytest.raises(ConfigError, match=message):
        load_config([override])


def test_language_rank_zero_freezes_compacts_minilm_but_pi05_needs_its_lora():
    assert load_config(["policy.lora_rank_language=0"]).policy.lora_rank_language == 0
    with pytest.raises(ConfigError, match=r"policy.lora_rank_language must be >= 1 for pi05"):
        load_config(["policy=pi05", "policy.lora_rank_language=0"])


def test_the_default_policy_sees_the_whole_vision_map_and_the_group_default_pools_it():
    from pipeline.policy.compact.configuration_compact import CompactConfig
    from pipeline.policy.settings import policy_kwargs

    name, kwargs = policy_kwargs(load_config().policy)
    assert name == "compact" and kwargs["vision_grid"] == 8 and kwargs["vision_layer"] == "mid"
    cfg = CompactConfig(**kwargs)
    assert cfg.vision_tokens_per_camera == 64  # 128 px / block 10's stride 16, unpooled
    assert policy_kwargs(load_config(["preset=smoke"]).policy)[1]["vision_grid"] == 2


def test_a_params_file_with_an_unknown_or_missing_key_is_refused_naming_it(tmp_path):
    data = to_dict(load_config())
    data["scene"]["n_scenes"] = 4
    bad = tmp_path / "params.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"scene.n_scenes: unknown key"):
        load_params(bad)
    del data["scene"]["n_scenes"], data["render"]["width"]
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"render.width: missing key"):
        load_params(bad)
    with pytest.raises(ConfigError, match="no such params file"):
        load_params(tmp_path / "nope.yaml")


def test_types_are_checked_without_silent_coercion():
    data = to_dict(load_config())
    data["render"]["width"] = 64.0
    with pytest.raises(ConfigError, match=r"render.width: expected int, got float 64.0"):
        build(Config, data)
    data["render"]["width"] = True
    with pytest.raises(ConfigError, match=r"render.width: expected int, got bool"):
        build(Config, data)
    data["render"]["width"] = 64
    data["train"]["lr_peak"] = 1  # int -> float is the one widening allowed
    assert build(Config, data).train.lr_peak == 1.0


def test_cross_field_checks_name_both_fields():
    with pytest.raises(ConfigError, match=r"train.warmup_steps \(10\) must be < train.steps \(4\)"):
        load_config(["preset=smoke", "train.warmup_steps=10"])


@pytest.mark.parametrize("preset", ["smoke", "default", "paper"])
def test_evaluation_seeds_are_disjoint_from_every_training_seed(preset):
    cfg = load_config([f"preset={preset}"])
    trained = set().union(*map(set, training_seeds(cfg).values()))
    evaluated = set().union(*map(set, evaluation_seeds(cfg).values()))
    assert not trained & evaluated
    assert set(cfg.scene.seeds("grasp_bottle")) <= trained  # what the plan stage draws
    local = {cfg.eval.seed_base + i for i in range(cfg.eval.trials_per_cell)}
    assert local <= evaluated and cfg.mission.seed_base in evaluated


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            ["eval.seed_base=100"],
            r"scene.seeds\(grasp_bottle\) \(seeds 0..139\) and eval "
            r"\(seeds 100..104\) share seeds 100..104",
        ),
        (["scene.n_per_skill=7001"], r"and eval \(seeds 7000..7004\) share seeds 7000..7000"),
        (["mission.seed_base=150"], r"whole_task \(seeds 0..199\) and mission"),
        (["aggregate.seed_base=6990"], r"aggregate \(seeds 6990..7029\) and eval"),
        (["aggregate.seed_base=9100"], r"aggregate \(seeds 9100..9139\) and mission"),
    ],
)
def test_a_config_whose_evaluation_scenes_were_trained_on_is_refused(overrides, message):
    with pytest.raises(ConfigError, match=message):
        load_config(overrides)


def test_eval_source_lerobot_needs_the_stock_checkpoint_path():
    with pytest.raises(ConfigError, match=r"eval\.lerobot_policy: missing"):
        load_config(["eval.source=lerobot"])
    cfg = load_config(["eval.source=lerobot", "eval.lerobot_policy=outputs/act/pretrained_model"])
    assert (cfg.eval.source, cfg.eval.lerobot_policy) == ("lerobot", "outputs/act/pretrained_model")
    assert load_config().eval.lerobot_policy is None


def test_every_schema_field_has_a_value_in_every_preset():
    for preset in ("smoke", "default", "paper"):
        flat = to_dict(load_config([f"preset={preset}"]))
        assert set(flat) == {f.name for f in dataclasses.fields(Config)}


def test_the_committed_params_yaml_is_the_default_composition():
    committed = (REPO / "params.yaml").read_text()
    assert committed == params_text(), "regenerate: python -m pipeline.config --write-params"
    assert config_cli(["--check", "--params", str(REPO / "params.yaml")]) == 0


def test_params_yaml_is_exactly_what_dvcs_hydra_composition_writes(tmp_path):
    from dvc.utils.hydra import compose_and_dump

    out = tmp_path / "params.yaml"
    compose_and_dump(out, str(CONFIG_DIR), None, "config", str(tmp_path), ["preset=smoke"])
    assert out.read_text() == params_text(["preset=smoke"])


def test_the_configs_use_no_custom_or_eval_resolvers():
    for path in CONFIG_DIR.rglob("*.yaml"):
        for m in re.finditer(r"\$\{([^}]*)\}", path.read_text()):
            assert ":" not in m.group(1), f"{path}: resolver {m.group(0)}"


def test_the_config_hash_is_stable_and_sensitive():
    a, b = load_config(), load_config()
    assert config_hash(a) == config_hash(b)
    assert config_hash(a) != config_hash(load_config(["scene.n_per_skill=11"]))


def test_the_cli_writes_and_checks_a_params_file(tmp_path, capsys):
    path = tmp_path / "p.yaml"
    assert config_cli(["--write-params", "--params", str(path), "preset=smoke"]) == 0
    assert load_params(path).preset == "smoke"
    assert config_cli(["--check", "--params", str(path)]) == 0  # against the smoke it records
    assert "is up to date" in capsys.readouterr().out
    path.write_text(path.read_text().replace("n_per_skill: 1", "n_per_skill: 3"))
    assert config_cli(["--check", "--params", str(path)]) == 1
    out = capsys.readouterr().out
    assert "stale against the smoke preset" in out and "--write-params preset=smoke" in out
    assert config_cli(["--check", "--params", str(path), "preset=default"]) == 1  # explicit
    assert config_cli(["--show", "preset=smok"]) == 2
    assert "did you mean 'smoke'" in capsys.readouterr().err
