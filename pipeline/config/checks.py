"""The value checks the config schemas share: one error line naming the dotted key."""

from __future__ import annotations

from pipeline.config.errors import ConfigError, suggest


def positive(owner: str, record, *names: str) -> None:
    """ConfigError naming ``<owner>.<name>`` for the first field ``name`` of ``record`` that is
    not > 0."""
    for name in names:
        value = getattr(record, name)
        if value <= 0:
            raise ConfigError(f"{owner}.{name} must be > 0, got {value!r}")


def known(owner: str, name: str, values: tuple[str, ...], choices: tuple[str, ...]) -> None:
    """ConfigError naming ``<owner>.<name>`` for a value not among ``choices`` (did you mean)."""
    for v in values:
        if v not in choices:
            raise ConfigError(
                f"{owner}.{name}: unknown {v!r}{suggest(v, choices)} "
                f"(choices: {', '.join(choices)})"
            )
