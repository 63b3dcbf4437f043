"""Compose ``configs/`` with Hydra, validate it, and materialise ``params.yaml``.

Two ways to a :class:`~pipeline.config.schema.Config`:

- :func:`load_config` composes ``configs/config.yaml`` with Hydra overrides
  (``preset=smoke``, ``scene.n_per_skill=3``), as ``dvc exp run -S`` does;
- :func:`load_params` reads a materialised file (``params.yaml``), which is
  what the DVC stages read, so ``dvc repro`` needs no Hydra.

:func:`params_text` is the YAML that DVC's own Hydra composition writes
(``OmegaConf.to_yaml`` of the composed config), so the committed
``params.yaml`` is byte-identical to what ``dvc exp run`` regenerates for the
same overrides.  No custom (let alone ``eval``) resolvers are registered.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path

import yaml

from pipeline.config.errors import ConfigError, suggest
from pipeline.config.schema import Config
from pipeline.config.validate import build, has_path, to_dict

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"
CONFIG_NAME = "config"
PARAMS_FILE = "params.yaml"


def compose_dict(overrides: Sequence[str] = (), config_dir: Path = CONFIG_DIR) -> dict:
    """The composed (and resolved) configuration as a plain mapping."""
    from omegaconf import OmegaConf  # lazy: omegaconf, only on this path

    return OmegaConf.to_container(_compose(overrides, config_dir), resolve=True)


def load_config(overrides: Sequence[str] = (), config_dir: Path = CONFIG_DIR) -> Config:
    """Compose ``configs/`` with Hydra ``overrides`` and validate it into a :class:`Config`."""
    return build(Config, compose_dict(overrides, config_dir))


def params_text(overrides: Sequence[str] = (), config_dir: Path = CONFIG_DIR) -> str:
    """``params.yaml`` for ``overrides``, exactly as DVC's Hydra composition dumps it."""
    from omegaconf import OmegaConf  # lazy: omegaconf, only on this path

    cfg = _compose(overrides, config_dir)
    OmegaConf.resolve(cfg)
    build(Config, OmegaConf.to_container(cfg))  # refuse to write an invalid file
    return OmegaConf.to_yaml(cfg)


def load_params(path: str | Path = PARAMS_FILE) -> Config:
    """Read and validate a materialised configuration (``params.yaml``)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(
            f"{path}: no such params file; regenerate it with "
            "`python -m pipeline.config --write-params`"
        )
    with open(path, encoding="utf-8") as f:
        data = yaml.safe_load(f)
    try:
        return build(Config, data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


def config_hash(cfg: Config | dict) -> str:
    """A short stable hash of a configuration (or of part of one, as a mapping)."""
    tree = cfg if isinstance(cfg, dict) else to_dict(cfg)
    blob = json.dumps(tree, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def groups(config_dir: Path = CONFIG_DIR) -> dict[str, list[str]]:
    """Config group -> its option names (the YAML files in ``configs/<group>/``)."""
    return {
        d.name: sorted(p.stem for p in d.glob("*.yaml"))
        for d in sorted(config_dir.iterdir())
        if d.is_dir()
    }


def check_overrides(overrides: Sequence[str], config_dir: Path = CONFIG_DIR) -> None:
    """Refuse an override naming an unknown key or group option, with a suggestion."""
    options = groups(config_dir)
    for override in overrides:
        key, sep, value = override.lstrip("~+").partition("=")
        if not sep and not override.startswith("~"):
            raise ConfigError(f"override {override!r}: expected key=value")
        if key in options and "(" not in value and "," not in value:
            if value not in options[key]:
                raise ConfigError(
                    f"override {override!r}: no option {value!r} in group {key!r}"
                    f"{suggest(value, options[key])} (options: {', '.join(options[key])})"
                )
            continue
        ok, why = has_path(Config, key)
        if not ok:
            raise ConfigError(f"override {override!r}: {why}")


def _compose(overrides: Sequence[str], config_dir: Path):
    from hydra import compose, initialize_config_dir  # lazy: hydra, only on this path
    from hydra.errors import HydraException  # lazy: hydra, only on this path

    overrides = list(overrides)
    check_overrides(overrides, config_dir)
    try:
        with initialize_config_dir(str(Path(config_dir).resolve()), version_base=None):
            return compose(config_name=CONFIG_NAME, overrides=overrides)
    except HydraException as e:
        raise ConfigError(f"composing {config_dir}/{CONFIG_NAME}.yaml: {e}") from None
