"""The names a training run's folder uses, for the stages that only locate its outputs.

Kept apart from :mod:`pipeline.train.stage` (which imports torch) so that a stage module
naming a trained policy's folder (``aggregate``, ``bundle``, ``evaluate``) does not load
torch when it is imported, nor in every worker process that re-imports it under the
``spawn`` start method.
"""

from __future__ import annotations

FINAL_DIR = "final"  # the checkpoint of the fixed train.final_step
DEPLOYED_STATS = "stats.json"  # beside a deployed policy's final/: its dataset's stats
