"""``uam-run-mission``: run one cross-site mission in MuJoCo through the Scene Graph executor.

    uam-run-mission --mission water_then_discard --seed 0 [--ablation -G|-R|-H] \\
        [--source oracle|policy --bundle models/bundle.tar] [--method mpar] \\
        [--condition C0] [--composer rules|fixed] [--out outputs/run_mission]

The mission scene of ``(--mission, --seed)`` (:mod:`.mission_scene`) is
written as a USD stage and compiled, its Scene Graph built from the layout
(or read from ``--graph``), the instruction drawn from the family's phrasings
naming the object by colour (:func:`mission_instruction`), composed into a
plan (rules, or the fixed YAML plan of the family) and executed
(:class:`~.executor.MissionExecutor`) with the expert oracle or the bundle's
trained policy for the local skills.  The runtime settings come from the
bundle's ``runtime.json`` or, without a bundle, the config.  Writes
``result.json`` (:meth:`~.outcome.MissionResult.to_json`), ``scene_graph.json``,
``plan.json`` and ``mission.png`` (:func:`~.mission_plot.plot_mission`).
Exit status 0 on mission success, 1 on failure, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline import constants as C
from pipeline.infra.atomic import write_json

PROG = "uam-run-mission"
MISSION_TEXT_STREAM = 0x3E55  # seed stream of the mission instruction, beside the mission seed

# phrasings the rule composer understands ({obj}: the object by colour; receptacles by noun)
PHRASINGS = {
    "water_plant": ("water the plant with {obj}", "pour water from {obj} into the flower pot",
                    "use {obj} to water the plant"),
    "water_then_discard": ("water the plant with {obj}, then throw it away",
                           "use {obj} to water the plant and discard it in the trash bin "
                           "afterwards"),
    "discard_empty_bottle": ("throw {obj} into the trash bin", "discard {obj}",
                             "get rid of {obj}"),
    "store_rect_block": ("put {obj} into the storage box", "store {obj}"),
    "store_fan_block": ("put {obj} into the storage box", "store {obj}"),
}  # fmt: skip
if set(PHRASINGS) != set(C.MISSIONS):  # pragma: no cover - a data contract
    raise RuntimeError("PHRASINGS must cover constants.MISSIONS")


def mission_instruction(layout, rng: np.random.Generator) -> str:
    """One of the family's phrasings, naming the object as ``the <colour> <noun>``."""
    from pipeline.tasks.referring import NOUNS

    target = layout.asset(layout.target_id)
    options = PHRASINGS[layout.task]
    text = options[int(rng.integers(len(options)))]
    return text.format(obj=f"the {target.color} {NOUNS[target.category]}")


@dataclass
class MissionScene:
    """A compiled mission scene, its graph and the evaluator's truth."""

    layout: object
    scene: object
    graph: object
    expected: dict[str, str]  # category -> the instance the mission means


def prepare(mission: str, seed: int, workdir: str | Path, graph=None, offscreen=(640, 480),
            unique: bool = False) -> MissionScene:  # fmt: skip
    """Write, compile and graph the mission scene of ``(mission, seed)`` under ``workdir``."""
    from pipeline.scenegraph.builder import build_scene_graph
    from pipeline.scenegraph.mission_scene import mission_layout, receptacle_ids
    from pipeline.sim.synthesis import build_scene

    layout = mission_layout(mission, seed, unique=unique)
    scene = build_scene(layout, Path(workdir), offscreen=offscreen)
    graph = build_scene_graph(layout) if graph is None else graph
    target = layout.asset(layout.target_id)
    expected = {target.category: target.instance_id, **receptacle_ids(layout)}
    return MissionScene(layout, scene, graph, expected)


def compose(ms: MissionScene, instruction: str, composer: str = "rules"):
    """The mission plan of ``instruction`` (rules) or of the family (fixed YAML)."""
    from pipeline.scenegraph.composer import FixedPlanComposer, RuleComposer

    if composer == "fixed":
        return FixedPlanComposer().plan(ms.layout.task)
    return RuleComposer().compose(instruction, ms.graph)


def run_mission(ms: MissionScene, plan, runtime, skills, seed: int, **settings):
    """Execute ``plan`` on the prepared scene; ``settings`` go to ExecutorSettings."""
    from pipeline.scenegraph.executor import ExecutorSettings, MissionExecutor

    ex = MissionExecutor(ms.scene, ms.graph, runtime, skills, ExecutorSettings(**settings))
    return ex.run(plan, seed, ms.expected)


class PolicySkills:
    """Chunk sources from a trained policy client (the same one for every skill)."""

    def __init__(self, client, renderer, seed: int, timeout: float) -> None:
        self.client, self.renderer, self.seed, self.timeout = client, renderer, seed, timeout

    def __call__(self, layout, instruction: str, t0: float, rng):
        from pipeline.runtime.policy_source import PolicySource

        return PolicySource(self.client, seed=self.seed), self.timeout


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Run one cross-site mission.")
    p.add_argument("--mission", required=True, choices=C.MISSIONS)
    p.add_argument("--seed", type=int, default=0, help="mission scene seed (default 0)")
    p.add_argument("--ablation", default=None, choices=("-G", "-R", "-H"))
    p.add_argument("--source", default="oracle", choices=("oracle", "policy"))
    p.add_argument("--bundle", default=None, help="runtime bundle (needed for --source policy)")
    p.add_argument("--method", default=None, choices=("mpar", "nominal_time", "rtc_direct"))
    p.add_argument("--condition", default="C0", choices=("C0", "C1", "C2", "C3"))
    p.add_argument("--composer", default="rules", choices=("rules", "fixed"))
    p.add_argument("--instruction", default=None, help="mission text (default: drawn)")
    p.add_argument("--timeout", type=float, default=40.0, help="policy: simulated s per skill")
    p.add_argument("--out", default="outputs/run_mission")
    return p


def _runtime(bundle):
    from pipeline.config.compose import load_config
    from pipeline.runtime.settings import runtime_settings

    return runtime_settings(bundle.runtime if bundle is not None else load_config([]).runtime)


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    from pipeline.runtime.bundle import BundleError, load_bundle
    from pipeline.scenegraph.codec import save as save_graph
    from pipeline.scenegraph.composer import CompositionError
    from pipeline.scenegraph.executor import OracleSkills
    from pipeline.scenegraph.mission_plot import plot_mission

    if args.source == "policy" and not args.bundle:
        print(f"{PROG}: error: --source policy needs --bundle", file=sys.stderr)
        return 2
    try:
        bundle = load_bundle(args.bundle) if args.bundle else None
    except (BundleError, FileNotFoundError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runtime = _runtime(bundle)
    method = args.method or runtime.realization
    client = renderer = None
    try:
        if args.source == "policy":
            from pipeline.runtime.run_skill import _client
            from pipeline.sim.render import MultiViewRenderer

            args.device, args.server = "cpu", None
            client = _client(args, bundle)
            h, w = client.metadata["image_size"]
            ms = prepare(args.mission, args.seed, out, offscreen=(w, h))
            renderer = MultiViewRenderer(ms.scene.model, w, h, "fast")
            skills = PolicySkills(client, renderer, args.seed, args.timeout)
        else:
            ms = prepare(args.mission, args.seed, out)
            skills = OracleSkills(runtime)
        text = args.instruction or mission_instruction(
            ms.layout, np.random.default_rng([args.seed, MISSION_TEXT_STREAM])
        )
        try:
            plan = compose(ms, text, args.composer)
        except CompositionError as exc:
            print(f"{PROG}: error: cannot compose {text!r}: {exc}", file=sys.stderr)
            return 2
        res = run_mission(ms, plan, runtime, skills, args.seed, ablation=args.ablation,
                          method=method, condition=args.condition)  # fmt: skip
    finally:
        if renderer is not None:
            renderer.close()
        if client is not None:
            client.close()
        if bundle is not None:
            bundle.close()
    save_graph(ms.graph, out / "scene_graph.json")
    write_json(out / "plan.json", plan.to_json())
    write_json(out / "result.json", res.to_json())
    plot_mission(ms.graph, res.to_json(), out / "mission.png")
    counts = ", ".join(f"{k} {a}/{n}" for k, (a, n) in res.counts().items() if n)
    verdict = "success" if res.success else f"failure at {res.failure[0]}: {res.failure[1]}"
    print(
        f"{args.mission}/{args.seed} {args.ablation or 'full'} ({text!r}): {verdict}; "
        f"{counts}; {res.duration:.1f} s simulated, {res.wall_s:.1f} s wall -> {out}"
    )
    return 0 if res.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
