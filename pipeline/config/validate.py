"""Mapping -> typed dataclass records, with errors that name the dotted key.

:func:`build` walks a schema dataclass and the composed mapping together:
an unknown key is refused with the closest known key as a suggestion, a
missing key is named, and every leaf is checked against its annotation
(``int``, ``float``, ``str``, ``bool``, ``Literal[...]``, ``tuple[T, ...]``,
``T | None`` and nested dataclasses).  No coercion beyond int -> float; a float must be
finite (``nan`` and ``inf`` are refused: NaN passes every ``<=`` check after it).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any, Literal

from pipeline.config.errors import ConfigError, suggest


def build[T](cls: type[T], data: Any, path: str = "") -> T:
    """An instance of the dataclass ``cls`` from ``data`` (checked; see the module doc)."""
    where = path or "config"
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            raise ConfigError(
                f"{_join(path, key)}: unknown key{suggest(key, fields)}; "
                f"{where} has {', '.join(fields)}"
            )
    hints = typing.get_type_hints(cls)
    values = {}
    for name, field in fields.items():
        if name in data:
            values[name] = _check(hints[name], data[name], _join(path, name))
        elif field.default is dataclasses.MISSING:
            raise ConfigError(f"{_join(path, name)}: missing key")
    return cls(**values)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else str(key)


def _check(hint: Any, value: Any, path: str) -> Any:
    """``value`` checked against the annotation ``hint`` (tuples built from lists)."""
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        return build(hint, value, path)
    if origin in (types.UnionType, typing.Union):
        return _check_union(typing.get_args(hint), value, path)
    if origin is Literal:
        choices = typing.get_args(hint)
        if value not in choices:
            raise ConfigError(
                f"{path}: {value!r} is not one of {', '.join(map(repr, choices))}"
                f"{suggest(value, map(str, choices))}"
            )
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path}: expected a list, got {_describe(value)}")
        item = typing.get_args(hint)[0]
        return tuple(_check(item, v, f"{path}[{i}]") for i, v in enumerate(value))
    return _check_scalar(hint, value, path)


def _check_union(options: tuple, value: Any, path: str) -> Any:
    if value is None and type(None) in options:
        return None
    rest = [o for o in options if o is not type(None)]
    if len(rest) != 1:
        raise ConfigError(f"{path}: unions other than 'T | None' are not supported")
    return _check(rest[0], value, path)


def _check_scalar(hint: Any, value: Any, path: str) -> Any:
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if hint in (int, float) and isinstance(value, bool):
        raise ConfigError(f"{path}: expected {hint.__name__}, got {_describe(value)}")
    if hint in (int, float, str, bool) and not isinstance(value, hint):
        raise ConfigError(f"{path}: expected {hint.__name__}, got {_describe(value)}")
    if hint is float and not math.isfinite(value):  # nan passes every comparison check
        raise ConfigError(f"{path}: expected a finite number, got {value!r}")
    return value


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"


def to_dict(cfg: Any) -> dict:
    """The nested plain mapping of a config record (tuples as lists, YAML-ready)."""

    def plain(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [plain(x) for x in v]
        return v

    return plain(dataclasses.asdict(cfg))


def flatten(tree: Mapping, prefix: str = "") -> dict[str, Any]:
    """``{"scene.n_per_skill": 10, ...}``: dotted keys of a nested mapping."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = _join(prefix, key)
        if isinstance(value, Mapping):
            flat.update(flatten(value, name))
        else:
            flat[name] = value
    return flat


def select(flat: Mapping[str, Any], prefixes: Iterable[str]) -> dict[str, Any]:
    """The entries of a flattened mapping at or under any of the dotted ``prefixes``."""
    prefixes = tuple(prefixes)
    return {k: v for k, v in flat.items() if any(k == p or k.startswith(p + ".") for p in prefixes)}


def has_path(cls: type, dotted: str) -> tuple[bool, str]:
    """Whether ``dotted`` names a field of the schema ``cls``; else an error message."""
    parts = dotted.split(".")
    current: Any = cls
    for i, part in enumerate(parts):
        if not dataclasses.is_dataclass(current):
            return False, f"{'.'.join(parts[:i])} is not a group; it has no key {part!r}"
        hints = typing.get_type_hints(current)
        if part not in hints:
            where = ".".join(parts[:i]) or "config"
            return (
                False,
                f"{dotted}: unknown key{suggest(part, hints)}; {where} has {', '.join(hints)}",
            )
        current = hints[part]
    return True, ""
