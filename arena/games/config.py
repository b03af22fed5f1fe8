"""Typed, validated game configs built from frozen dataclasses.

Each field is declared with `param(default, doc, ...)`, which stores its docstring and bounds in
the field's metadata, so `config_from_data` can reject unknown keys and impossible values with a
`ConfigError` naming the field, and `describe_config` can print the documentation.

Configs are immutable all the way down: a table is a `FrozenMap` and a list is a tuple, so a
config hashes and compares by value and can key a `functools.lru_cache`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Iterable, Iterator, Mapping
from typing import Any, TypeVar, cast

from arena.games.base import ConfigError

K = TypeVar("K")
V = TypeVar("V", covariant=True)
T = TypeVar("T")


class FrozenMap(Mapping[K, V]):
    """A read-only mapping that hashes and compares by value; iteration keeps insertion order."""

    __slots__ = ("_items", "_hash")

    def __init__(self, items: Mapping[K, V] | Iterable[tuple[K, V]] = ()) -> None:
        self._items: dict[K, V] = dict(items)
        self._hash: int | None = None

    def __getitem__(self, key: K) -> V:
        return self._items[key]

    def __iter__(self) -> Iterator[K]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        if self._hash is None:
            self._hash = hash(frozenset(self._items.items()))
        return self._hash

    def __eq__(self, other: object) -> bool:
        if isinstance(other, FrozenMap):
            return self._items == other._items
        return isinstance(other, Mapping) and self._items == dict(other.items())

    def __repr__(self) -> str:
        return f"FrozenMap({self._items!r})"

    def __reduce__(self) -> tuple[type[FrozenMap[K, V]], tuple[dict[K, V]]]:
        return (type(self), (self._items,))


def frozen(value: Any) -> Any:
    """`value` with every dict made a `FrozenMap` and every list a tuple, recursively.

    Config classes apply it to their fields (`freeze_fields`), so a config built by hand from dicts
    and lists hashes like one built by `config_from_data`."""
    if isinstance(value, FrozenMap):
        return value
    if isinstance(value, Mapping):
        return FrozenMap((k, frozen(v)) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return tuple(frozen(v) for v in value)
    return value


def freeze_fields(config: Any) -> None:
    """Make a frozen dataclass's fields canonical (call it in `__post_init__`): tables and lists
    `frozen`, a number in a float field a float (0.0 for -0.0), 0 or 1 in a bool field a bool.

    Configs that compare equal then give the same `config_to_data`, hence the same digest: a cache
    keyed by a config may hand one config's static facts to any config equal to it."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if isinstance(value, (Mapping, list, tuple)):
            value = frozen(value)
        elif f.type in ("float", float) and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = float(value) + 0.0
        elif f.type in ("bool", bool) and isinstance(value, (int, float)) and value in (0, 1):
            value = bool(value)
        else:
            continue
        object.__setattr__(config, f.name, value)


def param(default: Any, doc: str, *, min: float | None = None, max: float | None = None, **kwargs: Any) -> Any:
    """A config field with its documentation and inclusive numeric bounds."""
    metadata = {"doc": doc, "min": min, "max": max}
    if isinstance(default, (list, dict, set)) or dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=lambda: default, metadata=metadata, **kwargs)
    return dataclasses.field(default=default, metadata=metadata, **kwargs)


def config_from_data(cls: type[T], data: Any, path: str = "") -> T:
    """Build the dataclass `cls` from plain data, checking keys, types and bounds.

    A top-level build is cached by the data's value (configs are immutable: one object serves
    every match built from the same data)."""
    if path:
        return cast(T, _build(cls, data, path))
    try:
        key = _data_key(data)
    except (TypeError, RecursionError):  # not plain data (or circular): build it uncached, let _build judge it
        return cast(T, _build(cls, data, path))
    built: Any = _build_cached(cast(type, cls), key)  # a class is hashable; mypy cannot tell for type[T]
    return cast(T, built)


@functools.lru_cache(maxsize=1024)
def _build_cached(cls: type, key: tuple[Any, ...]) -> Any:
    return _build(cls, _data_from_key(key), "")


def _data_key(data: Any) -> tuple[Any, ...]:
    """A hashable key equal for equal plain data; it keeps each scalar's type, so `true` and `1` differ."""
    if isinstance(data, dict):
        if not all(isinstance(k, str) for k in data):
            raise TypeError("table keys must be strings")  # else 1 and True would name one key
        return (dict, tuple((k, _data_key(v)) for k, v in data.items()))
    if isinstance(data, (list, tuple)):
        return (list, tuple(_data_key(v) for v in data))
    if data is None or isinstance(data, (bool, int, float, str)):
        return (type(data), data)
    raise TypeError(f"not plain data: {type(data).__name__}")


def _data_from_key(key: tuple[Any, ...]) -> Any:
    kind, value = key
    if kind is dict:
        return {k: _data_from_key(v) for k, v in value}
    if kind is list:
        return [_data_from_key(v) for v in value]
    return value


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
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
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
    if origin is FrozenMap:
        if not isinstance(value, Mapping):
            raise ConfigError(where, f"expected a table, got {type(value).__name__}")
        return FrozenMap((str(k), _convert(args[1], v, f"{where}.{k}")) for k, v in value.items())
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
        return float(value) + 0.0  # -0.0 becomes 0.0: configs that compare equal also share one digest
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(where, f"expected a string, got {value!r}")
        return value
    if origin in (dict, list) or hint in (dict, list):  # a bug in a config class, as below
        raise ConfigError(where, f"field type {hint!r}: declare a table FrozenMap[str, ...] and a list tuple[...] (configs are immutable)")
    raise ConfigError(where, f"unsupported field type {hint!r}")  # a bug in a config class


def _check_bounds(field: dataclasses.Field[Any], value: Any, where: str) -> None:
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
    if isinstance(config, Mapping):
        return {k: config_to_data(v) for k, v in config.items()}
    return config


def describe_config(cls: type, indent: str = "") -> str:
    """Every field of a config class with its default and docstring, one per line."""
    lines = []
    for f in dataclasses.fields(cls):
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        lines.append(f"{indent}{f.name} = {config_to_data(default)!r}: {f.metadata.get('doc', '')}")
    return "\n".join(lines)
