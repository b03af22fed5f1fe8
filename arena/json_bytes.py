"""Compact JSON bytes for the hot paths: frames, replay messages and live messages.

orjson encodes a frame about 20 times faster than the standard library's `json` (0.6 against
12-15 us for an RTS 10 v 10 frame here), which was half of the replay writer's cost.  Its output
is deterministic and, for ASCII text, byte-identical to ``json.dumps(value, separators=(",", ":"))``;
other text is written as UTF-8 rather than ``\\u`` escapes.  NaN and infinities, which JSON has no
token for, are written as ``null``; numpy scalars and arrays are written as numbers and lists.
"""

from __future__ import annotations

from typing import Any

import orjson

_OPTIONS = orjson.OPT_SERIALIZE_NUMPY


def json_bytes(value: Any) -> bytes:
    """`value` as compact JSON bytes (raises TypeError for what JSON cannot hold)."""
    return orjson.dumps(value, option=_OPTIONS)
