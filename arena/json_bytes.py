"""Compact JSON bytes for the hot paths: frames, replay messages and live messages.

orjson encodes a frame many times faster than the standard library's `json` (bench/README.md,
"Replays"), and encoding was half of the replay writer's cost.  Its output
is deterministic and, for ASCII text, byte-identical to ``json.dumps(value, separators=(",", ":"))``;
other text is written as UTF-8 rather than ``\\u`` escapes.  NaN and infinities, which JSON has no
token for, are written as ``null``; numpy scalars and arrays are written as numbers and lists.
What orjson refuses but the standard library writes (integers beyond 64 bits, strings holding
lone surrogates: both can come from a client's message that an error quotes back) falls back to
the standard library.
"""

from __future__ import annotations

import json
from typing import Any

import orjson

_OPTIONS = orjson.OPT_SERIALIZE_NUMPY
_FALLBACK = json.JSONEncoder(separators=(",", ":"), check_circular=False).encode
_SORTED = _OPTIONS | orjson.OPT_SORT_KEYS
_SORTED_FALLBACK = json.JSONEncoder(separators=(",", ":"), sort_keys=True).encode


def json_bytes(value: Any) -> bytes:
    """`value` as compact JSON bytes (raises TypeError for what JSON cannot hold)."""
    try:
        return orjson.dumps(value, option=_OPTIONS)
    except orjson.JSONEncodeError:
        return _FALLBACK(value).encode()


def canonical_json(value: Any) -> str:
    """`value` as compact JSON text with every object's keys sorted: the same value always gives
    the same text (replay metadata, cache keys)."""
    try:
        return orjson.dumps(value, option=_SORTED).decode()
    except orjson.JSONEncodeError:
        return _SORTED_FALLBACK(value)
