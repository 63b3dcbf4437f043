"""The runtime's objects from the ``runtime`` config group (or a bundle's ``runtime.json``).

:func:`runtime_settings` turns the group (a :class:`~pipeline.config.schema.RuntimeConfig`,
an OmegaConf node or the plain dict a bundle stores) into a :class:`RuntimeSettings`;
:meth:`RuntimeSettings.limits` builds the optimiser's and the dense check's
:class:`~pipeline.runtime.realization.realize.Limits` for a scene layout (the base body's
collision spheres against the static scene, and with ``limits.whole_body`` the
skill's whole-body envelope, its margins times ``limits.whole_body_check`` in
the dense check), and :meth:`RuntimeSettings.method` the takeover of one
method under one latency condition.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, replace

from pipeline.config.runtime_schema import LimitsConfig
from pipeline.expert.obstacles import static_scene
from pipeline.planning.bounds import ArmBounds, BaseBounds, ClearanceBounds
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.runtime.episode.latency import LatencySettings
from pipeline.runtime.episode.sources import OracleNoise
from pipeline.runtime.realization.envelope import SkillEnvelope, skill_envelope
from pipeline.runtime.realization.mpar import (
    BridgeSettings,
    ProjectionSettings,
    Takeover,
    TakeoverSettings,
)
from pipeline.runtime.realization.realize import Limits, RealizeWeights
from pipeline.runtime.realization.rtc_direct import RtcDirect

METHODS = ("rtc_direct", "nominal_time", "mpar")
BODY_GROUPS = ("static/body", "support/body")  # the base body against the static scene


def _plain(node) -> dict:
    """A plain nested dict of a config record, an OmegaConf node or a mapping."""
    if dataclasses.is_dataclass(node):
        return dataclasses.asdict(node)
    try:
        from omegaconf import OmegaConf

        if OmegaConf.is_config(node):
            return OmegaConf.to_container(node, resolve=True)
    except ImportError:  # pragma: no cover - omegaconf ships with hydra
        pass
    if isinstance(node, Mapping):
        return {k: _plain(v) if isinstance(v, Mapping) else v for k, v in node.items()}
    raise TypeError(f"runtime settings: expected a mapping, got {type(node).__name__}")


@dataclass(frozen=True)
class RuntimeSettings:
    """Everything the runtime reads from the config, as the runtime's own records."""

    realization: str
    takeover: TakeoverSettings
    latency: LatencySettings
    limits_cfg: dict
    rtc_exec_horizon: int
    obs_period: float
    oracle_noise: OracleNoise

    def limits(self, layout=None, params: UAMParams = DEFAULT_PARAMS) -> tuple[Limits, Limits]:
        """(optimiser limits, dense-check limits): the checked ones tightened for J_feas."""
        c = self.limits_cfg
        body = tuple(s for s in params.collision_spheres if s.body == "base")
        p_body = replace(params, collision_spheres=body)
        scene = static_scene(layout) if layout is not None else None
        envelope = self.envelope(layout, params)
        base = BaseBounds.from_params(
            params,
            v_max=c["v_max"],
            a_max=c["a_max"],
            tilt_max=c["tilt_max"],
            body_rate_max=c["body_rate_max"],
            yaw_rate_max=c["yaw_rate_max"],
        )
        frac = float(c["joint_rate_fraction"])
        clearance = ClearanceBounds(float(c["clearance"]))
        check = Limits(
            base,
            ArmBounds.from_limits(params.joint_limits, 0.0, frac),
            p_body,
            scene,
            clearance,
            envelope and envelope.scaled(float(c["whole_body_check"])),
        )
        tight = float(c["opt_tighten"])
        opt = Limits(
            base.tightened(tight),
            ArmBounds.from_limits(params.joint_limits, 0.02, frac * (1 - tight)),
            p_body,
            scene,
            clearance,
            envelope,
        )
        return opt, check

    def envelope(self, layout, params: UAMParams = DEFAULT_PARAMS) -> SkillEnvelope | None:
        """The whole-body groups of a local skill's layout (None: off, no layout, or not a
        local skill's, e.g. a whole mission's), less the body-vs-static ones that
        ``limits.clearance`` already prices."""
        if layout is None or not self.limits_cfg["whole_body"]:
            return None
        try:
            full = skill_envelope(layout, params)
        except ValueError:  # not a local skill's layout (e.g. the whole-task baseline's)
            return None
        groups = tuple(g for g in full.groups if g.name not in BODY_GROUPS)
        return SkillEnvelope(full.params, groups)

    def method(self, name: str, condition: str, layout=None, params: UAMParams = DEFAULT_PARAMS):
        """The takeover of method ``name`` (one of METHODS) under latency ``condition``."""
        if name not in METHODS:
            raise ValueError(f"unknown realization method {name!r}; expected one of {METHODS}")
        if name == "rtc_direct":
            from pipeline.runtime.episode.loop import expected_latency

            return RtcDirect(expected_latency(self.latency, condition), self.rtc_exec_horizon)
        opt, check = self.limits(layout, params)
        return Takeover(self.takeover, opt, check, align=name == "mpar")


REQUIRED = (
    "realization",
    "t_target",
    "t_lead",
    "rtc_exec_horizon",
    "obs_period",
    "projection",
    "bridge",
    "realize",
    "limits",
    "latency",
    "oracle",
)

LIMIT_KEYS = tuple(f.name for f in dataclasses.fields(LimitsConfig))  # the schema's, in order


def runtime_settings(node) -> RuntimeSettings:
    """:class:`RuntimeSettings` of the ``runtime`` group (module doc).

    Raises ``ValueError`` naming the missing keys (e.g. a bundle built before a key existed).
    """
    d = _plain(node)
    missing = [k for k in REQUIRED if k not in d]
    missing += [f"limits.{k}" for k in LIMIT_KEYS if k not in d.get("limits", {})]
    if missing:
        raise ValueError(f"runtime parameters lack {missing}: rebuild the bundle with this version")
    pr, br, re_, la, orc = (d[k] for k in ("projection", "bridge", "realize", "latency", "oracle"))
    takeover = TakeoverSettings(
        t_target=float(d["t_target"]),
        t_lead=float(d["t_lead"]),
        projection=ProjectionSettings(
            back=pr["back"],
            ahead=pr["ahead"],
            min_improvement=pr["min_improvement"],
            max_disagreement=pr["max_disagreement"],
        ),
        bridge=BridgeSettings(
            durations=tuple(br["durations"]), rates=tuple(br["rates"]), min_suffix=br["min_suffix"]
        ),
        realize=replace(
            RealizeWeights(),
            intervals=int(re_["intervals"]),
            max_iter=int(re_["max_iter"]),
            cross_track=float(re_["cross_track"]),
            along_track=float(re_["along_track"]),
        ),
    )
    latency = LatencySettings(
        native=la["native"],
        native_median=la["native_median"],
        native_log_sd=la["native_log_sd"],
        native_min=la["native_min"],
        hold=la["hold"],
        hold_window=tuple(la["hold_window"]),
    )
    noise = OracleNoise(pos=orc["noise_pos"], yaw=orc["noise_yaw"], joint=orc["noise_joint"])
    return RuntimeSettings(
        d["realization"],
        takeover,
        latency,
        dict(d["limits"]),
        int(d["rtc_exec_horizon"]),
        float(d["obs_period"]),
        noise,
    )
