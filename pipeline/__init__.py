"""Scene-scale aerial manipulation: data pipeline and training workflow.

The library has no I/O or logging set-up at import time.  MuJoCo is imported
through :mod:`pipeline.mj` (which sets ``MUJOCO_GL`` first).

The subpackages make the expert data (``robot``, ``scene``, ``tasks``, ``planning``,
``sim``), turn it into a dataset and a trained policy (``data``, ``policy``, ``train``),
run, evaluate and improve that policy in closed loop (``runtime``, ``scenegraph``,
``eval``, ``aggregate``), and share the stage plumbing (``config``, ``infra``).  This
``__init__`` must import nothing, since every ``import pipeline.<package>`` runs it:
importing ``pipeline`` loads no subpackage and no third-party library.  Three libraries
are imported by one module each and by no other: ``mujoco`` by :mod:`pipeline.mj`,
``mlflow`` by :mod:`pipeline.infra.tracking` and ``ray`` by
:mod:`pipeline.infra.executor_ray`.
"""

__version__ = "0.1.0"
