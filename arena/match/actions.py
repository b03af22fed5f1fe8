"""Turning whatever a team returned into one int per unit, with a reason for everything refused.

A team's reply is either a sequence aligned with its ``observation["units"]`` or a mapping
``{unit_id: action}`` with at most one entry per unit.  Anything else is garbage: the team plays
its no-op this tick and the reply counts as a fault.  Sizes are checked before anything is read,
so a huge reply costs no more than a small one.  Bad single entries (a string, NaN, a huge integer, a unit the team
does not own) become that unit's no-op with an ``invalid_action`` event and are not faults.
"""

from __future__ import annotations

import math
import reprlib
import numbers
from typing import Any, Mapping, Sequence

import numpy as np

from arena.games.base import NOOP, Event

MAX_ACTION = 1 << 31


class MalformedReply(ValueError):
    """The reply as a whole cannot be read as actions (a fault of the team)."""


def _as_action(value: Any) -> int | None:
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, numbers.Integral):
        action = int(value)
    elif isinstance(value, numbers.Real) and math.isfinite(float(value)) and float(value).is_integer():
        action = int(float(value))
    else:
        return None
    return action if -MAX_ACTION < action < MAX_ACTION else None


def sanitize_actions(reply: Any, units: Sequence[int], team: int, events: list[Event]) -> list[int]:
    """One action per unit of `units` from a team's `reply`; raises `MalformedReply` on garbage."""
    actions = [NOOP] * len(units)
    if isinstance(reply, np.ndarray):
        if reply.shape != (len(units),):
            raise MalformedReply(f"expected a flat array of {len(units)} actions, got shape {reply.shape}")
        reply = reply.tolist()
    if isinstance(reply, Mapping):
        if len(reply) > len(units):
            raise MalformedReply(f"expected at most {len(units)} entries in a {{unit: action}} map, got {len(reply)}")
        position = {u: k for k, u in enumerate(units)}
        for key, value in reply.items():
            unit = _as_action(key) if not isinstance(key, str) else (
                int(key) if key.isascii() and key.isdigit() and len(key) < 10 else None)
            if unit is None or unit not in position:
                events.append({"type": "invalid_action", "team": team, "unit": None, "action": _short(value),
                               "reason": f"unit {_short(key)} is not one of this team's units"})
                continue
            _put(actions, position[unit], unit, value, team, events)
        return actions
    if isinstance(reply, (str, bytes)) or not isinstance(reply, Sequence):
        raise MalformedReply(f"expected a list of {len(units)} actions or a {{unit: action}} map, got {type(reply).__name__}")
    if len(reply) != len(units):
        raise MalformedReply(f"expected {len(units)} actions, got {len(reply)}")
    for k, value in enumerate(reply):
        _put(actions, k, units[k], value, team, events)
    return actions


def read_only_observation(observation: dict[str, Any]) -> dict[str, Any]:
    """Views of an observation's arrays that a team cannot write through into the state."""
    view = {}
    for key, value in observation.items():
        if isinstance(value, np.ndarray):
            value = value.view()
            value.flags.writeable = False
        view[key] = value
    return view


def _put(actions: list[int], k: int, unit: int, value: Any, team: int, events: list[Event]) -> None:
    action = _as_action(value)
    if action is None:
        events.append({"type": "invalid_action", "team": team, "unit": unit, "action": _short(value),
                       "reason": "action is not an integer"})
    else:
        actions[k] = action


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother, _REPR.maxlist, _REPR.maxdict = 2, 30, 30, 4, 4


def _short(value: Any) -> Any:
    """A JSON-safe, bounded rendering of a bad value for an event (safe on any input)."""
    if isinstance(value, (bool, type(None))):
        return value
    if isinstance(value, numbers.Integral):
        return int(value) if abs(int(value)) < MAX_ACTION else f"<integer of {int(value).bit_length()} bits>"
    try:
        return _REPR.repr(value)
    except (ValueError, RecursionError, TypeError):
        return f"<{type(value).__name__}>"
