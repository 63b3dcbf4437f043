"""Did-you-mean for a misspelt key in ``dvc exp run -S`` (Hydra composition through DVC).

DVC composes ``params.yaml`` with Hydra itself (``.dvc/config``: ``hydra.enabled``), and a
misspelt override (``-S scene.n_per_skil=3``) stops there with Hydra's "Key 'n_per_skil' is
not in struct", before any stage (and the ``check_params`` gate) runs.  Before composing,
DVC imports the Hydra plugins under ``<repo>/hydra_plugins`` (its ``hydra.plugins_path``,
the repository root by default); importing this one wraps Hydra's override step so that
such a failure says what ``python -m pipeline.config`` says instead, with the closest key::

    ERROR: unexpected error - override 'scene.n_per_skil=3': scene.n_per_skil: unknown key
    (did you mean 'n_per_skill'?); scene has n_per_skill, first_seed, seed_stride, max_retries

Hydra has no hook for its override errors, hence the wrapper; anything the project's check
does not refuse gets Hydra's own error unchanged.  Nothing here is a plugin class: Hydra
imports the module and finds none to register.
"""

from __future__ import annotations

import functools

from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.errors import ConfigCompositionException

from pipeline.config.compose import check_overrides
from pipeline.config.errors import ConfigError

_apply = ConfigLoaderImpl._apply_overrides_to_config


@functools.wraps(_apply)
def _apply_with_suggestions(overrides, cfg) -> None:
    try:
        _apply(overrides, cfg)
    except ConfigCompositionException:
        try:
            check_overrides([o.input_line for o in overrides if o.input_line])
        except ConfigError as ours:
            raise ConfigCompositionException(str(ours)) from None  # DVC prints the chain
        raise


if not getattr(_apply, "_uam_wrapped", False):
    _apply_with_suggestions._uam_wrapped = True
    ConfigLoaderImpl._apply_overrides_to_config = staticmethod(_apply_with_suggestions)
