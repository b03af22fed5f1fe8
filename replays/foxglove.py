"""Frames drawn for Foxglove: `foxglove.SceneUpdate` (the arena) and `foxglove.Log` (the events).

The builders write JSON text directly from templates: the writer calls them on the match thread,
so they avoid building nested dicts per unit.  The scene is generic over games whose state data
has per-unit ``x`` and ``y`` lists (both built-in games): the map is a flat box, each team's units
are cubes in the team's colour (an ``hp`` list, if present, sets each cube's height, and a dead
unit's cube is flattened below the ground), a ``ball_holder`` draws a white ball above its holder,
soccer gets its goal mouths, and a label shows the tick and the score or the units alive.
Cell (x, y) is drawn at (x + 0.5, height - y - 0.5) so that north is up in Foxglove's top view.

Every entity has a zero lifetime and the same id in each update, so each update replaces the last
one; every update repeats the map, so a seek in Foxglove draws a complete scene.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from json.encoder import encode_basestring_ascii as _json_string
from typing import Any

from arena.games import kit_of
from arena.games.base import Game
from replays.schema import LOG_ERROR, LOG_INFO, LOG_WARNING

FRAME_ID = "arena"
TEAM_COLORS = ((0.20, 0.45, 0.95), (0.90, 0.25, 0.20))
_KINDS = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")
_IDENTITY = '"orientation":{"x":0,"y":0,"z":0,"w":1}'

EVENT_LEVELS = {
    "invalid_action": LOG_WARNING,
    "team_fault": LOG_WARNING,
    "team_disabled": LOG_ERROR,
    "forfeit": LOG_ERROR,
}


def _num(value: float) -> str:
    """A number as short, deterministic JSON."""
    value = round(float(value), 3)
    return str(int(value)) if value == int(value) else repr(value)


def _color(r: float, g: float, b: float, a: float = 1.0) -> str:
    return f'{{"r":{_num(r)},"g":{_num(g)},"b":{_num(b)},"a":{_num(a)}}}'


def _box(x: float, y: float, z: float, sx: float, sy: float, sz: float, color: str) -> str:
    return (f'{{"pose":{{"position":{{"x":{_num(x)},"y":{_num(y)},"z":{_num(z)}}},{_IDENTITY}}},'
            f'"size":{{"x":{_num(sx)},"y":{_num(sy)},"z":{_num(sz)}}},"color":{color}}}')


def _entity(stamp: str, entity_id: str, **primitives: list[str]) -> str:
    parts = []
    for kind in _KINDS:
        parts.append(f'"{kind}":[{",".join(primitives.get(kind, ()))}]')
    return (f'{{"timestamp":{stamp},"frame_id":"{FRAME_ID}","id":"{entity_id}","lifetime":{{"sec":0,"nsec":0}},'
            f'"frame_locked":false,"metadata":[],{",".join(parts)}}}')


def stamp(ns: int) -> str:
    """A foxglove time as JSON."""
    return f'{{"sec":{ns // 1_000_000_000},"nsec":{ns % 1_000_000_000}}}'


class SceneBuilder:
    """Builds the SceneUpdate JSON of one match's frames (`drawable` is False for a game it cannot draw).

    Everything that does not change between ticks is rendered once into %-templates; a tick only
    fills in each unit's position and height (looked up in precomputed string tables).  A dead
    unit keeps its slot as a flat cube hidden below the ground, so the templates stay fixed.
    """

    def __init__(self, game: Game[Any, Any], header: dict[str, Any], config: Any = None, state: Any = None):
        self.game = game
        if config is None:
            config = game.config_from_data(header["config"])
        if state is None:
            state = game.state_from_data(config, header["initial"]["state"])
        view = game.observe(state, None)
        self.width = int(view.get("width", 0) or 0)
        self.height = int(view.get("height", 0) or 0)
        teams = view.get("unit_team", header.get("unit_teams", []))
        self.unit_team = [int(t) & 1 for t in list(teams)]
        max_hp = view.get("max_hp")
        self.max_hp = [max(1, int(v)) for v in list(max_hp)] if max_hp is not None else None
        data = header["initial"]["state"]
        self.drawable = (isinstance(data, dict) and isinstance(data.get("x"), list) and isinstance(data.get("y"), list)
                         and len(data["x"]) == len(self.unit_team) and self.width > 0 and self.height > 0)
        if not self.drawable:
            return
        w, h = self.width, self.height
        # The map and the kit's fixtures (soccer's goal mouths) never change.
        kit = kit_of(game)
        ground = [_box(w / 2, h / 2, -0.05, w, h, 0.1, _color(*kit.scene_ground))]
        ground += [_box(f.x, h - f.y, f.z, f.size_x, f.size_y, f.size_z, _color(*f.rgba))
                   for f in kit.scene_fixtures(config, w, h)]
        self._map = _entity("%s", "map", cubes=ground)
        size = _num(0.9 if max(w, h) <= 64 else 1.6)
        unit = [
            f'{{"pose":{{"position":{{"x":%s,"y":%s,"z":%s}},{_IDENTITY}}},'
            f'"size":{{"x":{size},"y":{size},"z":%s}},"color":{_color(*color)}}}'
            for color in TEAM_COLORS
        ]
        self._members = [[i for i, t in enumerate(self.unit_team) if t == team] for team in (0, 1)]
        self._teams = [
            _entity("%s", f"team{team}", cubes=[unit[team]] * len(self._members[team]))
            for team in (0, 1)
        ]
        self._x = [f"{x}.5" for x in range(w)]
        self._y = [f"{h - 1 - y}.5" for y in range(h)]
        self._heights: dict[tuple[int, int], tuple[str, str]] = {}
        # The fast path joins each cube from pieces: head, x, y, and a tail holding the height.
        self._cube_head = '{"pose":{"position":{"x":'
        self._x_pieces = [f'{x},"y":' for x in self._x]
        self._y_pieces = [f'{y},"z":' for y in self._y]
        self._cube_tails = [
            f'}},{_IDENTITY}}},"size":{{"x":{size},"y":{size},"z":%s}},"color":{_color(*color)}}}'
            for color in TEAM_COLORS
        ]
        self._tails: list[dict[Any, str]] = []
        """Per unit: hp -> the tail of its cube (units of one team and max hp share one table)."""
        shared: dict[tuple[int, int], dict[Any, str]] = {}
        for i, team in enumerate(self.unit_team):
            self._tails.append(shared.setdefault((team, self.max_hp[i] if self.max_hp else 0), {}))
        self._team_parts = []
        for team in (0, 1):
            before, after = _entity("%s", f"team{team}", cubes=["\0"]).split("\0")
            self._team_parts.append((before.replace("%s", "", 1).removeprefix('{"timestamp":'), after))
        self._ball = None
        if "ball_holder" in data:
            ball = _box(0, 0, 1.3, 0.6, 0.6, 0.6, _color(1, 1, 1))
            ball = ball.replace('"x":0,"y":0,', '"x":%s,"y":%s,', 1)
            self._ball = _entity("%s", "ball", spheres=[ball])
        label_pose = f'{{"position":{{"x":{_num(w / 2)},"y":{_num(h + 4)},"z":1}},{_IDENTITY}}}'
        self._label = _entity("%s", "label", texts=[
            f'{{"pose":{label_pose},"billboard":true,"font_size":14,"scale_invariant":true,'
            f'"color":{_color(1, 1, 1)},"text":%s}}'])
        self._rules = game.rules_id

    def _height(self, hp: int, max_hp: int) -> tuple[str, str]:
        """(z of the centre, height) of a unit's cube as JSON numbers, cached per (hp, max_hp)."""
        key = (hp, max_hp)
        cached = self._heights.get(key)
        if cached is None:
            if hp <= 0:
                cached = ("-1", "0")  # dead: flat, below the ground
            else:
                z = 0.3 + 2.7 * min(1.0, hp / max_hp)
                cached = (_num(z / 2), _num(z))
            self._heights[key] = cached
        return cached

    def _tail(self, i: int, hp: Any) -> str:
        """The tail of unit `i`'s cube at `hp` (cached in its table)."""
        max_hp = self.max_hp
        zc, zs = self._height(hp, max_hp[i] if max_hp else max(1, hp))
        tail = self._tails[i][hp] = f"{zc}{self._cube_tails[self.unit_team[i]] % zs}"
        return tail

    def _position(self, x: Any, y: Any) -> tuple[str, str]:
        if type(x) is int and type(y) is int and 0 <= x < self.width and 0 <= y < self.height:
            return self._x[x], self._y[y]
        return _num(float(x) + 0.5), _num(self.height - float(y) - 0.5)

    def _units(self, t: str, xs: list[Any], ys: list[Any], hp: list[Any] | None, alive: list[int]) -> list[str]:
        """The two team entities.  The fast path needs int cells on the map (it falls back otherwise)."""
        xt, yt, tails, head = self._x_pieces, self._y_pieces, self._tails, self._cube_head
        out = []
        try:
            if min(xs) < 0 or max(xs) >= self.width or min(ys) < 0 or max(ys) >= self.height:
                raise IndexError
            for team in (0, 1):
                members = self._members[team]
                if hp is None:
                    still = self._cube_tails[team] % "1"
                    cubes = [f"{head}{xt[xs[i]]}{yt[ys[i]]}0.5{still}" for i in members]
                    alive[team] = len(members)
                else:
                    cubes = [f"{head}{xt[xs[i]]}{yt[ys[i]]}{tails[i].get(hp[i]) or self._tail(i, hp[i])}"
                             for i in members]
                    alive[team] = sum([hp[i] > 0 for i in members])
                before, after = self._team_parts[team]
                out.append(f'{{"timestamp":{t}{before}{",".join(cubes)}{after}')
            return out
        except (IndexError, TypeError):
            out = []
        max_hp = self.max_hp
        for team in (0, 1):
            args = [t]
            alive[team] = 0
            for i in self._members[team]:
                if hp is None:
                    zc, zs = "0.5", "1"
                    alive[team] += 1
                else:
                    zc, zs = self._height(int(hp[i]), max_hp[i] if max_hp else max(1, int(hp[i])))
                    alive[team] += hp[i] > 0
                args += (*self._position(xs[i], ys[i]), zc, zs)
            out.append(self._teams[team] % tuple(args))
        return out

    def scene(self, tick: int, ns: int, state: dict[str, Any]) -> bytes | None:
        """The SceneUpdate of the state data at `tick` (message time `ns`), as JSON bytes."""
        if not self.drawable:
            return None
        t = stamp(ns)
        xs, ys = state["x"], state["y"]
        alive = [0, 0]
        entities = [self._map % t, *self._units(t, xs, ys, state.get("hp"), alive)]
        label = f"{self._rules} tick {tick}"
        if self._ball is not None:
            holder = state.get("ball_holder")
            if type(holder) is int and 0 <= holder < len(xs):
                entities.append(self._ball % ((t,) + self._position(xs[holder], ys[holder])))
        score = state.get("score")
        if isinstance(score, list) and len(score) == 2:
            label += f"  score {score[0]}-{score[1]}"
        else:
            label += f"  alive {alive[0]} v {alive[1]}"
        entities.append(self._label % (t, f'"{label}"'))  # rules ids and numbers need no escaping
        return f'{{"deletions":[],"entities":[{",".join(entities)}]}}'.encode()


def event_text(event: dict[str, Any]) -> str:
    """One event as a short line: ``shot unit=3 team=0 target=15 damage=6``."""
    return " ".join([str(event.get("type", "event")), *[f"{k}={v}" for k, v in event.items() if k != "type"]])


def log_messages(ns: int, tick: int, events: list[dict[str, Any]], name: str) -> list[bytes]:
    """The foxglove.Log messages of one tick's events (JSON bytes): one per log level present, in
    level order, each holding that level's events a line apiece (the first line says the tick).
    One message a tick rather than one an event: a tick's shots make one row in Foxglove's log
    panel, and the writer handles a third of the messages."""
    levels = EVENT_LEVELS
    by_level: dict[int, list[str]] = {}
    for event in events:
        by_level.setdefault(levels.get(event.get("type", ""), LOG_INFO), []).append(event_text(event))
    head = f'{{"timestamp":{stamp(ns)},"level":'
    tail = _log_tail(name)
    return [f'{head}{level},"message":{_json_string(f"tick {tick}: " + chr(10).join(by_level[level]))}{tail}'.encode()
            for level in sorted(by_level)]


@functools.lru_cache(maxsize=16)
def _log_tail(name: str) -> str:
    return f',"name":{_json_string(name)},"file":"","line":0}}'


def scene_builder(game: Game[Any, Any], header: dict[str, Any], config: Any = None,
                  state: Any = None) -> Callable[[int, int, dict[str, Any]], bytes | None] | None:
    """The scene function for a match, or None when its game cannot be drawn (`config` and
    `state`, the header's as objects, are rebuilt from it when not given)."""
    try:
        builder = SceneBuilder(game, header, config, state)
    except Exception:
        return None  # a game whose state this module does not understand simply has no scene
    return builder.scene if builder.drawable else None


def win_prob_message(tick: int, win_prob: float) -> bytes:
    """The ``arena.WinProb`` message of a tick: both teams' probabilities, for Foxglove's Plot panel
    (which plots against the message's log time, `ns`: the message repeats no timestamp)."""
    return f'{{"tick":{tick},"team0":{_num_prob(win_prob)},"team1":{_num_prob(1.0 - win_prob)}}}'.encode()


def _num_prob(value: float) -> str:
    # Four decimals, as the frames carry them (`_num` keeps three, enough for a scene's metres).
    value = round(float(value), 4)
    return str(int(value)) if value == int(value) else repr(value)
