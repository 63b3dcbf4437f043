"""Typed configuration: Hydra composition of ``configs/`` validated into dataclasses.

    from pipeline.config import load_config, load_params
    cfg = load_config(["preset=smoke", "scene.n_per_skill=2"])   # compose with Hydra
    cfg = load_params("params.yaml")                              # what the stages read

``python -m pipeline.config --write-params`` regenerates the committed
``params.yaml`` from the default preset (see :mod:`pipeline.config.compose`).

From this project it imports only :mod:`pipeline.constants` (and, in the ``__main__``
writer, :mod:`pipeline.infra.atomic`); it must import no domain package, not even lazily,
since :mod:`pipeline.infra` imports it and ``tests/infra/test_boundaries.py`` walks
through it.  PyYAML is imported eagerly, Hydra and OmegaConf when a config is composed.
"""

from pipeline.config.compose import (
    CONFIG_DIR,
    PARAMS_FILE,
    config_hash,
    load_config,
    load_params,
    params_text,
)
from pipeline.config.errors import ConfigError
from pipeline.config.schema import Config
from pipeline.config.validate import flatten, select, to_dict

__all__ = [
    "CONFIG_DIR",
    "PARAMS_FILE",
    "Config",
    "ConfigError",
    "config_hash",
    "flatten",
    "load_config",
    "load_params",
    "params_text",
    "select",
    "to_dict",
]
