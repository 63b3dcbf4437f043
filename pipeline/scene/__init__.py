"""Scenes: procedural assets, the USD schema, the seeded randomiser and USD -> MuJoCo.

Typical use (nothing is imported here, so importing the package is cheap)::

    from pipeline.scene.randomiser import layout_for_seed
    from pipeline.scene.stage import write_stage, read_stage
    from pipeline.scene.compiler import compile_stage

    layout = layout_for_seed("grasp_bottle", seed=7)    # SceneLayout
    path = write_stage(layout, "data/scenes/grasp_bottle_7")  # .../scene.usda
    scene = compile_stage(path)                          # CompiledScene (key 0 "init")

Modules: ``layout`` (records), ``assets``/``asset_shapes``/``asset_types``/
``meshes`` (trimesh assets), ``schema``/``stage``/``asset_layer``/``usd_util``
(USD), ``environment``/``requests``/``ranges``/``placement``/``reach``/
``checks``/``randomiser`` (sampling), ``compiler``/``scene_visuals`` (MuJoCo),
``validate``/``errors`` (checks and :class:`~pipeline.scene.errors.SceneError`),
``geometry`` (numpy footprint and clearance helpers), ``batch`` (the scenes stage's set
of scene shards).

From this project it imports only :mod:`pipeline.robot`, :mod:`pipeline.constants`,
:mod:`pipeline.mj` and, in ``batch``, :mod:`pipeline.infra`; it must not import tasks,
planning, sim or any package built on them (they all read scenes), nor torch.  usd-core,
trimesh and, through :mod:`pipeline.mj`, MuJoCo are imported eagerly by the modules that
use them; ``layout`` imports only the standard library and must stay so, since planning
and tasks import it (and a test checks that planning loads no MuJoCo).
"""
