"""The hot paths' JSON encoder (arena/json_bytes.py)."""

import json
import math

import numpy as np
import pytest

from arena.json_bytes import canonical_json, json_bytes


def test_it_gives_the_standard_librarys_compact_bytes_for_plain_data():
    value = {"tick": 3, "actions": [0, 7, -1], "events": [{"type": "shot", "unit": 2}], "state": {"x": [1.5, 2.0]},
             "hash": "ab", "outcome": None, "flag": True}
    assert json_bytes(value) == json.dumps(value, separators=(",", ":")).encode()


def test_numpy_values_nan_and_non_ascii_text():
    assert json.loads(json_bytes({"a": np.int64(3), "b": np.array([1, 2]), "c": np.float64(0.5)})) == {"a": 3, "b": [1, 2], "c": 0.5}
    assert json.loads(json_bytes([math.nan, math.inf, "Zoë"])) == [None, None, "Zoë"]


def test_what_orjson_refuses_falls_back_to_the_standard_library():
    # Both can come from a client's message quoted back in an error (found by tests/fault/test_ws_fuzz.py).
    assert json.loads(json_bytes({"big": 10**30, "text": "\udc80"})) == {"big": 10**30, "text": "\udc80"}
    with pytest.raises(TypeError):
        json_bytes({"a": {1, 2}})


def test_canonical_json_sorts_keys_at_every_level():
    value = {"b": {"z": 1, "a": [{"y": 2, "x": None}]}, "a": "Zoë", "n": np.int64(4)}
    assert canonical_json(value) == '{"a":"Zoë","b":{"a":[{"x":null,"y":2}],"z":1},"n":4}'
    # What orjson refuses (int keys, big ints) falls back to the standard library's sorted encoding.
    assert canonical_json({2: "int keys", 1: 10**30}) == '{"1":1000000000000000000000000000000,"2":"int keys"}'
