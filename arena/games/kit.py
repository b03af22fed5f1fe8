"""Game kits: what the layers above the rules need to know about a game, so they never branch on its name.

A kit lives next to its game's rules (``arena/games/<game>/kit.py``) and is registered with the
game (`arena.games.register(game, kit)`); `get_kit(name)` finds it through the game registry.  A
game registered without a kit gets `GameKit`, whose defaults are game-neutral.  A kit holds:

- the command language of human orders: `controls` names its style and `validate_command`
  checks one command;
- how the clients draw it (`view`: one of the drawings both clients have);
- the unit model the clients draw (`units`), built from a match header;
- the events worth jumping to in a replay (`jump_events`);
- the event descriptions (`event_rules`): data, not code, so that the server can send them to
  the browser and both clients render the same words with one small interpreter each
  (`describe_events` here, ``describeEvents`` in web_viewer/static/events.js);
- the score line (`score`, `score_label`);
- the spectator scene's fixed parts (`scene_ground`, `scene_fixtures`) for replays/foxglove.py;
- the generic drawing (`scene`): game-neutral shapes that both clients draw for a game they have
  no drawing of its own for (``view = "scene"``; "Scenes" below);
- the default tick rate of a match played by a person (`ticks_per_second`);
- its batched rules (`batch_engine`) and targeted actions (`targeted_hold`), when it has them.

A kit does no I/O and imports nothing beyond the rules.  `client_model` is the part the server
sends to clients, next to the header.

Event rules: a mapping from an event ``type`` to a rule, a dict with
- ``"variants"``: a list of ``{"when": {field: value, ...}, "has": [field, ...], "text": str | None}``;
  the first whose ``when`` fields equal the event's and whose ``has`` fields are present and not
  empty gives the text (None hides the event);
- optionally ``"collect"``: ``{"as": name, "type": t, "key": k, "value": v}`` gathers, before
  matching, the distinct ``v`` fields of the same tick's ``t`` events whose ``k`` field equals
  this event's ``unit`` (the RTS folds its shots into the deaths they cause this way);
- optionally ``"tally": true``: the events are counted per team, and one line per team follows the
  tick's other lines, with the fields ``count``, ``s`` ("s" when more than one) and ``team``.

In a text, ``{field}`` is the field's value (empty when absent, ``{field|x}`` gives ``x``),
``{@field}`` a unit (or a list of units) named and coloured by team, ``{#field}`` a team's name
coloured by it, and ``{!game_over}`` the game-over sentence.  An event type with no rule reads as
its type with spaces.

Scenes: `Scene.to_data` is a grid of ``width`` x ``height`` cells (y down) on a ``ground`` colour,
with fixed ``rects`` (each ``{x, y, w, h}`` in cells from the top-left corner, a ``color`` and an
optional ``label``) and the units: each tick's state data holds one value per unit in the lists it
names, ``units.x`` and ``units.y`` (the cell), and optionally ``units.alive`` (a false one is drawn
as out) and ``units.marker`` (a unit id, or a list of them, ringed in white: a ball's holder).  Each
unit is a disc in its team's colour with its `UnitModel.index` + 1 on it.  The drawings are
web_viewer/static/draw_scene.js and the pygame client's `draw_scene`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from arena.games.batch import BatchGame

TEAM_NAMES = ("blue", "red")
DEFAULT_TICKS_PER_SECOND = 10.0


@dataclass(frozen=True)
class UnitModel:
    """One unit as the clients draw it: fixed for the whole match."""

    id: int
    team: int
    kind: str = "player"
    index: int = 0
    """Its number within its team (or squad), for labels and hot keys."""
    max_hp: int | None = None
    range: float | None = None
    damage: int | None = None
    reload: int | None = None
    is_super: bool = False


@dataclass(frozen=True)
class Fixture:
    """A fixed box of the spectator scene in cells: centre (x, y) with y down as on the map, z up."""

    x: float
    y: float
    z: float
    size_x: float
    size_y: float
    size_z: float
    rgba: tuple[float, float, float, float]


def css_color(rgba: Sequence[float]) -> str:
    """An rgb or rgba colour of 0..1 floats as CSS (``rgba(51,115,242,0.60)``), which both clients parse."""
    r, g, b = (round(255 * max(0.0, min(1.0, float(c)))) for c in rgba[:3])
    alpha = float(rgba[3]) if len(rgba) > 3 else 1.0
    return f"rgba({r},{g},{b},{alpha:.2f})"


@dataclass(frozen=True)
class Scene:
    """The generic drawing of a match: a grid, fixed boxes (the kit's `Fixture`s, seen from above),
    and the units, read from each tick's state data by the field names given."""

    width: int
    height: int
    ground: tuple[float, float, float]
    fixtures: tuple[Fixture, ...] = ()
    labels: tuple[str, ...] = ()
    """A label for each fixture ("" for none), drawn at its centre."""
    x_field: str = "x"
    y_field: str = "y"
    alive_field: str | None = None
    marker_field: str | None = None

    def to_data(self) -> dict[str, Any]:
        """The scene as JSON-ready data (the grammar: "Scenes" above)."""
        rects = []
        for i, f in enumerate(self.fixtures):
            rect: dict[str, Any] = {"x": f.x - f.size_x / 2, "y": f.y - f.size_y / 2, "w": f.size_x, "h": f.size_y,
                                    "color": css_color(f.rgba)}
            if i < len(self.labels) and self.labels[i]:
                rect["label"] = self.labels[i]
            rects.append(rect)
        units: dict[str, str] = {"x": self.x_field, "y": self.y_field}
        if self.alive_field:
            units["alive"] = self.alive_field
        if self.marker_field:
            units["marker"] = self.marker_field
        return {"width": self.width, "height": self.height, "ground": css_color(self.ground), "rects": rects,
                "units": units}


Part = tuple[str, "int | None"]
"""A piece of a feed line: text, and the team whose colour it takes (None: plain)."""


@dataclass
class FeedLine:
    """One line of the event feed: text parts, each coloured by a team (or None)."""

    tick: int
    kind: str
    team: int | None
    parts: list[Part]

    @property
    def text(self) -> str:
        return "".join(p for p, _ in self.parts)


COMMON_EVENT_RULES: dict[str, Any] = {
    "team_fault": {"variants": [{"has": ["faults"], "text": "{#team} fault #{faults}: {reason}"},
                                {"text": "{#team} fault: {reason}"}]},
    "team_disabled": {"variants": [{"text": "{#team} disabled: {reason}"}]},
    "forfeit": {"variants": [{"text": "{#team} forfeits: {reason}"}]},
    "game_over": {"variants": [{"text": "{!game_over}"}]},
    "shot": {"variants": [{"text": None}]},
}
"""Rules every game shares (the match loop's events); a kit's own rules take precedence."""


class GameKit:
    """A game's kit.  This base is the game-neutral kit: a game overrides what it knows better."""

    controls: str | None = None
    """The style of human commands: "orders" (give selected units orders, as an RTS does),
    "avatar" (steer one player, as a sports game does), or None (no human seats)."""
    view: str | None = None
    """How the clients draw the game: "squads" (units on a map under a camera that follows them),
    "pitch" (a fixed field with goals and a ball), "scene" (the generic drawing of `scene`); None
    when they have no drawing for it."""
    ticks_per_second: float = DEFAULT_TICKS_PER_SECOND
    """The rate of a match a person plays, unless they choose one."""
    score_label: str = ""
    """A word after the score in match lists ("alive" when the score counts living units)."""
    team_notes: tuple[str, str] = ("", "")
    """A few words under each team's score ("attacks →")."""
    unit_name_template: str = "{kind} {id} ({team})"
    """A unit in words; ``{kind}``, ``{id}``, ``{index}`` and ``{team}`` (the team's name)."""
    scene_ground: tuple[float, float, float] = (0.22, 0.22, 0.24)
    """The spectator scene's ground colour (rgb, 0..1)."""
    event_rules: ClassVar[Mapping[str, Any]] = {}
    """The words for each event type (the grammar: "Event rules" above), over `COMMON_EVENT_RULES`."""
    jump_events: tuple[str, ...] = ()
    targeted_hold: int | None = None
    """The rules' encoded "hold and fire at unit k" action, less k, for adapters that let agents
    name a target (`arena.pettingzoo`'s targeted holds); None when the rules have no such action."""
    """The event types a replay's "previous / next event" buttons jump between (kills, goals)."""

    def validate_command(self, command: Any) -> str | None:
        """Why a person's command is malformed, or None when it is well formed."""
        return "no human controls for this game"

    def units(self, header: Mapping[str, Any]) -> list[UnitModel]:
        """The units of a match, from its header (``unit_teams`` and ``config``)."""
        return [UnitModel(i, int(t), index=i) for i, t in enumerate(header.get("unit_teams") or [])]

    def score(self, state: Mapping[str, Any], unit_teams: Sequence[int]) -> list[int]:
        """The two teams' score in a tick's state data: its ``score``, else the living units."""
        score = state.get("score")
        if isinstance(score, (list, tuple)) and len(score) == 2:
            return [int(score[0]), int(score[1])]
        hp = state.get("hp")
        if isinstance(hp, (list, tuple)):
            return [sum(1 for h, t in zip(hp, unit_teams) if h > 0 and t == side) for side in (0, 1)]
        return [0, 0]

    def scene_fixtures(self, config: Any, width: int, height: int) -> list[Fixture]:
        """The spectator scene's fixed boxes besides the ground (goals, walls)."""
        return []

    def scene(self, header: Mapping[str, Any]) -> Scene | None:
        """The generic drawing of a match, from its header; None when the kit gives none."""
        return None

    def batch_engine(self) -> type[BatchGame[Any, Any]] | None:
        """The class of the game's batched rules (`arena.games.batch.BatchGame`), or None."""
        return None

    def rules(self) -> dict[str, Any]:
        """The event rules, the common ones under the kit's own."""
        return {**COMMON_EVENT_RULES, **self.event_rules}

    def client_model(self, header: Mapping[str, Any]) -> dict[str, Any]:
        """What a client needs besides the header to draw a match and describe its events (JSON)."""
        return {
            "controls": self.controls,
            "view": self.view,
            "team_notes": list(self.team_notes),
            "ticks_per_second": self.ticks_per_second,
            "score_label": self.score_label,
            "unit_name": self.unit_name_template,
            "units": [{k: v for k, v in asdict(u).items() if v is not None} for u in self.units(header)],
            "events": self.rules(),
            "jumps": list(self.jump_events),
            "scene": None if (scene := self.scene(header)) is None else scene.to_data(),
        }


_FIELD = re.compile(r"\{([@#!]?)([a-z_]+)(?:\|([^}]*))?\}")


def unit_name(model: Mapping[str, Any], uid: Any) -> str:
    """A unit in words, by the client model's template ("marine 4 (blue)"; "unit 99" when unknown)."""
    units = model["units"]
    if not (isinstance(uid, int) and 0 <= uid < len(units)):
        return f"unit {'?' if uid is None else uid}"
    unit = units[uid]
    return str(model["unit_name"]).format(kind=str(unit.get("kind", "unit")).replace("_", " "), id=uid,
                                     index=unit.get("index", uid), team=team_word(unit["team"]))


def team_word(team: Any) -> str:
    return TEAM_NAMES[team] if team in (0, 1) else f"team {team}"


def winner_text(winner: Any) -> str:
    if winner in (0, 1):
        return f"{TEAM_NAMES[winner]} wins"
    return "draw" if winner is None else ""


def score_text(score: Any) -> str:
    return f"{score[0]} – {score[1]}" if isinstance(score, (list, tuple)) and len(score) == 2 else ""


def game_over_text(event: Mapping[str, Any]) -> str:
    """``game over: blue wins 3 – 1 (time limit)``."""
    parts = ["game over:", winner_text(event.get("winner")), score_text(event.get("score"))]
    if event.get("reason"):
        parts.append(f"({str(event['reason']).replace('_', ' ')})")
    return " ".join(p for p in parts if p)


def _unit_part(model: Mapping[str, Any], uid: Any) -> Part:
    units = model["units"]
    known = isinstance(uid, int) and 0 <= uid < len(units)
    return unit_name(model, uid), units[uid]["team"] if known else None


def _units_part(model: Mapping[str, Any], ids: Sequence[Any]) -> Part:
    """Several units as one part: "marines 3, 5 and 6 (blue)" when they share a team and kind."""
    if len(ids) == 1:
        return _unit_part(model, ids[0])
    units = model["units"]
    known = [units[i] for i in ids if isinstance(i, int) and 0 <= i < len(units)]
    if len(known) != len(ids) or any(u["team"] != known[0]["team"] or u.get("kind") != known[0].get("kind") for u in known):
        return " and ".join(unit_name(model, i) for i in ids), None
    listed = ", ".join(str(i) for i in ids[:-1]) + f" and {ids[-1]}"
    kind = str(known[0].get("kind", "unit")).replace("_", " ")
    return f"{kind}s {listed} ({team_word(known[0]['team'])})", known[0]["team"]


def _present(value: Any) -> bool:
    return value is not None and value != [] and value != ""


def _render(model: Mapping[str, Any], text: str, event: Mapping[str, Any]) -> list[Part]:
    parts: list[Part] = []
    at = 0
    for match in _FIELD.finditer(text):
        if match.start() > at:
            parts.append((text[at:match.start()], None))
        sigil, name, default = match.groups()
        value = event.get(name)
        if sigil == "@":
            parts.append(_units_part(model, value) if isinstance(value, list) else _unit_part(model, value))
        elif sigil == "#":
            parts.append((team_word(value), value if value in (0, 1) else None))
        elif sigil == "!":
            parts.append((game_over_text(event), None))
        else:
            parts.append((str(value) if _present(value) else (default or ""), None))
        at = match.end()
    if at < len(text):
        parts.append((text[at:], None))
    return parts


def _choose(rule: Mapping[str, Any], event: Mapping[str, Any]) -> str | None:
    for variant in rule.get("variants", ()):
        if all(event.get(k) == v for k, v in variant.get("when", {}).items()) and all(
                _present(event.get(k)) for k in variant.get("has", ())):
            text = variant.get("text")
            return None if text is None else str(text)
    return None


def describe_events(model: Mapping[str, Any], tick: int, events: Sequence[Mapping[str, Any]]) -> list[FeedLine]:
    """One tick's events as feed lines, in event order, by the client model's event rules.

    `events` may mix in events of earlier ticks (each keeps its ``tick``)."""
    rules: Mapping[str, Any] = model["events"]
    units = model["units"]
    lines: list[FeedLine] = []
    tallies: dict[str, list[int]] = {}
    for event in events:
        kind = str(event.get("type", ""))
        rule = rules.get(kind)
        at = int(event.get("tick", tick))
        if rule is None:
            if kind:
                lines.append(FeedLine(at, kind, event.get("team"), [(kind.replace("_", " "), None)]))
            continue
        if rule.get("tally"):
            team = event.get("team")
            unit = event.get("unit")
            if team is None and isinstance(unit, int) and 0 <= unit < len(units):
                team = units[unit]["team"]
            if team in (0, 1):
                tallies.setdefault(kind, [0, 0])[team] += 1
            continue
        collect = rule.get("collect")
        if collect:
            gathered: list[Any] = []
            for other in events:
                if (other.get("type") == collect["type"] and other.get(collect["key"]) == event.get("unit")
                        and int(other.get("tick", tick)) == at and other.get(collect["value"]) not in gathered):
                    gathered.append(other.get(collect["value"]))
            event = {**event, collect["as"]: gathered}
        text = _choose(rule, event)
        if text is not None:
            lines.append(FeedLine(at, kind, event.get("team"), _render(model, text, event)))
    for kind, counts in tallies.items():
        for team, count in enumerate(counts):
            if count:
                fields = {"type": kind, "team": team, "count": count, "s": "s" if count > 1 else ""}
                text = _choose(rules[kind], fields)
                if text is not None:
                    lines.append(FeedLine(tick, kind, team, _render(model, text, fields)))
    return lines


def is_int32(value: Any) -> bool:
    """An int (not a bool) that fits a signed 32-bit field: what commands may carry as ids and cells."""
    return isinstance(value, int) and not isinstance(value, bool) and -(1 << 31) < value < 1 << 31


def get_kit(name: str) -> GameKit:
    """The kit of a game by family name or rules id; `ConfigError` if the game is unknown."""
    from arena.games import get_game, kit_of

    return kit_of(get_game(name))
