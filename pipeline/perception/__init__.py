"""Perception: object estimates from the robot's own depth and segmentation views.

The first half of updating the Scene Graph online from what the UAM itself sees: the
``base`` and ``wrist`` cameras render a metric depth image and a segmentation image of
one physics state, each segmented object's pixels are back-projected into the world and
summarised as an :class:`~pipeline.perception.estimate.ObjectEstimate` (an axis-aligned
box: centre, half extents, how many points support it, which cameras saw it, when).
``estimate`` holds the record and the robust box of a point set, ``camera`` the pinhole
model (intrinsics, a camera's world pose, back-projection), ``visibility`` whether a view
shows an instance whole (numpy only, all three), ``observe`` the MuJoCo side (the depth +
segmentation renderer, the depth-noise model and
:func:`~pipeline.perception.observe.observe`).  An object no camera sees gets no
estimate: the estimators never read an object's true pose; ``truth``, the true boxes
that tests and benchmarks judge the estimates by, is the one module that does.

From this project it imports :mod:`pipeline.constants`, :mod:`pipeline.mj`, the layout
records of :mod:`pipeline.scene`, the rotation of a quaternion from
:mod:`pipeline.robot.state`, the asset extents of :mod:`pipeline.tasks.geometry` and the
renderer of :mod:`pipeline.sim.render`.  It must not import what consumes its
estimates or runs on top of it: ``pipeline.scenegraph``, ``pipeline.eval``,
``pipeline.train``, ``pipeline.policy``, ``pipeline.cli`` and ``pipeline.aggregate``
(``tests/test_layout.py`` checks it).  This ``__init__`` imports nothing, so the
numpy-only modules stay MuJoCo-free (``tests/perception/test_boundaries.py`` checks both).
"""
