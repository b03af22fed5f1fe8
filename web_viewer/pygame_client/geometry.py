"""World cells <-> window pixels: the window's layout, the transforms of the views, where units are
drawn between two frames, and the glyphs on screen that clicks hit."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import pygame

from web_viewer.pygame_client.look import clamp
from web_viewer.pygame_client.model import Model, Scene, Unit

TOP_BAR = 46
BOTTOM_BAR = 28


class Transform(NamedTuple):
    """World cells <-> window pixels: screen = offset + world * scale."""

    s: float
    ox: float
    oy: float

    def to_screen(self, x: float, y: float) -> tuple[float, float]:
        return self.ox + x * self.s, self.oy + y * self.s

    def to_world(self, px: float, py: float) -> tuple[float, float]:
        return (px - self.ox) / self.s, (py - self.oy) / self.s


class Hit(NamedTuple):
    """A glyph on screen: unit id, centre, radius (px)."""

    id: int
    x: float
    y: float
    r: float


@dataclass
class Layout:
    top: pygame.Rect
    canvas: pygame.Rect
    panel: pygame.Rect
    bottom: pygame.Rect


def layout(w: int, h: int) -> Layout:
    panel_w = 320 if w >= 1000 else 260 if w >= 720 else 0
    body = max(1, h - TOP_BAR - BOTTOM_BAR)
    return Layout(pygame.Rect(0, 0, w, TOP_BAR), pygame.Rect(0, TOP_BAR, max(1, w - panel_w), body),
                  pygame.Rect(w - panel_w, TOP_BAR, panel_w, body), pygame.Rect(0, h - BOTTOM_BAR, w, BOTTOM_BAR))


def soccer_transform(model: Model, canvas: pygame.Rect) -> Transform:
    box = (-1.6, -0.7, model.width + 1.6, model.height + 0.7)
    s = min(canvas.w / (box[2] - box[0]), canvas.h / (box[3] - box[1]))
    return Transform(s, canvas.x + canvas.w / 2 - (box[0] + box[2]) / 2 * s, canvas.y + canvas.h / 2 - (box[1] + box[3]) / 2 * s)


def blended_positions(scene: Scene, max_step: int) -> tuple[list[float], list[float]]:
    """Where every unit is drawn now: cell centres, blended between the last two frames (steps of
    at most `max_step` cells; a larger jump is a seek, a kick-off or skipped frames)."""
    model, cur = scene.drawn()
    xs, ys = cur["x"], cur["y"]
    prev = scene.prev["state"] if scene.prev else None
    a = scene.alpha
    pitch = model.view == "pitch"
    if pitch and any(e.get("type") == "kickoff" for e in (scene.cur or {}).get("events") or []):
        a = 1.0
    if prev is None or a >= 1 or len(prev["x"]) != len(xs):
        return [x + 0.5 for x in xs], [y + 0.5 for y in ys]
    out_x, out_y = [], []
    soccer = max_step == 2 and pitch
    for x, y, px, py in zip(xs, ys, prev["x"], prev["y"]):
        near = (abs(x - px) + abs(y - py) <= 2) if soccer else (abs(x - px) <= max_step and abs(y - py) <= max_step)
        if near:
            x, y = px + (x - px) * a, py + (y - py) * a
        out_x.append(x + 0.5)
        out_y.append(y + 0.5)
    return out_x, out_y


def controlled_player(model: Model, state: dict[str, Any], side: int | None, chosen: int | None) -> int | None:
    """The soccer player a human seat moves: the chosen one, else the own player nearest the ball
    (the same rule as `HumanTeam`)."""
    own = model.team_units(side)
    if not own:
        return None
    if chosen in own:
        return chosen
    holder = state.get("ball_holder")
    if not isinstance(holder, int) or not 0 <= holder < len(state["x"]):
        return own[0]
    hx, hy = state["x"][holder], state["y"][holder]
    return min(own, key=lambda u: (abs(state["x"][u] - hx) + abs(state["y"][u] - hy), u))


def rts_radius(s: float, unit: Unit | None) -> float:
    return clamp(0.55 * s, 4.5, 13) * (1.3 if unit is not None and unit.is_super else 1.0)


def soccer_radius(s: float) -> float:
    return clamp(s * 0.36, 5, 40)


def hits_from_state(model: Model, state: dict[str, Any], transform: Transform) -> list[Hit]:
    """The glyphs of a frame without drawing it (living units; every player in soccer)."""
    hits = []
    for i, (x, y) in enumerate(zip(state["x"], state["y"])):
        if model.has_hp and not state["hp"][i] > 0:
            continue
        px, py = transform.to_screen(x + 0.5, y + 0.5)
        r = rts_radius(transform.s, model.units[i]) if model.has_hp else soccer_radius(transform.s)
        hits.append(Hit(i, px, py, r))
    return hits




@dataclass
class DrawInfo:
    """What the renderer leaves for the controller: the camera transform and the glyphs drawn."""

    transform: Transform | None
    hits: list[Hit]
    canvas: pygame.Rect
    units_drawn: int = 0
    render_ms: float = 0.0
    minimap: tuple[float, float, float, float, float] | None = None
