"""The articulated UAM: one source of its parameters, its MJCF model and its controller.

``params`` holds every mass, length and limit; ``model`` builds the MJCF from them;
``state`` has the state, reference and command records; ``kinematics`` and ``flatness``
are the batched numpy math (with Jacobians and gradients) the planners use, ``_scalar``
the same math in plain floats for the 500 Hz ``controller`` (SE(3) geometric base
control, rate-limited arm and gripper servos), ``linalg`` small 3-D helpers faster than
numpy's on tiny arrays (the controller's, and the planners' collision model's);
``mjio`` reads the state from, and writes the commands to, a MuJoCo model; ``references``
are analytic references for tests and demos.

It is the bottom of the stack: from this project it imports only :mod:`pipeline.constants`
and :mod:`pipeline.mj`, and it must import no other pipeline package (they all build on
it), nor torch.  MuJoCo reaches it only through :mod:`pipeline.mj`, in ``model`` and
``mjio`` (and ``references``, which imports ``model``); every other module is numpy only
and must stay MuJoCo-free, since the planners import them (tests check that
``kinematics``, ``flatness`` and all of :mod:`pipeline.planning` load no MuJoCo).
"""
