"""Typed, validated game configs built from frozen dataclasses.

Each field is declared with `param(default, doc, ...)`, which stores its docstring and bounds in
the field's metadata, so `config_from_data` can reject unknown keys and impossible values with a
`ConfigError` naming the field, and `describe_config` can print the documentation.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from typing import Any

from arena.games.base import ConfigError


def param(default: Any, doc: str, *, min: float | None = None, max: float | None = None, **kwargs: Any) -> Any:
    """A config field with its documentation and inclusive numeric bounds."""
    metadata = {"doc": doc, "min": min, "max": max}
    if isinstance(default, (list, dict, set)) or dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=lambda: default, metadata=metadata, **kwargs)
    return dataclasses.field(default=default, metadata=metadata, **kwargs)


_BUILT: dict[tuple[type, str], Any] = {}
"""Configs already built from the same data (configs are frozen: one object serves every match)."""


def config_from_data(cls: type, data: Any, path: str = "") -> Any:
    """Build the dataclass `cls` from plain data, checking keys, types and bounds."""
    if not path:
        try:
            key = (cls, json.dumps(data, sort_keys=True))
        except (TypeError, ValueError):
            key = None
        if key is not None and key in _BUILT:
            return _BUILT[key]
        config = _build(cls, data, path)
        if key is not None and len(_BUILT) < 1024:
            _BUILT[key] = config
        return config
    return _build(cls, data, path)


def _build(cls: type, data: Any, path: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(path or cls.__name__, f"expected a table of fields, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{path}.{unknown[0]}" if path else unknown[0]
        raise ConfigError(where, f"unknown field (known: {', '.join(sorted(fields))})")
    hints = typing.get_type_hints(cls)
    values = {}
    for name, value in data.items():
        where = f"{path}.{name}" if path else name
        values[name] = _convert(hints[name], value, where)
        _check_bounds(fields[name], values[name], where)
    try:
        config = cls(**values)
    except TypeError as exc:
        raise ConfigError(path or cls.__name__, str(exc)) from None
    check = getattr(config, "validate", None)
    if check is not None:
        check()
    return config


def _convert(hint: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        return config_from_data(hint, value, where)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        others = [a for a in args if a is not type(None)]
        return _convert(others[0], value, where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(where, f"expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(where, f"expected {len(args)} values, got {len(value)}")
        return tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(where, f"expected a table, got {type(value).__name__}")
        return {str(k): _convert(args[1], v, f"{where}.{k}") for k, v in value.items()}
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(where, f"expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(where, f"expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(where, f"expected a finite number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(where, f"expected a string, got {value!r}")
        return value
    raise ConfigError(where, f"unsupported field type {hint!r}")  # a bug in a config class


def _check_bounds(field: dataclasses.Field, value: Any, where: str) -> None:
    low, high = field.metadata.get("min"), field.metadata.get("max")
    items = value if isinstance(value, tuple) else (value,)
    for item in items:
        if not isinstance(item, (int, float)) or isinstance(item, bool):
            continue
        if low is not None and item < low:
            raise ConfigError(where, f"must be >= {low}, got {item}")
        if high is not None and item > high:
            raise ConfigError(where, f"must be <= {high}, got {item}")


def config_to_data(config: Any) -> Any:
    """A config as plain data (lists for tuples), the inverse of `config_from_data`."""
    if dataclasses.is_dataclass(config):
        return {f.name: config_to_data(getattr(config, f.name)) for f in dataclasses.fields(config)}
    if isinstance(config, tuple):
        return [config_to_data(v) for v in config]
    if isinstance(config, dict):
        return {k: config_to_data(v) for k, v in config.items()}
    return config


def describe_config(cls: type, indent: str = "") -> str:
    """Every field of a config class with its default and docstring, one per line."""
    lines = []
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        lines.append(f"{indent}{f.name} = {config_to_data(default)!r}: {f.metadata.get('doc', '')}")
    return "\n".join(lines)
