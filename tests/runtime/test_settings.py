"""The runtime's limits from the config: the body clearance and the skill's whole-body envelope."""

from __future__ import annotations

import dataclasses
import json

import pytest
from omegaconf import OmegaConf

from pipeline.config.compose import load_config
from pipeline.config.errors import ConfigError
from pipeline.config.schema import Config
from pipeline.config.validate import build, to_dict
from pipeline.runtime.settings import BODY_GROUPS, runtime_settings
from pipeline.scene.randomiser import layout_for_seed


@pytest.fixture(scope="module")
def runtime():
    return to_dict(load_config(["preset=smoke"]).runtime)


def test_a_local_skills_limits_carry_its_envelope_with_a_looser_check(runtime):
    layout = layout_for_seed("grasp_rect_block", 0)
    opt, check = runtime_settings(runtime).limits(layout)
    names = [g.name for g in opt.envelope.groups]
    assert "support/gripper" in names and not set(BODY_GROUPS) & set(names)
    frac = runtime["limits"]["whole_body_check"]
    margins = [frac * g.margin for g in opt.envelope.groups]
    assert [g.margin for g in check.envelope.groups] == margins
    assert opt.scene is check.scene and opt.envelope.params is check.envelope.params


def test_no_envelope_when_off_without_a_layout_or_for_a_whole_mission(runtime):
    layout = layout_for_seed("water_plant", 0)
    off = {**runtime, "limits": {**runtime["limits"], "whole_body": False}}
    assert runtime_settings(off).limits(layout)[0].envelope is None
    settings = runtime_settings(runtime)
    assert settings.limits(None)[0].envelope is None
    mission = dataclasses.replace(layout, task="water_then_discard")  # not a local skill
    assert settings.limits(mission)[0].envelope is None
    held = settings.limits(layout)[0].envelope  # watering: the held bottle's spheres count
    assert {"static/held", "receptacle/held"} <= {g.name for g in held.groups}


def test_a_bundle_without_the_new_keys_is_a_clear_error(runtime):
    old = {**runtime, "limits": {k: v for k, v in runtime["limits"].items() if k != "whole_body"}}
    with pytest.raises(ConfigError, match=r"^runtime\.limits\.whole_body: missing key$"):
        runtime_settings(old)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ({"latency": {"native": "wall"}}, r"runtime\.latency\.native: 'wall' is not one of"),
        ({"realize": {"max_iter": 1.5}}, r"runtime\.realize\.max_iter: expected int"),
        ({"bridge": {"rates": []}}, r"runtime\.bridge: durations and rates must be non-empty"),
        ({"oracle": {"noise_pso": 0.1}}, r"runtime\.oracle\.noise_pso: unknown key"),
        ({"t_target": float("nan")}, r"runtime\.t_target: expected a finite number"),
    ],
)
def test_a_bad_runtime_json_gets_the_errors_of_bad_yaml(runtime, tmp_path, edit, message):
    """A bundle's runtime.json goes through the schema's validation, as the YAML does."""
    data = {
        k: {**v, **edit[k]} if isinstance(v, dict) and k in edit else v for k, v in runtime.items()
    }
    data.update({k: v for k, v in edit.items() if not isinstance(v, dict)})
    path = tmp_path / "runtime.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=message) as from_json:
        runtime_settings(json.loads(path.read_text()))
    with pytest.raises(ConfigError) as from_yaml:
        build(Config, {**to_dict(load_config(["preset=smoke"])), "runtime": data})
    assert str(from_json.value) == str(from_yaml.value)


def test_the_schema_record_is_taken_as_it_is_and_the_mapping_round_trips(runtime):
    cfg = load_config(["preset=smoke"]).runtime
    assert runtime_settings(cfg).config is cfg
    assert runtime_settings(runtime).config == cfg
    assert runtime_settings(OmegaConf.create(runtime)).config == cfg


def test_the_check_fraction_is_validated(runtime):
    limits = runtime_settings(runtime).config.limits
    assert dataclasses.replace(limits, whole_body_check=0.5).whole_body_check == 0.5
    with pytest.raises(ConfigError, match="whole_body_check"):
        dataclasses.replace(limits, whole_body_check=1.5)


def test_runtime_parameters_missing_a_group_are_refused_naming_it(runtime):
    old = {k: v for k, v in runtime.items() if k != "oracle"}
    with pytest.raises(ConfigError, match=r"^runtime\.oracle: missing key$"):
        runtime_settings(old)
    assert runtime_settings(runtime).config.realization == runtime["realization"]
