"""pygame events -> protocol commands (docs/live-protocol.md, "Playing"; ai/human.py), with the UI
state they change: the browser's controls (web_viewer/static/play.js) for a pygame window.

`Controller` is pure: no drawing and no I/O.  It reads an `InputContext` (the current frame, the
camera transform and the glyphs on screen) and returns the commands to send; camera moves go to
the renderer through `camera_ops`, hints to the HUD through `toasts`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import pygame

from web_viewer.pygame_client.geometry import Hit, Transform, controlled_player
from web_viewer.pygame_client.look import TEAM_NAMES, clamp
from web_viewer.pygame_client.model import Model

MAX_UNITS_PER_ORDER = 64


@dataclass
class InputContext:
    """What the controller reads to turn an event into commands."""

    model: Model | None
    state: dict[str, Any] | None
    transform: Transform | None
    hits: list[Hit]
    canvas: pygame.Rect
    side: int | None
    """The seat this window commands; None when watching."""
    paused: bool = False
    minimap: tuple[float, float, float, float, float] | None = None
    """Where the RTS minimap was drawn: x, y, w, h, px per cell."""


@dataclass
class Mark:
    """Feedback for an order: a move target (cell) or an attacked unit, fading out."""

    kind: str
    x: int
    y: int
    target: int | None
    at: float


@dataclass
class Toast:
    """A short note over the stage (server errors, hints), like the page's toasts."""

    text: str
    kind: str
    at: float


@dataclass
class CameraOp:
    """A request to the RTS camera: zoom at a window point, pan by pixels, centre on a cell."""

    kind: str
    x: float
    y: float
    factor: float = 1.0


DIRECTION_KEYS = {
    pygame.K_UP: "N", pygame.K_w: "N", pygame.K_RIGHT: "E", pygame.K_d: "E",
    pygame.K_DOWN: "S", pygame.K_s: "S", pygame.K_LEFT: "W", pygame.K_a: "W",
}
DIGIT_KEYS = {**{getattr(pygame, f"K_{d}"): d for d in range(1, 10)}, **{getattr(pygame, f"K_KP{d}"): d for d in range(1, 10)}}
PAN_KEYS = {pygame.K_LEFT: (-1, 0), pygame.K_RIGHT: (1, 0), pygame.K_UP: (0, -1), pygame.K_DOWN: (0, 1)}
SHIFT_KEYS = (pygame.K_LSHIFT, pygame.K_RSHIFT)
CTRL_KEYS = (pygame.K_LCTRL, pygame.K_RCTRL, pygame.K_LMETA, pygame.K_RMETA)
DOUBLE_S = 0.4
DRAG_PX = 4
PAN_PX = 60
MARKER_S = 0.9
MARKERS_KEPT = 8
TOAST_S = 3.5
NO_SELECTION = "select marines first: drag a box around them, or press A"

HELP = {  # play.js controlsHelp, with this window's extras; by the kit's style of controls
    "orders": [
        ("drag", "box-select marines (Shift adds)"),
        ("click", "select (Shift toggles) · double: all"),
        ("right-click", "move · on an enemy: attack it"),
        ("A", "select all your marines"),
        ("H / S", "hold (fire at will) / stop"),
        ("Ctrl+1…9", "make a group · Shift: add to it"),
        ("1…9", "select a group · twice: centre"),
        ("wheel, arrows", "zoom, pan · F: fit / whole map"),
        ("P", "pause / resume"),
        ("Esc", "quit · F1: show / hide this help"),
    ],
    "avatar": [
        ("arrows / WASD", "run (the green marker is you)"),
        ("Space", "shoot"),
        ("1…N", "pass to the teammate with that key"),
        ("Q / Tab", "control the next teammate"),
        ("E", "auto: the player nearest the ball"),
        ("P", "pause / resume"),
        ("Esc", "quit · F1: show / hide this help"),
    ],
}
HELP_LINE = {
    "orders": "drag / click select · right-click move or attack · A all · H hold · S stop · Ctrl+1-9 group · 1-9 recall · "
           "F fit · R ranges · P pause · Esc quit",
    "avatar": "arrows / WASD run · Space shoot · 1-N pass to that teammate · Q / Tab next player · E auto · "
              "P pause · Esc quit",
    "watch": "click: inspect a unit · wheel, arrows: zoom, pan · F fit · R ranges · Esc quit",
}

_UNSENT = object()


class Controller:
    """pygame events -> protocol commands (docs/live-protocol.md), plus the UI state they change:
    the browser's controls (web_viewer/static/play.js) for a pygame window.

    Pure: no drawing and no I/O; `handle(event, ctx)` returns the commands to send.  Camera moves
    are queued in `camera_ops` for the renderer, hints in `toasts`."""

    def __init__(self) -> None:
        self.selected: list[int] = []
        """RTS: the selected own units."""
        self.inspect: int | None = None
        """The unit shown in the side panel (and ringed): a lone selected one, or a clicked enemy."""
        self.groups: dict[int, list[int]] = {}
        self.drag: dict[str, Any] | None = None
        self.fit = True
        self.ranges = False
        self.help: bool | None = None
        """The controls help in the side panel: None shows it until the first command, then F1 toggles it."""
        self.summary = True
        """The end-of-match summary over the canvas, once the match is over (F2 hides and shows it)."""
        self.commands = 0
        self.quit = False
        self.chosen: int | None = None
        """Soccer: the player chosen with Q/Tab or a click (None: auto, the one nearest the ball)."""
        self.held: list[int] = []
        """Soccer: the direction keys held (pygame key codes), newest last."""
        self.direction: Any = _UNSENT
        """Soccer: the direction last sent (unknown at first and after a reconnect)."""
        self.marks: list[Mark] = []
        self.toasts: list[Toast] = []
        self.camera_ops: list[CameraOp] = []
        self._shift = False
        self._ctrl = False
        self._last_click: tuple[int | None, float] = (None, 0.0)
        self._last_recall: tuple[int | None, float] = (None, 0.0)

    # -- helpers -------------------------------------------------------------------------------
    def _mods(self, event: Any) -> tuple[bool, bool]:
        mod = getattr(event, "mod", 0) or 0
        try:
            mod |= pygame.key.get_mods()
        except pygame.error:
            pass
        return self._shift or bool(mod & pygame.KMOD_SHIFT), self._ctrl or bool(mod & (pygame.KMOD_CTRL | pygame.KMOD_META))

    def toast(self, text: str, kind: str = "error") -> None:
        now = time.monotonic()
        self.toasts = [t for t in self.toasts if now - t.at < TOAST_S and t.text != text][-2:]
        self.toasts.append(Toast(text, kind, now))

    @property
    def show_help(self) -> bool:
        return self.commands == 0 if self.help is None else self.help

    @property
    def drag_box(self) -> pygame.Rect | None:
        """The selection box being dragged (window px), once it has moved."""
        d = self.drag
        if not d or not d["moved"]:
            return None
        return pygame.Rect(min(d["x0"], d["x1"]), min(d["y0"], d["y1"]), abs(d["x1"] - d["x0"]), abs(d["y1"] - d["y0"]))

    @staticmethod
    def _alive(ctx: InputContext, uid: int) -> bool:
        state = ctx.state
        if state is None or not isinstance(uid, int) or not 0 <= uid < len(state["x"]):
            return False
        return ctx.model is None or not ctx.model.has_hp or state["hp"][uid] > 0

    @staticmethod
    def _own(ctx: InputContext, uid: int) -> bool:
        return (ctx.side is not None and ctx.model is not None and 0 <= uid < len(ctx.model.units)
                and ctx.model.units[uid].team == ctx.side)

    def own_living(self, ctx: InputContext) -> list[int]:
        if ctx.model is None or ctx.side is None:
            return []
        return [u for u in ctx.model.team_units(ctx.side) if self._alive(ctx, u)]

    def living_selection(self, ctx: InputContext) -> list[int]:
        return [u for u in self.selected if self._alive(ctx, u)]

    def _select(self, ids: Iterable[int], add: bool = False) -> None:
        chosen = list(self.selected) if add else []
        chosen += [u for u in ids if u not in chosen]
        self.selected = chosen
        self.inspect = chosen[0] if len(chosen) == 1 else None

    @staticmethod
    def hit_at(ctx: InputContext, pos: Sequence[float], allowed: Callable[[int], bool] = lambda u: True) -> int | None:
        """The glyph under a window point: the nearest centre within its radius + 6 px."""
        best, best_d = None, math.inf
        for hit in ctx.hits:
            if not allowed(hit.id):
                continue
            d = math.hypot(hit.x - pos[0], hit.y - pos[1])
            if d <= hit.r + 6 and d < best_d:
                best, best_d = hit.id, d
        return best

    @staticmethod
    def minimap_to_world(ctx: InputContext, pos: Sequence[float]) -> tuple[float, float] | None:
        m = ctx.minimap
        if m is None or not (m[0] <= pos[0] <= m[0] + m[2] and m[1] <= pos[1] <= m[1] + m[3]):
            return None
        return (pos[0] - m[0]) / m[4], (pos[1] - m[1]) / m[4]

    @staticmethod
    def _orders(units: list[int], **order: Any) -> list[dict[str, Any]]:
        return [{"type": "order", "units": units[k:k + MAX_UNITS_PER_ORDER], **order}
                for k in range(0, len(units), MAX_UNITS_PER_ORDER)]

    def _mark(self, mark: Mark) -> None:
        self.marks = [*self.marks[-(MARKERS_KEPT - 1):], mark]

    # -- events --------------------------------------------------------------------------------
    def handle_all(self, events: Iterable[Any], ctx: InputContext) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        for event in events:
            out += self.handle(event, ctx)
        return out

    def handle(self, event: Any, ctx: InputContext) -> list[dict[str, Any]]:
        """The commands one pygame event makes (often none)."""
        commands = self._handle(event, ctx)
        self.commands += len(commands)
        return commands

    def _handle(self, event: Any, ctx: InputContext) -> list[dict[str, Any]]:
        kind = event.type
        key = getattr(event, "key", None)
        if kind == pygame.QUIT:
            self.quit = True
            return []
        if kind in (pygame.KEYDOWN, pygame.KEYUP):
            if key in SHIFT_KEYS:
                self._shift = kind == pygame.KEYDOWN
            elif key in CTRL_KEYS:
                self._ctrl = kind == pygame.KEYDOWN
        if kind == pygame.WINDOWFOCUSLOST:  # every key counts as released
            self._shift = self._ctrl = False
            self.drag = None
            if ctx.model is not None and ctx.model.controls == "avatar" and ctx.side is not None:
                self.held = []
                return self._sync_direction()
            return []
        if kind == pygame.KEYDOWN:
            if key == pygame.K_ESCAPE:
                self.quit = True
                return []
            if key == pygame.K_F1 or getattr(event, "unicode", "") == "?":
                self.help = not self.show_help
                return []
            if key == pygame.K_F2:
                self.summary = not self.summary
                return []
            if key == pygame.K_p and not self._mods(event)[1] and ctx.model is not None:
                if ctx.side is None:
                    self.toast("only the player can pause", "info")
                    return []
                return [{"type": "pause", "paused": not ctx.paused}]
        if ctx.model is None or ctx.state is None:
            return []
        if ctx.model.controls == "orders":
            return self._rts(event, ctx)
        if ctx.model.controls == "avatar":
            return self._soccer(event, ctx)
        return []

    def resync(self, ctx: InputContext) -> list[dict[str, Any]]:
        """After a reconnect the server may hold another direction or player: send ours again."""
        if ctx.model is None or ctx.model.controls != "avatar" or ctx.side is None:
            return []
        self.direction = _UNSENT
        out = self._sync_direction()
        if self.chosen is not None:
            out.append({"type": "switch", "unit": self.chosen})
        return out

    # -- RTS (play.js RtsControls) -------------------------------------------------------------
    def _rts(self, event: Any, ctx: InputContext) -> list[dict[str, Any]]:
        kind = event.type
        pos = getattr(event, "pos", None)
        if kind == pygame.MOUSEBUTTONDOWN and pos is not None and ctx.canvas.collidepoint(pos):
            button = getattr(event, "button", 0)
            on_map = self.minimap_to_world(ctx, pos)
            if button == 1:
                if on_map is not None:
                    self.fit = False
                    self.camera_ops.append(CameraOp("centre", *on_map))
                    return []
                self.drag = {"x0": pos[0], "y0": pos[1], "x1": pos[0], "y1": pos[1],
                             "shift": self._mods(event)[0], "moved": False}
                return []
            if button == 3 and ctx.side is not None:
                return self._order(ctx, pos, on_map)
            return []
        if kind == pygame.MOUSEMOTION and self.drag is not None and pos is not None:
            d = self.drag
            d["x1"], d["y1"] = pos
            if math.hypot(pos[0] - d["x0"], pos[1] - d["y0"]) > DRAG_PX:
                d["moved"] = True
            return []
        if kind == pygame.MOUSEBUTTONUP and getattr(event, "button", 0) == 1 and self.drag is not None:
            d, self.drag = self.drag, None
            if pos is not None:
                d["x1"], d["y1"] = pos
                if math.hypot(pos[0] - d["x0"], pos[1] - d["y0"]) > DRAG_PX:
                    d["moved"] = True
            if d["moved"]:
                self._box_select(ctx, d)
            else:
                self._click_select(ctx, (d["x1"], d["y1"]), d["shift"] or self._mods(event)[0])
            return []
        if kind == pygame.MOUSEWHEEL:
            where = pygame.mouse.get_pos() if pos is None else pos
            self.fit = False
            self.camera_ops.append(CameraOp("zoom", where[0], where[1], math.exp(clamp(getattr(event, "y", 0) * 100, -300, 300) * 0.0015)))
            return []
        if kind != pygame.KEYDOWN:
            return []
        key = getattr(event, "key", None)
        shift, ctrl = self._mods(event)
        if key in PAN_KEYS:
            self.fit = False
            dx, dy = PAN_KEYS[key]
            self.camera_ops.append(CameraOp("pan", dx * PAN_PX, dy * PAN_PX))
            return []
        if key == pygame.K_f:
            self.fit = not self.fit
            return []
        if key == pygame.K_r:
            self.ranges = not self.ranges
            return []
        if ctx.side is None:
            return []
        if key in DIGIT_KEYS:
            digit = DIGIT_KEYS[key]
            if ctrl:
                ids = self.living_selection(ctx)
                if ids:
                    self.groups[digit] = ids
                    self.toast(f"group {digit}: {len(ids)} marine{'s' if len(ids) > 1 else ''}", "info")
                else:
                    self.groups.pop(digit, None)
            elif shift:
                group = self.groups.setdefault(digit, [])
                group += [u for u in self.living_selection(ctx) if u not in group]
            else:
                self._recall(ctx, digit)
            return []
        if ctrl:
            return []
        if key == pygame.K_a:
            self._select(self.own_living(ctx))
        elif key in (pygame.K_h, pygame.K_s):
            units = self.living_selection(ctx)
            if not units:
                self.toast(NO_SELECTION)
                return []
            return self._orders(units, order="hold" if key == pygame.K_h else "stop")
        return []

    def _order(self, ctx: InputContext, pos: Sequence[float], on_map: tuple[float, float] | None) -> list[dict[str, Any]]:
        """Right-click: attack the enemy under the cursor, else move to the cell there."""
        assert ctx.model is not None and ctx.state is not None, "input is handled once a frame has arrived"
        units = self.living_selection(ctx)
        if not units:
            self.toast(NO_SELECTION)
            return []
        now = time.monotonic()
        enemy = None if on_map else self.hit_at(ctx, pos, lambda u: not self._own(ctx, u) and self._alive(ctx, u))
        if enemy is not None:
            self._mark(Mark("attack", 0, 0, enemy, now))
            return self._orders(units, order="attack", target=enemy)
        world = on_map or (ctx.transform.to_world(*pos) if ctx.transform is not None else None)
        if world is None:
            return []
        cx = int(clamp(math.floor(world[0]), 0, ctx.model.width - 1))
        cy = int(clamp(math.floor(world[1]), 0, ctx.model.height - 1))
        self._mark(Mark("move", cx, cy, None, now))
        return self._orders(units, order="move", x=cx, y=cy)

    def _box_select(self, ctx: InputContext, d: dict[str, Any]) -> None:
        x0, x1 = sorted((d["x0"], d["x1"]))
        y0, y1 = sorted((d["y0"], d["y1"]))
        if ctx.side is None:
            return
        ids = [h.id for h in ctx.hits if self._own(ctx, h.id) and self._alive(ctx, h.id)
               and x0 - h.r * 0.5 <= h.x <= x1 + h.r * 0.5 and y0 - h.r * 0.5 <= h.y <= y1 + h.r * 0.5]
        self._select(ids, d["shift"])

    def _click_select(self, ctx: InputContext, pos: Sequence[float], shift: bool) -> None:
        assert ctx.model is not None and ctx.state is not None, "input is handled once a frame has arrived"
        uid = self.hit_at(ctx, pos, lambda u: self._alive(ctx, u))
        now = time.monotonic()
        if uid is None:
            if not shift:
                self._select([])
            self._last_click = (None, now)
            return
        if not self._own(ctx, uid):
            self.inspect = uid  # look at an enemy (or anyone, watching) without losing the selection
            return
        double = self._last_click[0] == uid and now - self._last_click[1] < DOUBLE_S
        self._last_click = (uid, now)
        if double:  # all own living units of that kind on screen
            kind = ctx.model.units[uid].kind
            self._select([h.id for h in ctx.hits if self._own(ctx, h.id) and self._alive(ctx, h.id)
                          and ctx.model.units[h.id].kind == kind and ctx.canvas.collidepoint(h.x, h.y)], shift)
        elif shift:
            if uid in self.selected:
                self.selected = [u for u in self.selected if u != uid]
            else:
                self.selected = [*self.selected, uid]
            self.inspect = self.selected[0] if len(self.selected) == 1 else None
        else:
            self._select([uid])

    def _recall(self, ctx: InputContext, digit: int) -> None:
        assert ctx.model is not None and ctx.state is not None, "input is handled once a frame has arrived"
        ids = [u for u in self.groups.get(digit, []) if self._alive(ctx, u)]
        if not ids:
            self.toast(f"no group {digit} (make one with Ctrl+{digit})", "info")
            return
        self._select(ids)
        now = time.monotonic()
        if self._last_recall[0] == digit and now - self._last_recall[1] < DOUBLE_S:
            state = ctx.state
            self.fit = False
            self.camera_ops.append(CameraOp("centre", sum(state["x"][u] for u in ids) / len(ids) + 0.5,
                                            sum(state["y"][u] for u in ids) / len(ids) + 0.5))
            self._last_recall = (None, 0.0)
        else:
            self._last_recall = (digit, now)

    # -- soccer (play.js SoccerControls) -------------------------------------------------------
    def team(self, ctx: InputContext) -> list[int]:
        return sorted(ctx.model.team_units(ctx.side)) if ctx.side is not None and ctx.model is not None else []

    def controlled(self, ctx: InputContext) -> int | None:
        if ctx.side is None or ctx.model is None or ctx.state is None:
            return None
        return controlled_player(ctx.model, ctx.state, ctx.side, self.chosen)

    def _switch(self, ctx: InputContext, unit: int | None) -> list[dict[str, Any]]:
        self.chosen = unit
        team = self.team(ctx)
        assert ctx.side is not None, "only a seat switches players"
        self.toast("auto: you play whoever is nearest the ball" if unit is None
                   else f"you control {TEAM_NAMES[ctx.side]} {unit} (key {team.index(unit) + 1})", "info")
        return [{"type": "switch", "unit": unit}]

    def _soccer(self, event: Any, ctx: InputContext) -> list[dict[str, Any]]:
        assert ctx.model is not None and ctx.state is not None, "input is handled once a frame has arrived"
        kind = event.type
        pos = getattr(event, "pos", None)
        if kind == pygame.MOUSEBUTTONDOWN and getattr(event, "button", 0) == 1 and pos is not None and ctx.canvas.collidepoint(pos):
            if ctx.side is None:
                self.inspect = self.hit_at(ctx, pos)
                return []
            uid = self.hit_at(ctx, pos, lambda u: self._own(ctx, u))
            if uid is None:
                return []
            return self._switch(ctx, uid)  # this window's extra: click a teammate to control it
        if ctx.side is None:
            return []
        key = getattr(event, "key", None)
        if kind == pygame.KEYUP:
            if key in DIRECTION_KEYS:
                self.held = [d for d in self.held if d != key]
                return self._sync_direction()
            return []
        if kind != pygame.KEYDOWN:
            return []
        ctrl = self._mods(event)[1]
        if key in DIRECTION_KEYS and not ctrl:
            self.held = [d for d in self.held if d != key] + [key]
            return self._sync_direction()
        if ctrl:
            return []
        state = ctx.state
        me = self.controlled(ctx)
        if key == pygame.K_SPACE:
            if me != state.get("ball_holder"):
                self.toast("you do not have the ball", "info")
            return [{"type": "kick", "action": "shoot"}]
        if key in (pygame.K_TAB, pygame.K_q):
            team = self.team(ctx)
            if me is None or not team:
                return []
            return self._switch(ctx, team[(team.index(me) + 1) % len(team)])
        if key in DIGIT_KEYS:
            digit = DIGIT_KEYS[key]
            team = self.team(ctx)
            if digit > len(team):
                return []
            to = team[digit - 1]
            if to == me:
                self.toast(f"{digit} is you: pass with another teammate's number", "info")
                return []
            if me != state.get("ball_holder"):
                self.toast("you do not have the ball", "info")
            return [{"type": "kick", "action": "pass", "to": to}]
        if key == pygame.K_e:
            return self._switch(ctx, None)
        return []

    def _sync_direction(self) -> list[dict[str, Any]]:
        want = DIRECTION_KEYS[self.held[-1]] if self.held else None
        if want == self.direction:
            return []
        self.direction = want
        return [{"type": "input", "direction": want}]
