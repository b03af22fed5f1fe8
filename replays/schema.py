"""What a replay file holds: its topics, and the JSON schemas of every message in it.

A replay is one MCAP file (``*.mcap``; ``*.mcap.part`` while it is being written):

* metadata record ``"arena"``: the match header (see `arena.match.loop`), one entry per header
  field; string fields are stored as they are, every other value JSON-encoded (`to_metadata`);
* metadata record ``"arena.result"``: the result, encoded the same way (absent while the match
  runs, and in a salvaged file);
* metadata record ``"arena.salvaged"``: present only in a file rebuilt by `replays.salvage`;
* topic ``/arena/header`` (`arena.Header`): the header again, as the first message, at the first
  tick's time, so that a streaming consumer meets it before any frame;
* topic ``/arena/frames`` (`arena.Frame`): one message per tick after the first: the joint action
  applied at tick k-1, the events, the state data at tick k and its hash;
* topic ``/arena/result`` (`arena.Result`): the result, at the last tick's time;
* topic ``/arena/scene`` (`foxglove.SceneUpdate`) and ``/arena/log`` (`foxglove.Log`): the arena
  drawn for Foxglove (units, ball, map), and a tick's events as log messages (one per log level
  present, an event a line);
* topic ``/arena/win_prob`` (`arena.WinProb`): each team's win probability at every tick (the
  header's initial one and every frame's ``win_prob``), for Foxglove's Plot panel
  (``/arena/win_prob.team0``); no messages in a match without a model.

Every message is JSON (message encoding ``json``, schema encoding ``jsonschema``).  Message
times derive from the tick alone: ``log_time = publish_time = tick * ns_per_tick`` with
``ns_per_tick = round(1e9 / ticks_per_second)`` and 10 ticks per second when the header's
`ticks_per_second` is null (a headless match); the message `sequence` is the tick.
"""

from __future__ import annotations

import json
from typing import Any

from arena.json_bytes import canonical_json

REPLAY_FORMAT = "arena-replay/3"
"""The MCAP profile string of the replays this version writes.  Version 2 (2026-12-13) hashes a
state's int64 arrays as they lie in memory, where version 1 converted them to int32 first.
Version 3 (2026-12-17) adds team 0's win probability to the frames (``win_prob``) and the header's
``initial``, and the ``/arena/win_prob`` topic; its states and hashes are version 2's."""
READABLE_FORMATS = ("arena-replay/1", "arena-replay/2", REPLAY_FORMAT)
"""Profiles the reader opens."""
VERIFIABLE_FORMATS = ("arena-replay/2", REPLAY_FORMAT)
"""Profiles whose state hashes this version computes: the files `replays.verify` can check."""

TOPIC_HEADER = "/arena/header"
TOPIC_FRAMES = "/arena/frames"
TOPIC_RESULT = "/arena/result"
TOPIC_SCENE = "/arena/scene"
TOPIC_LOG = "/arena/log"
TOPIC_WIN_PROB = "/arena/win_prob"

METADATA_HEADER = "arena"
METADATA_RESULT = "arena.result"
METADATA_SALVAGED = "arena.salvaged"

DEFAULT_TICKS_PER_SECOND = 10.0
"""The game-time tick rate assumed for a headless match (header `ticks_per_second` null)."""


def ns_per_tick(ticks_per_second: float | None) -> int:
    """Nanoseconds of message time per tick."""
    rate = float(ticks_per_second) if ticks_per_second else DEFAULT_TICKS_PER_SECOND
    if not rate > 0:
        rate = DEFAULT_TICKS_PER_SECOND
    return max(1, int(round(1e9 / rate)))


def ticks_per_game_second(ticks_per_second: float | None) -> int:
    """Ticks in one second of game time (at least 1)."""
    rate = float(ticks_per_second) if ticks_per_second else DEFAULT_TICKS_PER_SECOND
    return max(1, int(round(rate))) if rate > 0 else int(DEFAULT_TICKS_PER_SECOND)


# -- the arena's own messages ------------------------------------------------------------------

HEADER_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "arena.Header",
    "description": "Everything a match is a function of: replaying needs only this and the frames' actions.",
    "type": "object",
    "properties": {
        "format": {"type": "string", "description": "frame format, e.g. arena-frames/1"},
        "game": {"type": "string", "description": "game family (rts, soccer)"},
        "rules": {"type": "string", "description": "exact rules version, e.g. rts_v1"},
        "scenario": {"type": "string"},
        "config": {"type": "object", "description": "the full game config as plain data"},
        "teams": {"type": "array", "items": {"type": "string"}, "minItems": 2, "maxItems": 2},
        "seed": {"type": "integer"},
        "software": {"type": "string"},
        "start_time": {"type": "string", "description": "wall-clock start, ISO 8601"},
        "ticks_per_second": {"type": ["number", "null"]},
        "unit_teams": {"type": "array", "items": {"type": "integer"}},
        "num_actions": {"type": "integer"},
        "action_names": {"type": "array", "items": {"type": "string"}},
        "initial": {
            "type": "object",
            "properties": {"state": {"type": "object"}, "hash": {"type": "string"},
                           "tick": {"type": "integer", "minimum": 0, "description": "the initial state's tick"},
                           "win_prob": {"type": "number", "minimum": 0, "maximum": 1,
                                        "description": "team 0's win probability at the first tick (absent "
                                                       "without a model)"}},
            "required": ["state", "hash"],
        },
        "forked_from": {
            "type": ["object", "null"],
            "properties": {"replay": {"type": "string"}, "tick": {"type": "integer"}},
        },
    },
    "required": ["format", "game", "rules", "scenario", "config", "teams", "seed", "software", "start_time",
                 "ticks_per_second", "initial"],
}

FRAME_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "arena.Frame",
    "description": "One tick: the joint action applied at tick-1, its events, the state at tick and its hash.",
    "type": "object",
    "properties": {
        "tick": {"type": "integer", "minimum": 0},
        "actions": {"type": "array", "items": {"type": "integer"}, "description": "one action per unit, unit-id order"},
        "events": {
            "type": "array",
            "items": {"type": "object", "properties": {"type": {"type": "string"}}, "required": ["type"]},
        },
        "state": {"type": "object", "description": "the game's state data (state_to_data) at this tick"},
        "hash": {"type": "string", "description": "the game's canonical state hash at this tick"},
        "decision_ms": {"type": "array", "items": {"type": "number"},
                        "description": "per team; only in files written with timings=True"},
        "win_prob": {"type": "number", "minimum": 0, "maximum": 1,
                     "description": "team 0's win probability at this tick (a draw counts half), from the "
                                    "shipped model of the scenario; absent without one and before arena-replay/3"},
    },
    "required": ["tick", "actions", "events", "state", "hash"],
}

RESULT_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "arena.Result",
    "description": "How the match ended (wall-clock timings are left out unless written with timings=True).",
    "type": "object",
    "properties": {
        "game": {"type": "string"},
        "rules": {"type": "string"},
        "scenario": {"type": "string"},
        "teams": {"type": "array", "items": {"type": "string"}},
        "seed": {"type": "integer"},
        "winner": {"type": ["integer", "null"]},
        "score": {"type": "array", "items": {"type": "integer"}},
        "ticks": {"type": "integer"},
        "end_reason": {"type": "string"},
        "forfeit": {"type": ["object", "null"]},
        "stats": {"type": "object"},
        "summary": {"type": "object", "description": "per-unit and per-team statistics and the win "
                                                     "probability's turning points (arena.match.summary)"},
        "final_hash": {"type": "string"},
    },
    "required": ["winner", "score", "ticks", "end_reason"],
}

STRING_FIELDS = {
    METADATA_HEADER: frozenset(k for k, v in HEADER_SCHEMA["properties"].items() if v.get("type") == "string"),
    METADATA_RESULT: frozenset(k for k, v in RESULT_SCHEMA["properties"].items() if v.get("type") == "string"),
}
"""Fields stored unencoded in a metadata record (every other value is JSON)."""


def to_metadata(data: dict[str, Any], record: str) -> dict[str, str]:
    """A dict as MCAP metadata (string values): string fields as they are, the rest as canonical JSON."""
    strings = STRING_FIELDS.get(record, frozenset())
    out: dict[str, str] = {}
    for key, value in data.items():
        if key in strings and isinstance(value, str):
            out[key] = value
        else:
            out[key] = canonical_json(value)
    return out


def from_metadata(data: dict[str, str], record: str) -> dict[str, Any]:
    """The inverse of `to_metadata` (raises ValueError on a value that is not valid JSON)."""
    strings = STRING_FIELDS.get(record, frozenset())
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key in strings:
            # A string field holds the raw string; a null one was stored as JSON "null".
            out[key] = None if value == "null" else value
        else:
            out[key] = json.loads(value)
    return out


# -- Foxglove's schemas (foxglove.SceneUpdate, foxglove.Log), written from the documented fields -

def _number(description: str = "") -> dict[str, Any]:
    return {"type": "number", "description": description} if description else {"type": "number"}


def _time(title: str, description: str) -> dict[str, Any]:
    sec: dict[str, Any] = {"type": "integer", "minimum": 0} if title == "time" else {"type": "integer"}
    return {
        "type": "object",
        "title": title,
        "properties": {"sec": sec, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
        "description": description,
    }


def _vector3(description: str) -> dict[str, Any]:
    return {
        "title": "foxglove.Vector3",
        "description": description,
        "type": "object",
        "properties": {"x": _number("x coordinate length"), "y": _number("y coordinate length"),
                       "z": _number("z coordinate length")},
        "required": ["x", "y", "z"],
    }


def _point3() -> dict[str, Any]:
    return {
        "title": "foxglove.Point3",
        "description": "A point representing a position in 3D space",
        "type": "object",
        "properties": {"x": _number("x coordinate position"), "y": _number("y coordinate position"),
                       "z": _number("z coordinate position")},
        "required": ["x", "y", "z"],
    }


def _pose(description: str) -> dict[str, Any]:
    return {
        "title": "foxglove.Pose",
        "description": description,
        "type": "object",
        "properties": {
            "position": _vector3("Point denoting position in 3D space"),
            "orientation": {
                "title": "foxglove.Quaternion",
                "description": "Quaternion denoting orientation in 3D space",
                "type": "object",
                "properties": {"x": _number("x value"), "y": _number("y value"), "z": _number("z value"),
                               "w": _number("w value")},
                "required": ["x", "y", "z", "w"],
            },
        },
        "required": ["position", "orientation"],
    }


def _color(description: str) -> dict[str, Any]:
    return {
        "title": "foxglove.Color",
        "description": description,
        "type": "object",
        "properties": {"r": _number("Red value between 0 and 1"), "g": _number("Green value between 0 and 1"),
                       "b": _number("Blue value between 0 and 1"), "a": _number("Alpha value between 0 and 1")},
        "required": ["r", "g", "b", "a"],
    }


def _primitive(title: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": {"title": title, "description": description, "type": "object",
                                       "properties": properties, "required": list(properties)}}


def _indices() -> dict[str, Any]:
    return {"type": "array", "items": {"type": "integer", "minimum": 0},
            "description": "Indices into the `points` and `colors` attribute arrays"}


def _scene_entity() -> dict[str, Any]:
    def sized(what: str) -> dict[str, Any]:
        return {"pose": _pose(f"Position of the center of the {what} and orientation of the {what}"),
                "size": _vector3(f"Size of the {what} along each axis"), "color": _color(f"Color of the {what}")}

    lines = {
        "type": {"title": "foxglove.LineType", "description": "Drawing primitive to use for lines",
                 "oneOf": [{"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1},
                           {"title": "LINE_LIST", "const": 2}]},
        "pose": _pose("Origin of lines relative to reference frame"),
        "thickness": _number("Line thickness"),
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": _point3()},
        "color": _color("Solid color to use for the whole line"),
        "colors": {"type": "array", "items": _color("A color in RGBA format")},
        "indices": _indices(),
    }
    triangles = {
        "pose": _pose("Origin of triangles relative to reference frame"),
        "points": {"type": "array", "items": _point3()},
        "color": _color("Solid color to use for the whole shape"),
        "colors": {"type": "array", "items": _color("A color in RGBA format")},
        "indices": _indices(),
    }
    properties = {
        "timestamp": _time("time", "Timestamp of the entity"),
        "frame_id": {"type": "string", "description": "Frame of reference"},
        "id": {"type": "string", "description": "Identifier for the entity. A entity will replace any prior entity "
                                                 "on the same topic with the same `id`."},
        "lifetime": _time("duration", "Length of time (relative to `timestamp`) after which the entity should be "
                                      "automatically removed. Zero value indicates the entity should remain visible "
                                      "until it is replaced or deleted."),
        "frame_locked": {"type": "boolean"},
        "metadata": {"type": "array", "items": {
            "title": "foxglove.KeyValuePair", "type": "object",
            "properties": {"key": {"type": "string"}, "value": {"type": "string"}}, "required": ["key", "value"]}},
        "arrows": _primitive("foxglove.ArrowPrimitive", "A primitive representing an arrow", {
            "pose": _pose("Position of the arrow's tail and orientation of the arrow"),
            "shaft_length": _number(), "shaft_diameter": _number(), "head_length": _number(),
            "head_diameter": _number(), "color": _color("Color of the arrow")}),
        "cubes": _primitive("foxglove.CubePrimitive", "A primitive representing a cube or rectangular prism",
                            sized("cube")),
        "spheres": _primitive("foxglove.SpherePrimitive", "A primitive representing a sphere or ellipsoid",
                              sized("sphere")),
        "cylinders": _primitive("foxglove.CylinderPrimitive", "A primitive representing a cylinder", {
            **sized("cylinder"), "bottom_scale": _number(), "top_scale": _number()}),
        "lines": {"type": "array", "items": {"title": "foxglove.LinePrimitive", "type": "object",
                                             "properties": lines}},
        "triangles": {"type": "array", "items": {"title": "foxglove.TriangleListPrimitive", "type": "object",
                                                 "properties": triangles}},
        "texts": _primitive("foxglove.TextPrimitive", "A primitive representing a text label", {
            "pose": _pose("Position of the center of the text box and orientation of the text"),
            "billboard": {"type": "boolean"}, "font_size": _number(), "scale_invariant": {"type": "boolean"},
            "color": _color("Color of the text"), "text": {"type": "string"}}),
        "models": {"type": "array", "items": {"title": "foxglove.ModelPrimitive", "type": "object", "properties": {
            "pose": _pose("Origin of model relative to reference frame"),
            "scale": _vector3("Scale factor to apply to the model along each axis"),
            "color": _color("Solid color to use for the whole model"),
            "override_color": {"type": "boolean"}, "url": {"type": "string"}, "media_type": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"}}}},
    }
    return {
        "title": "foxglove.SceneEntity",
        "description": "A visual element in a 3D scene. An entity may be composed of multiple primitives which all "
                       "share the same frame of reference.",
        "type": "object",
        "properties": properties,
    }


SCENE_UPDATE_SCHEMA: dict[str, Any] = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {
            "title": "foxglove.SceneEntityDeletion",
            "description": "Command to remove previously published entities",
            "type": "object",
            "properties": {
                "timestamp": _time("time", "Timestamp of the deletion. Only matching entities earlier than this "
                                           "timestamp will be deleted."),
                "type": {"title": "foxglove.SceneEntityDeletionType", "oneOf": [
                    {"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]},
                "id": {"type": "string"},
            },
            "required": ["timestamp", "type", "id"],
        }, "description": "Scene entities to delete"},
        "entities": {"type": "array", "items": _scene_entity(), "description": "Scene entities to add or replace"},
    },
    "required": ["deletions", "entities"],
}

LOG_SCHEMA: dict[str, Any] = {
    "title": "foxglove.Log",
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": _time("time", "Timestamp of log message"),
        "level": {"title": "foxglove.LogLevel", "description": "Log level", "oneOf": [
            {"title": "UNKNOWN", "const": 0}, {"title": "DEBUG", "const": 1}, {"title": "INFO", "const": 2},
            {"title": "WARNING", "const": 3}, {"title": "ERROR", "const": 4}, {"title": "FATAL", "const": 5}]},
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}

LOG_INFO, LOG_WARNING, LOG_ERROR = 2, 3, 4

WIN_PROB_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "arena.WinProb",
    "description": "Each team's win probability at a tick (a draw counts half), at the tick's message time: "
                   "plot team0 in Foxglove.",
    "type": "object",
    "properties": {
        "tick": {"type": "integer", "minimum": 0},
        "team0": {"type": "number", "minimum": 0, "maximum": 1, "description": "team 0's win probability"},
        "team1": {"type": "number", "minimum": 0, "maximum": 1, "description": "team 1's: 1 - team0"},
    },
    "required": ["tick", "team0", "team1"],
}

CHANNELS: tuple[tuple[str, dict[str, Any]], ...] = (
    (TOPIC_HEADER, HEADER_SCHEMA),
    (TOPIC_FRAMES, FRAME_SCHEMA),
    (TOPIC_RESULT, RESULT_SCHEMA),
    (TOPIC_SCENE, SCENE_UPDATE_SCHEMA),
    (TOPIC_LOG, LOG_SCHEMA),
    (TOPIC_WIN_PROB, WIN_PROB_SCHEMA),
)
"""Every channel of a replay, in registration order (channel ids 1..6), with its schema."""

SCHEMAS_BY_TOPIC = dict(CHANNELS)


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """A schema as the bytes stored in the file (canonical JSON)."""
    return json.dumps(schema, sort_keys=True, separators=(",", ":")).encode()
