"""Skill-conditioned interaction regions and the candidate handoff set (paper, Sec. VI-B).

"For the resolved instance v*, a skill-conditioned geometric template defines
an interaction region I_k(v*) rather than a single handoff pose.  Intersecting
this region with clearance-eroded reachable Polyhedra and enforcing whole-body
feasibility yields the candidate handoff set H*."  Here:

* Template (:class:`RegionTemplate`: side grasp of a bottle, top grasp of a
  block, pour over a pot, release over a box or bin): a grid around the
  expert's own construction (:mod:`pipeline.tasks.goals`,
  :mod:`pipeline.expert.skillphases`) over the approach heading (the goal
  re-derived from a viewpoint turned about the object), joint 1 (the IK's
  redundancy: stand-off against height), an extra TCP back-off along the
  approach and an extra TCP height (a release: above its lowest clear height,
  found as :func:`~.skillphases.release_poses` finds it).  Each grid point is
  two rest poses by :func:`~pipeline.planning.ik.solve_ik`: the *handoff*
  (pre-grasp; pour pose with the wrist still level; pre-release) and the
  *interaction* pose (grasp; pour with the wrist rolled; release).
* Feasibility: IK within the joint limits; the handoff keeps the expert's
  transit margins to every obstacle group, the interaction pose the
  expert's rest check (margins for a release, no penetration for a grasp or a
  pour), exact box SDF, a held object included (:func:`slacks`).
* Free space: the cells keep 0.36 m around the *base*, so a hover just above
  a table lies in none.  A handoff links to the cells containing it and
  through its *approach box* (:func:`~.approach.attach`): the box of base positions
  grown from it (:func:`~.freespace.grow_box`) in C-space boxes - each
  obstacle's AABB (a round asset's disk: a stack of thin slabs) grown by
  sphere radius + margin and shifted by the sphere's offset at the handoff's
  yaw and joints - so the whole body, frozen at the handoff, keeps every margin
  anywhere in it (level hover; conservative, hence no box for a pose inside a
  C-space box).  It links to a cell where their overlap's inscribed radius
  exceeds ``attach_radius`` (> the corridor planner's margin).  A handoff
  with no link is rejected (``no_free_space``).
* The nominal point is the expert's own rest pose (for the -H ablation,
  :meth:`CandidateSet.nominal_only`), its problems recorded, not filtered.

The scene comes from the graph (:func:`graph_layout` rebuilds prims and
assets from the nodes): only the resolved nodes and the UAM state are needed.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.expert.obstacles import ROUND, planning_params
from pipeline.expert.skillphases import (
    Margins,
    Scenes,
    SkillContext,
    carry_theta1,
    contact_groups,
    grasp_poses,
    pour_tcp,
    release_poses,
    transit_groups,
)
from pipeline.expert.wholebody import PlanOptions
from pipeline.planning.collision import sphere_centers
from pipeline.planning.ik import SIDE_THETA1, TOP_THETA1, IKError, RestPose, solve_ik
from pipeline.robot.model import HOVER_ARM
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.scene.layout import AssetPlacement, Pose, SceneLayout, StaticPrim, UAMInitialState
from pipeline.scenegraph.graph.model import GRIPPER, Node, SceneGraph
from pipeline.scenegraph.navigation.approach import Attachment, HandoffScene, attach
from pipeline.tasks import geometry as G
from pipeline.tasks.goals import InteractionGoal, interaction_goal
from pipeline.tasks.skills import skill_spec

_UP = np.array([0.0, 0.0, 1.0])
_OPTIONS = PlanOptions()


@dataclass(frozen=True)
class RegionTemplate:
    """The grid of one skill kind: heading offsets (rad), joint-1 offsets (rad), extra
    TCP back-off along the approach (m) and extra TCP height (m); 0 is the expert's."""

    kind: str
    headings: tuple[float, ...]
    theta1: tuple[float, ...]
    backoffs: tuple[float, ...] = (0.0,)
    lifts: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        for name in ("headings", "theta1", "backoffs", "lifts"):
            v = tuple(float(x) for x in getattr(self, name))
            if not v or not all(math.isfinite(x) for x in v):
                raise ValueError(f"RegionTemplate {self.kind}: {name} must be finite, non-empty")
            if name in ("backoffs", "lifts") and min(v) < 0:
                raise ValueError(f"RegionTemplate {self.kind}: {name} must be >= 0")
            object.__setattr__(self, name, v)

    @property
    def size(self) -> int:
        return len(self.headings) * len(self.theta1) * len(self.backoffs) * len(self.lifts)


_H5 = (0.0, 0.2, -0.2, 0.4, -0.4)
TEMPLATES = {
    "side_grasp": RegionTemplate("side_grasp", _H5, (0.0, -0.1, 0.1), (0.0, 0.06), (0.0, 0.05)),
    "top_grasp": RegionTemplate(
        "top_grasp", (*_H5, 0.7, -0.7), (0.0, -0.12, 0.12), (0.0,), (0.0, 0.06)
    ),
    "pour": RegionTemplate("pour", _H5, (0.0, -0.1, 0.1), (0.0,), (0.0, 0.05)),
    "release": RegionTemplate("release", _H5, (0.0, -0.1, 0.1), (0.0,), (0.0, 0.05, 0.1, 0.15)),
}


@dataclass(frozen=True)
class RegionSettings:
    """Margins, approach-box growth and the weights of the terminal cost (SI units)."""

    margins: Margins = field(default_factory=Margins)  # the expert planner's clearances
    approach_step: float = 0.05  # m, face growth per round of an approach box
    approach_reach: float = 1.0  # m, how far an approach box may grow from its handoff
    attach_radius: float = 0.12  # m, inscribed radius of approach box ∩ cell (> corridor margin)
    deviation_weight: float = 1.0  # terminal cost per m from the nominal base position
    yaw_weight: float = 0.3  # per rad from the nominal yaw
    slack_target: float = 0.05  # m; below this clearance slack the terminal cost rises
    slack_weight: float = 5.0  # per m of slack missing

    def __post_init__(self) -> None:
        for name in ("approach_step", "approach_reach", "attach_radius"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"RegionSettings.{name} must be positive")
        for name in ("deviation_weight", "yaw_weight", "slack_target", "slack_weight"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"RegionSettings.{name} must be >= 0")


@dataclass(frozen=True, eq=False)
class Candidate:
    """A handoff rest pose, the interaction pose it leads to, and where it joins the graph."""

    pose: RestPose  # the handoff: base position, yaw, arm joints
    interaction: RestPose  # grasp / pour / release pose from the same heading and joint 1
    handoff_tcp: np.ndarray
    interaction_tcp: np.ndarray
    grid: tuple[float, float, float, float]  # (heading, theta1, back-off, lift) offsets
    slack: float  # m, min of the two checks (handoff: clearance - margin; interaction: as checked)
    cost: float  # terminal quality cost (>= 0)
    attachment: Attachment | None
    problems: tuple[str, ...] = ()  # why it is rejected (empty: feasible)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cost) and self.cost >= 0):
            raise ValueError(f"Candidate.cost must be finite and >= 0, got {self.cost}")
        if not self.problems and self.attachment is None:
            raise ValueError("Candidate: a feasible candidate needs an attachment")

    @property
    def feasible(self) -> bool:
        return not self.problems

    @property
    def pos(self) -> np.ndarray:
        return self.pose.pos

    def state(self, s: int = 4) -> np.ndarray:
        """The hover as a (s, 3) boundary state: position, then zero derivatives."""
        out = np.zeros((s, 3))
        out[0] = self.pose.pos
        return out


@dataclass(frozen=True, eq=False)
class CandidateSet:
    """H*: feasible handoffs (cheapest first), rejection counts and the nominal point."""

    skill: str
    target: str
    receptacle: str | None
    template: RegionTemplate
    candidates: tuple[Candidate, ...]
    rejected: tuple[tuple[str, int], ...]  # (reason, count), most frequent first
    nominal: Candidate | None  # the expert's rest pose (None: its IK fails), problems recorded
    ablation: str | None = None  # "-H": the nominal point only, unfiltered
    scene: HandoffScene | None = field(default=None, repr=False)  # the handoff's obstacles

    def __post_init__(self) -> None:
        if self.ablation not in (None, "-H"):
            raise ValueError(f"CandidateSet.ablation must be None or '-H', got {self.ablation!r}")
        if self.ablation is None and not all(c.feasible for c in self.candidates):
            raise ValueError("CandidateSet: every candidate of H* must be feasible")

    @property
    def fraction_feasible(self) -> float:
        return len(self.candidates) / self.template.size

    def nominal_only(self) -> CandidateSet:
        """The -H ablation: the expert's nominal point as the only handoff, unfiltered."""
        if self.nominal is None or self.nominal.attachment is None:
            why = "its IK fails" if self.nominal is None else "it joins no cell"
            raise ValueError(f"{self.skill} on {self.target}: no nominal handoff ({why})")
        return replace(self, candidates=(self.nominal,), ablation="-H")

    def attach(self, graph: SceneGraph, pose: RestPose, settings: RegionSettings | None = None):
        """Attach another pose (e.g. the UAM's start) with this set's obstacle groups."""
        if self.scene is None:
            raise ValueError("CandidateSet.attach: the set carries no obstacle groups")
        return attach(graph, self.scene, pose, settings or RegionSettings())


# --- the scene from the graph ------------------------------------------------------------


def _node(graph: SceneGraph, node: Node | str) -> Node:
    return graph.node(node) if isinstance(node, str) else node


def graph_layout(
    graph: SceneGraph,
    skill: str,
    target: Node | str,
    receptacle: Node | str | None = None,
    uam: UAMInitialState | None = None,
) -> SceneLayout:
    """The graph's prims and objects as a :class:`SceneLayout` for the expert's goal code.

    A held skill's target is taken as held (its pose is irrelevant, only its
    dims); ``uam`` defaults to the graph's start with the hover (or carry) arm.
    """
    spec = skill_spec(skill)
    t = _node(graph, target)
    r = _node(graph, receptacle) if receptacle is not None else None
    if t.kind != "object" or (r is not None and r.kind != "object"):
        raise ValueError(f"{skill}: target and receptacle must be object nodes")
    if not spec.target_held and t.held:
        raise ValueError(f"{skill}: {t.id} is held, a grasp needs it resting")
    if (spec.receptacle_category is None) != (r is None):
        raise ValueError(f"{skill}: receptacle {r.id if r else None!r} does not fit the skill")
    static = tuple(
        StaticPrim(n.id, n.category, n.area or "room", Pose(n.pos, n.quat), n.box.half, n.colour)
        for n in graph.furniture
    )
    held = t.id if spec.target_held else None
    assets = tuple(
        AssetPlacement(
            n.id,
            n.category,
            n.colour,
            n.area or "room",
            Pose(n.pos, n.quat),
            GRIPPER if n.id == held else (n.support or "floor"),
            dict(n.dims),
        )
        for n in graph.objects
    )
    if uam is None:
        arm = (0.5, math.pi / 2 - 0.5, 0.0) if held else HOVER_ARM
        uam = UAMInitialState(graph.start.pos, graph.start.yaw, arm, held is not None)
    return SceneLayout(graph.seed, skill, static, assets, uam, t.id, r.id if r else None, held)


def skill_context(
    layout: SceneLayout, goal: InteractionGoal, params: UAMParams, margins: Margins
) -> SkillContext:
    """The expert planner's context (obstacle sets, sphere models) for ``goal``."""
    free, free_sets = planning_params(params)
    held, held_sets = planning_params(params, layout.asset(goal.target_id))
    o, scenes = _OPTIONS, Scenes.of(layout, goal.base_yaw)
    lim = (o.transit.limits(params), o.fine.limits(params), o.transit_pieces)
    return SkillContext(
        layout, goal, params, free, held, free_sets, held_sets, scenes, margins, *lim
    )


def _groups(ctx: SkillContext, held: bool) -> tuple[HandoffScene, tuple]:
    """(the handoff's scene, the interaction pose's groups) as the expert checks them."""
    rnd = frozenset(a.instance_id for a in ctx.layout.assets if a.category in ROUND)
    if held:
        g = transit_groups(ctx, ctx.held, target=False)
        return HandoffScene(g, ctx.held_params, rnd), g
    scene = HandoffScene(transit_groups(ctx, ctx.free, target=True), ctx.free_params, rnd)
    return scene, contact_groups(ctx, ctx.free, target=True, held_support=False)


# --- the template grid -------------------------------------------------------------------


def template_kind(skill: str, goal: InteractionGoal) -> str:
    pred = skill_spec(skill).predicate
    if pred == "grasp":
        return "top_grasp" if goal.approach == "top" else "side_grasp"
    return "pour" if pred == "water" else "release"


def _turned(layout: SceneLayout, centre, dyaw: float) -> SceneLayout:
    """The layout seen from a viewpoint turned ``dyaw`` about ``centre`` (the goal's heading)."""
    u = np.asarray(layout.uam.pos, float)
    c, s = math.cos(dyaw), math.sin(dyaw)
    d = u[:2] - np.asarray(centre, float)[:2]
    pos = (centre[0] + c * d[0] - s * d[1], centre[1] + s * d[0] + c * d[1], u[2])
    uam = replace(layout.uam, pos=tuple(map(float, pos)), yaw=layout.uam.yaw + dyaw)
    return replace(layout, uam=uam)


def _poses(kind: str, ctx: SkillContext, t1: float, back: float, lift: float):
    """(handoff, interaction, handoff TCP, interaction TCP) of one grid point."""
    g, p, up = ctx.goal, ctx.params, lift * _UP
    if kind.endswith("grasp"):
        yaw = g.base_yaw if g.approach == "top" else None
        pre = g.pre_pos - back * g.approach_dir + up
        ik = dict(theta1=t1, yaw=yaw, name=f"grasp of {g.target_id}")
        h = solve_ik(p, pre, g.approach_dir, g.theta3, **ik)
        return h, solve_ik(p, g.tcp_pos, g.approach_dir, g.theta3, **ik), pre, g.tcp_pos
    fwd = np.array([math.cos(g.base_yaw), math.sin(g.base_yaw), 0.0])
    if kind == "pour":
        pot = G.centre(ctx.layout.asset(g.receptacle_id))[:2]
        tcp = pour_tcp(g, pot, _OPTIONS.pour_offset) + up
        i = solve_ik(p, tcp, fwd, g.theta3, theta1=t1, name=f"pour over {g.receptacle_id}")
        return RestPose(i.pos, i.yaw, (*i.theta[:2], 0.0)), i, tcp, tcp  # carried level
    i = solve_ik(p, g.tcp_pos, fwd, 0.0, theta1=t1, name=f"release over {g.receptacle_id}")
    i = i.moved((_clear_raise(ctx, i) + lift) * _UP)  # the expert's raise, then the lift
    tcp, rise = i.tcp(p), g.post_pos - g.tcp_pos
    return i.moved(rise), i, tcp + rise, tcp


def _clear_raise(ctx: SkillContext, pose: RestPose, step: float = 0.02, top: float = 0.3):
    """The lowest raise (m, in ``step`` s) at which a release pose keeps its margins, as
    :func:`~.skillphases.release_poses` chooses it (0 if none up to ``top``)."""
    raises = np.arange(round(top / step) + 1) * step
    groups = transit_groups(ctx, ctx.held, target=False)
    ok = slacks(groups, ctx.held_params, [pose.moved(r * _UP) for r in raises]) >= 0.0
    return float(raises[np.argmax(ok)]) if ok.any() else 0.0


def _nominal_theta1(kind: str, layout: SceneLayout) -> float:
    return {"side_grasp": SIDE_THETA1, "top_grasp": TOP_THETA1}.get(kind, carry_theta1(layout))


def _expert_pose(kind: str, ctx: SkillContext):
    """The expert's own (handoff, interaction, handoff TCP, TCP), or None if its IK fails."""
    try:
        if kind.endswith("grasp"):
            g = grasp_poses(ctx)
            return g["pre"], g["grasp"], g["pre"].tcp(ctx.params), g["grasp"].tcp(ctx.params)
        if kind == "release":
            r = release_poses(ctx)
            return r["pre"], r["release"], r["pre"].tcp(ctx.params), r["release"].tcp(ctx.params)
    except IKError:
        pass
    try:
        return _poses(kind, ctx, _nominal_theta1(kind, ctx.layout), 0.0, 0.0)
    except IKError:
        return None


# --- H*: the candidate handoff set ------------------------------------------------------


def slacks(groups, params: UAMParams, poses, margin: bool = True) -> np.ndarray:
    """(N,) smallest clearance (minus the group margin if ``margin``) of level hovers."""
    pos = np.array([p.pos for p in poses]).reshape(-1, 3)
    yaw = np.array([p.yaw for p in poses], float)
    theta = np.array([p.theta for p in poses]).reshape(-1, 3)
    centres = sphere_centers(params, pos, np.zeros_like(pos), yaw, theta)  # (N, S, 3)
    radii = np.array([s.radius for s in params.collision_spheres])
    out = np.full(len(pos), np.inf)
    for g in groups:
        idx = list(g.spheres)
        d = g.scene.signed_distance(centres[:, idx]) - radii[idx][:, None]  # (N, S_g, O)
        out = np.minimum(out, d.min(axis=(1, 2)) - (g.margin if margin else 0.0))
    return out


def _terminal_cost(pose: RestPose, slack: float, nominal, s: RegionSettings) -> float:
    cost = s.slack_weight * max(0.0, s.slack_target - slack)
    if nominal is not None:
        cost += s.deviation_weight * float(np.linalg.norm(pose.pos - nominal.pos))
        cost += s.yaw_weight * abs(math.remainder(pose.yaw - nominal.yaw, 2 * math.pi))
    return cost


def _evaluate(graph, kind, ctx, entries, nominal, s: RegionSettings, allow_contact=False):
    """Candidates of ``entries`` [(grid, (handoff, interaction, tcp, tcp))] from one heading.

    The handoff keeps the expert's margins (a transit end); the interaction
    pose keeps them for a release (as :func:`release_poses`) and must not
    penetrate for a grasp or pour (the expert's rest-pose check).
    """
    held = skill_spec(ctx.goal.skill).target_held
    hs, i_groups = _groups(ctx, held)
    sl_h = slacks(hs.groups, hs.params, [e[1][0] for e in entries])
    sl_i = slacks(i_groups, hs.params, [e[1][1] for e in entries], margin=kind == "release")
    out = []
    for (grid, (h, i, h_tcp, i_tcp)), a, b in zip(entries, sl_h, sl_i, strict=True):
        problems = [
            w for w, v in (("collision_handoff", a), ("collision_interaction", b)) if v < 0.0
        ]
        att = attach(graph, hs, h, s) if not problems or allow_contact else None
        if att is not None and not att.links:
            problems.append("no_free_space")
            att = attach(graph, hs, h, s, allow_contact=True) if allow_contact else None
        att = att if att is None or att.links else None
        slack = float(min(a, b))
        tcps = (np.asarray(h_tcp, float), np.asarray(i_tcp, float))
        cost = _terminal_cost(h, slack, nominal, s)
        out.append(Candidate(h, i, *tcps, grid, slack, cost, att, tuple(problems)))
    return out


def interaction_candidates(
    graph: SceneGraph,
    skill: str,
    target: Node | str,
    receptacle: Node | str | None = None,
    *,
    uam: UAMInitialState | None = None,
    params: UAMParams = DEFAULT_PARAMS,
    template: RegionTemplate | None = None,
    settings: RegionSettings | None = None,
) -> CandidateSet:
    """H* of ``skill`` on the resolved ``target`` (and ``receptacle``) in ``graph``.

    ``uam`` is the UAM's current state (the nominal heading looks from it;
    default: the graph's start).  Candidates are sorted by terminal cost; an
    empty set is returned, not raised (the router raises).  Raises ValueError
    for nodes that do not fit the skill or a template of another kind.
    """
    s = settings or RegionSettings()
    layout = graph_layout(graph, skill, target, receptacle, uam)
    goal = interaction_goal(layout)
    kind = template_kind(skill, goal)
    template = template or TEMPLATES[kind]
    if template.kind != kind:
        raise ValueError(
            f"{skill} on {goal.target_id} needs a {kind!r} template, not {template.kind!r}"
        )
    centre = G.centre(layout.asset(layout.receptacle_id or layout.target_id))
    ctx0 = skill_context(layout, goal, params, s.margins)
    expert = _expert_pose(kind, ctx0)
    nominal = None
    if expert is not None:
        nominal = _evaluate(graph, kind, ctx0, [((0.0,) * 4, expert)], None, s, True)[0]
    t1 = _nominal_theta1(kind, layout)
    accepted, reasons = [], Counter()
    for dyaw in template.headings:
        lay = _turned(layout, centre, dyaw) if dyaw else layout
        ctx = skill_context(lay, interaction_goal(lay), params, s.margins)
        entries = []
        for dt1 in template.theta1:
            for back in template.backoffs:
                for lift in template.lifts:
                    try:
                        poses = _poses(kind, ctx, t1 + dt1, back, lift)
                    except IKError:
                        reasons["joint_limits"] += 1
                        continue
                    entries.append(((dyaw, dt1, back, lift), poses))
        ref = nominal.pose if nominal is not None else None
        for c in _evaluate(graph, kind, ctx, entries, ref, s) if entries else ():
            if c.feasible:
                accepted.append(c)
            else:
                reasons[c.problems[0]] += 1
    accepted.sort(key=lambda c: c.cost)
    scene = _groups(ctx0, skill_spec(skill).target_held)[0]
    rejected = tuple(reasons.most_common())
    return CandidateSet(
        skill,
        goal.target_id,
        goal.receptacle_id,
        template,
        tuple(accepted),
        rejected,
        nominal,
        scene=scene,
    )
