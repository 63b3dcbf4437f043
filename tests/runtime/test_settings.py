"""The runtime's limits from the config: the body clearance and the skill's whole-body envelope."""

from __future__ import annotations

import dataclasses

import pytest

from pipeline.config.compose import load_config
from pipeline.config.validate import to_dict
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
    with pytest.raises(ValueError, match=r"limits\.whole_body.*rebuild the bundle"):
        runtime_settings(old)


def test_the_check_fraction_is_validated():
    from pipeline.config.errors import ConfigError
    from pipeline.config.runtime_schema import LimitsConfig

    good = dict(
        v_max=1.0,
        a_max=1.0,
        tilt_max=0.4,
        body_rate_max=1.0,
        yaw_rate_max=1.0,
        joint_rate_fraction=1.0,
        opt_tighten=0.1,
        clearance=0.03,
        whole_body=True,
    )
    LimitsConfig(**good, whole_body_check=0.5)
    with pytest.raises(ConfigError, match="whole_body_check"):
        LimitsConfig(**good, whole_body_check=1.5)


def test_runtime_parameters_missing_a_limit_or_group_are_refused_naming_them(runtime):
    old = {k: v for k, v in runtime.items() if k != "oracle"}
    old["limits"] = {k: v for k, v in runtime["limits"].items() if k != "whole_body_check"}
    with pytest.raises(ValueError, match=r"lack \['oracle', 'limits.whole_body_check'\]"):
        runtime_settings(old)
    assert runtime_settings(runtime).realization == runtime["realization"]
