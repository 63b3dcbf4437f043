"""The runtime's objects from the ``runtime`` config group (or a bundle's ``runtime.json``).

:func:`runtime_settings` validates the group (a :class:`~pipeline.config.schema.RuntimeConfig`,
an OmegaConf node or the plain mapping a bundle stores) through the schema's own
:func:`~pipeline.config.validate.build`, so a bad ``runtime.json`` is refused with the same
``ConfigError`` (naming the dotted ``runtime.`` key) as bad YAML, into a :class:`Runtime`;
:meth:`Runtime.limits` builds the optimiser's and the dense check's
:class:`~pipeline.runtime.realization.realize.Limits` for a scene layout (the base body's
collision spheres against the static scene, and with ``limits.whole_body`` the
skill's whole-body envelope, its margins times ``limits.whole_body_check`` in
the dense check), and :meth:`Runtime.method` the takeover of one
method under one latency condition (an MPAR or nominal-time one after
:func:`~pipeline.runtime.realization.warm.warm_once` has loaded the realization's compiled
kernels in this process).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from pipeline.config.runtime_schema import RuntimeConfig
from pipeline.config.validate import build
from pipeline.expert.obstacles import static_scene
from pipeline.planning.bounds import ArmBounds, BaseBounds, ClearanceBounds
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.runtime.realization.envelope import SkillEnvelope, skill_envelope
from pipeline.runtime.realization.mpar import Takeover
from pipeline.runtime.realization.path import DEFAULT_SCALES, DisagreementScales
from pipeline.runtime.realization.realize import Limits
from pipeline.runtime.realization.rtc_direct import RtcDirect
from pipeline.runtime.realization.warm import warm_once

METHODS = ("rtc_direct", "nominal_time", "mpar")
BODY_GROUPS = ("static/body", "support/body")  # the base body against the static scene


def _plain(node):
    """A plain nested mapping of an OmegaConf node (anything else as it is)."""
    try:
        from omegaconf import OmegaConf  # only for a composed node; a bundle needs no Hydra

        if OmegaConf.is_config(node):
            return OmegaConf.to_container(node, resolve=True)
    except ImportError:  # pragma: no cover - omegaconf ships with hydra
        pass
    return node


@dataclass(frozen=True)
class Runtime:
    """The runtime group (``config``) and the records the runtime builds from it."""

    config: RuntimeConfig
    scales: DisagreementScales = DEFAULT_SCALES  # of D (eq. 3): the library's, not the YAML's

    def limits(self, layout=None, params: UAMParams = DEFAULT_PARAMS) -> tuple[Limits, Limits]:
        """(optimiser limits, dense-check limits): the checked ones tightened for J_feas."""
        c = self.config.limits
        body = tuple(s for s in params.collision_spheres if s.body == "base")
        p_body = replace(params, collision_spheres=body)
        scene = static_scene(layout) if layout is not None else None
        envelope = self.envelope(layout, params)
        base = BaseBounds.from_profile(params, c)
        frac = c.joint_rate_fraction
        clearance = ClearanceBounds(c.clearance)
        check = Limits(
            base,
            ArmBounds.from_limits(params.joint_limits, 0.0, frac),
            p_body,
            scene,
            clearance,
            envelope and envelope.scaled(c.whole_body_check),
        )
        tight = c.opt_tighten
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
        if layout is None or not self.config.limits.whole_body:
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
            # lazy: loads mujoco, pxr, trimesh
            from pipeline.runtime.episode.loop import expected_latency

            rt = self.config
            return RtcDirect(expected_latency(rt.latency, condition), rt.rtc_exec_horizon)
        opt, check = self.limits(layout, params)
        warm_once(self.config, opt, check)  # the kernels loaded before the first chunk
        return Takeover(self.config, opt, check, align=name == "mpar", scales=self.scales)


def runtime_settings(node) -> Runtime:
    """:class:`Runtime` of the ``runtime`` group (module doc): a :class:`RuntimeConfig` as it
    is, a mapping validated as the YAML is (a ``ConfigError`` names the key at fault, e.g. one
    a bundle built before the key existed lacks)."""
    if isinstance(node, RuntimeConfig):
        return Runtime(node)
    return Runtime(build(RuntimeConfig, _plain(node), "runtime"))
