"""Team spec strings: ``name``, ``name(key=value, ...)`` or ``name:argument``.

Values are integers, floats, ``true``/``false``, quoted strings (single or double quotes, with
backslash escapes) or bare words (``path=runs/rts.npz``).  ``cgrl:soccer_4v4`` is shorthand for
``cgrl(name=soccer_4v4)``: a shipped trained team.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from arena.games.base import ArenaError


class SpecError(ArenaError, ValueError):
    """A team spec string that cannot be parsed, or names an unknown team or argument."""


@dataclass(frozen=True)
class TeamSpec:
    """A parsed spec: the team's registered name and its keyword arguments."""

    name: str
    args: tuple[tuple[str, Any], ...] = ()

    @property
    def kwargs(self) -> dict[str, Any]:
        return dict(self.args)

    def __str__(self) -> str:
        if not self.args:
            return self.name
        return f"{self.name}({', '.join(f'{k}={_format(v)}' for k, v in self.args)})"


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_\-]*")


def parse_spec(text: str) -> TeamSpec:
    """Parse a spec string; `SpecError` says what is wrong and where."""
    original = text
    text = text.strip()
    match = _NAME.match(text)
    if not match:
        raise SpecError(f"bad team spec {original!r}: it must start with a team name")
    name = match.group(0)
    rest = text[match.end():].strip()
    if not rest:
        return TeamSpec(name)
    if rest.startswith(":"):
        argument = rest[1:].strip()
        if not argument:
            raise SpecError(f"bad team spec {original!r}: nothing after ':'")
        return TeamSpec(name, (("name", argument),))
    if not (rest.startswith("(") and rest.endswith(")")):
        raise SpecError(f"bad team spec {original!r}: expected name(key=value, ...)")
    args = []
    for part in _split_args(rest[1:-1], original):
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or not _NAME.fullmatch(key):
            raise SpecError(f"bad team spec {original!r}: argument {part.strip()!r} is not key=value")
        if key in dict(args):
            raise SpecError(f"bad team spec {original!r}: argument {key!r} given twice")
        args.append((key, _parse_value(value.strip(), original)))
    return TeamSpec(name, tuple(args))


def _split_args(body: str, original: str) -> list[str]:
    parts, current, quote, escaped = [], [], "", False
    for ch in body:
        if escaped:
            escaped = False
        elif quote and ch == "\\":
            escaped = True
        elif quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == ",":
            parts.append("".join(current))
            current = []
            continue
        current.append(ch)
    if quote:
        raise SpecError(f"bad team spec {original!r}: unterminated quote")
    parts.append("".join(current))
    return [p for p in parts if p.strip()] if any(p.strip() for p in parts) else []


def _parse_value(raw: str, original: str) -> Any:
    if len(raw) >= 2 and raw[0] == raw[-1] and raw[0] in "\"'":
        return re.sub(r"\\(.)", r"\1", raw[1:-1])
    if raw in ("true", "True"):
        return True
    if raw in ("false", "False"):
        return False
    if re.fullmatch(r"[+-]?\d{1,18}", raw):
        return int(raw)
    if re.fullmatch(r"[+-]?(\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?", raw):
        return float(raw)
    if not raw:
        raise SpecError(f"bad team spec {original!r}: empty value")
    return raw


def _format(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str) and not re.fullmatch(r"[A-Za-z0-9_./:\-]+", value):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return str(value)
