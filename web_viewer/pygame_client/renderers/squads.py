"""The "squads" view (web_viewer/static/draw_rts.js): units with hit points under a camera that
fits them (or that the player zooms and pans), with range circles, shots, deaths, order markers, the
selection box and a minimap."""

from __future__ import annotations

import math
import time
from typing import Any

import pygame

from web_viewer.pygame_client.controller import MARKER_S, Controller
from web_viewer.pygame_client.geometry import DrawInfo, Hit, Transform, blended_positions, rts_radius
from web_viewer.pygame_client.look import BG, GOOD, MAP_BG, SELECTED, TEAM_COLORS, TEXT, WARN, BAD, blend, clamp
from web_viewer.pygame_client.model import Model, Scene
from web_viewer.pygame_client.paint import Text, circle, cross, dashed_circle

DEATH_FADE_TICKS = 30
SHOT_TRAIL_TICKS = 2
FIT_MARGIN_CELLS = 10
FIT_MIN_SPAN = 40
CAMERA_TIME_CONSTANT_S = 0.35
MIN_SCALE = 0.5
"""The camera's zoom limits, in px per cell."""
MAX_SCALE = 40.0


class SquadsRenderer:
    """Draws the squads view; keeps the camera between frames."""

    def __init__(self, text: Text) -> None:
        self.text = text
        self.camera: list[float] | None = None  # [x, y, log scale]: the cell at the canvas centre, log(px per cell)
        self.manual = False
        """The camera stays where the player put it (zoom, pan, centring)."""
        self.transform: Transform | None = None
        self._camera_for: Any = None

    @staticmethod
    def _target_box(model: Model, hp: list[int], xs: list[float], ys: list[float], w: int, h: int,
                    fit: bool) -> tuple[float, ...]:
        if not fit:
            return (0.0, 0.0, float(model.width), float(model.height))
        living = [i for i in range(len(xs)) if hp[i] > 0] or list(range(len(xs)))
        if not living:
            return (0.0, 0.0, float(model.width), float(model.height))
        x0 = min(xs[i] for i in living) - FIT_MARGIN_CELLS
        x1 = max(xs[i] for i in living) + FIT_MARGIN_CELLS
        y0 = min(ys[i] for i in living) - FIT_MARGIN_CELLS
        y1 = max(ys[i] for i in living) + FIT_MARGIN_CELLS
        aspect = w / max(1, h)
        bw = max(x1 - x0, FIT_MIN_SPAN * max(1.0, aspect))
        bh = max(y1 - y0, FIT_MIN_SPAN / min(1.0, aspect))
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        cap = max(model.width, model.height) * 1.1
        bw, bh = min(bw, cap), min(bh, cap)
        return (cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2)

    def _update_camera(self, box: tuple[float, ...], w: int, h: int, dt: float, snap: bool) -> None:
        scale = min(w / (box[2] - box[0]), h / (box[3] - box[1]))
        target = [(box[0] + box[2]) / 2, (box[1] + box[3]) / 2, math.log(max(scale, 1e-6))]
        if self.camera is None or snap:
            self.camera = target
            return
        k = 1 - math.exp(-max(0.0, dt) / CAMERA_TIME_CONSTANT_S)
        for i in range(3):
            self.camera[i] += (target[i] - self.camera[i]) * k

    def draw(self, surf: pygame.Surface, canvas: pygame.Rect, scene: Scene, ui: Controller, dt: float = 1 / 60) -> DrawInfo:
        model, state = scene.drawn()
        n = len(state["x"])
        xs, ys = blended_positions(scene, 2)
        key = (id(model), canvas.size)
        snap = self._camera_for != key
        self._camera_for = key
        if ui.fit:
            self.manual = False
        self._apply_camera_ops(ui, canvas)
        # The camera holds still under a selection box being dragged, and where the player put it.
        if self.camera is None or snap or not (self.manual or ui.drag_box is not None):
            self._update_camera(self._target_box(model, state["hp"], xs, ys, canvas.w, canvas.h, ui.fit),
                                canvas.w, canvas.h, dt, snap)
        T = self.transform = self._camera_transform(canvas)
        s = T.s
        self._draw_map(surf, canvas, model, T)
        hp = state["hp"]
        selected = set(ui.selected)
        tick = scene.tick
        px = [T.ox + x * s for x in xs]
        py = [T.oy + y * s for y in ys]

        # Range circles: all (R) or the inspected unit's.
        lone = ui.inspect
        for i in range(n):
            if not hp[i] > 0 or not (ui.ranges or i == lone):
                continue
            u = model.units[i]
            rr = u.range * s
            if i == lone:
                dashed_circle(surf, blend((255, 255, 255), 0.55, MAP_BG), (px[i], py[i]), rr, 4)
            else:
                circle(surf, blend(TEAM_COLORS[u.team], 0.28, MAP_BG), (px[i], py[i]), rr, 1)

        # The dead: a faint cross, a bright fading one and a ring for a fresh death.
        fresh: dict[int, int] = {}
        for t, events in scene.recent:
            for e in events:
                if e.get("type") == "death":
                    dead = e.get("unit")
                    if isinstance(dead, int):
                        fresh[dead] = int(e.get("tick", t))
        for i in range(n):
            if hp[i] > 0:
                continue
            u = model.units[i]
            r = rts_radius(s, u)
            age = tick - fresh[i] if i in fresh else math.inf
            if age < DEATH_FADE_TICKS:
                f = 1 - age / DEATH_FADE_TICKS
                rgb = (120, 185, 255) if u.team == 0 else (255, 130, 120)
                cross(surf, px[i], py[i], r * (0.9 + 0.6 * f), blend(rgb, 0.35 + 0.65 * f, MAP_BG), 1.5 + 1.5 * f)
                circle(surf, blend((255, 225, 150), 0.7 * f, MAP_BG), (px[i], py[i]), r * (1 + 1.2 * (1 - f)), 2)
            else:
                cross(surf, px[i], py[i], r * 0.8, blend(TEAM_COLORS[u.team], 0.35, MAP_BG), 1.5)

        # Shots: shooter -> target on the tick they are fired, fainter a tick later.
        for t, events in scene.recent:
            age = tick - t
            if age >= SHOT_TRAIL_TICKS:
                continue
            alpha = 0.95 if age == 0 else 0.3
            for e in events:
                if e.get("type") != "shot" or e.get("target") is None:
                    continue
                a, b = e.get("unit"), e.get("target")
                if not (isinstance(a, int) and isinstance(b, int) and 0 <= a < n and 0 <= b < n):
                    continue
                rgb = (140, 200, 255) if e.get("team") == 0 else (255, 150, 140)
                pygame.draw.line(surf, blend(rgb, alpha, MAP_BG), (px[a], py[a]), (px[b], py[b]), 2 if age == 0 else 1)
                if age == 0:
                    circle(surf, (255, 240, 180), (px[b], py[b]), max(1.5, rts_radius(s, model.units[b]) * 0.45))

        # The living.
        group_of: dict[int, int] = {}
        for digit in sorted(ui.groups, reverse=True):
            for member in ui.groups[digit]:
                group_of[member] = digit
        hits: list[Hit] = []
        drawn = 0
        show_ids = s >= 11
        for i in range(n):
            life = hp[i]
            if not life > 0:
                continue
            u = model.units[i]
            r = rts_radius(s, u)
            x, y = px[i], py[i]
            hits.append(Hit(i, x, y, r))
            if x < canvas.left - r or y < canvas.top - r or x > canvas.right + r or y > canvas.bottom + r:
                continue
            drawn += 1
            if i in selected:  # the selection circle, under the unit (RTS convention)
                circle(surf, blend(SELECTED, 0.18, MAP_BG), (x, y), r + (5 if u.is_super else 3.5))
                circle(surf, SELECTED, (x, y), r + (5 if u.is_super else 3.5), 2)
            circle(surf, TEAM_COLORS[u.team], (x, y), r)
            circle(surf, blend((0, 0, 0), 0.6, TEAM_COLORS[u.team]), (x, y), r, 1)
            if u.is_super:
                circle(surf, (244, 241, 222), (x, y), r + 2.2, 2)
            if i == ui.inspect:
                circle(surf, (255, 255, 255), (x, y), r + (5 if u.is_super else 3.5) + (3 if i in selected else 0), 2)
            frac = clamp(life / (u.max_hp or life), 0.0, 1.0)
            bw = max(10.0, 2 * r + 2)
            bh = 3 if s >= 6 else 2
            bx = x - bw / 2
            by = y - r - bh - (4 if u.is_super else 2.5)
            pygame.draw.rect(surf, (6, 8, 11), (round(bx - 0.5), round(by - 0.5), round(bw + 1), bh + 1))
            pygame.draw.rect(surf, GOOD if frac > 0.6 else WARN if frac > 0.3 else BAD,
                             (round(bx), round(by), max(1, round(bw * frac)), bh))
            if show_ids:
                self.text.draw(surf, str(i), round(r * 0.95), BG, (x, y + 0.5), "center")
            if i in group_of and s >= 4:
                label = str(group_of[i])
                self.text.draw(surf, label, 10, (3, 4, 5), (x + r + 2.5, y + r * 0.6 + 0.5), "midleft")
                self.text.draw(surf, label, 10, SELECTED if i in selected else TEXT, (x + r + 2, y + r * 0.6), "midleft")

        # Order markers: a ring closing on the move target, a red one on the attacked unit.
        now = time.monotonic()
        ui.marks = [m for m in ui.marks if now - m.at < MARKER_S]
        for m in ui.marks:
            fade = 1 - (now - m.at) / MARKER_S
            rr = clamp(0.9 * s, 6, 18) * (0.5 + 1.1 * fade)
            if m.kind == "attack":
                if m.target is None or not 0 <= m.target < n or not hp[m.target] > 0:
                    continue
                circle(surf, blend((255, 90, 80), fade, MAP_BG), (px[m.target], py[m.target]), rr, 2)
            else:
                mx, my = T.to_screen(m.x + 0.5, m.y + 0.5)
                color = blend(SELECTED, fade, MAP_BG)
                circle(surf, color, (mx, my), rr, 2)
                c = clamp(0.4 * s, 3, 7)
                pygame.draw.line(surf, color, (mx - c, my), (mx + c, my), 2)
                pygame.draw.line(surf, color, (mx, my - c), (mx, my + c), 2)

        box = ui.drag_box
        if box is not None:
            if box.w > 1 and box.h > 1:
                fill = pygame.Surface(box.size)
                fill.fill(SELECTED)
                fill.set_alpha(20)
                surf.blit(fill, box)
            pygame.draw.rect(surf, blend(SELECTED, 0.9, MAP_BG), box, 1)

        minimap = self._draw_minimap(surf, canvas, model, s, xs, ys, hp) if ui.fit or self.manual else None
        return DrawInfo(T, hits, canvas, drawn, minimap=minimap)

    def _camera_transform(self, canvas: pygame.Rect) -> Transform:
        assert self.camera is not None, "the camera is placed before it is used"
        x, y, log_scale = self.camera
        s = math.exp(log_scale)
        return Transform(s, canvas.x + canvas.w / 2 - x * s, canvas.y + canvas.h / 2 - y * s)

    def _apply_camera_ops(self, ui: Controller, canvas: pygame.Rect) -> None:
        """Zoom at a point (keeping the cell under it in place), pan, centre: the camera turns manual."""
        ops, ui.camera_ops = ui.camera_ops, []
        if self.camera is None:
            return
        for op in ops:
            cam = self.camera
            if op.kind == "zoom":
                wx, wy = self._camera_transform(canvas).to_world(op.x, op.y)
                cam[2] = math.log(clamp(math.exp(cam[2]) * op.factor, MIN_SCALE, MAX_SCALE))
                s = math.exp(cam[2])
                cam[0] = wx - (op.x - canvas.x - canvas.w / 2) / s
                cam[1] = wy - (op.y - canvas.y - canvas.h / 2) / s
            elif op.kind == "pan":
                s = math.exp(cam[2])
                cam[0] += op.x / s
                cam[1] += op.y / s
            elif op.kind == "centre":
                cam[0], cam[1] = op.x, op.y
            self.manual = True

    def _draw_map(self, surf: pygame.Surface, canvas: pygame.Rect, model: Model, T: Transform) -> None:
        s = T.s
        x0, y0 = T.to_screen(0, 0)
        x1, y1 = T.to_screen(model.width, model.height)
        area = pygame.Rect(round(x0), round(y0), round(x1 - x0), round(y1 - y0))
        if not area.contains(canvas):
            surf.fill(BG, canvas)
        surf.fill(MAP_BG, area.clip(canvas))
        step = 10 if s * 10 >= 14 else 40
        top, bottom = max(canvas.top, y0), min(canvas.bottom, y1)
        left, right = max(canvas.left, x0), min(canvas.right, x1)
        for g in range(step, max(model.width, model.height), step):
            color = blend((255, 255, 255), 0.07 if g % 40 == 0 else 0.035, MAP_BG)
            if g < model.width:
                x = round(T.ox + g * s)
                if canvas.left <= x <= canvas.right:
                    pygame.draw.line(surf, color, (x, top), (x, bottom))
            if g < model.height:
                y = round(T.oy + g * s)
                if canvas.top <= y <= canvas.bottom:
                    pygame.draw.line(surf, color, (left, y), (right, y))
        pygame.draw.rect(surf, blend((255, 255, 255), 0.25, MAP_BG), area, 2)

    def _draw_minimap(self, surf: pygame.Surface, canvas: pygame.Rect, model: Model, s: float,
                      xs: list[float], ys: list[float], hp: list[int]) -> tuple[float, float, float, float, float] | None:
        assert self.camera is not None, "the camera is placed before the minimap is drawn"
        w, h = canvas.w, canvas.h
        cx, cy = self.camera[0], self.camera[1]
        view = (cx - w / 2 / s, cy - h / 2 / s, cx + w / 2 / s, cy + h / 2 / s)
        if view[0] <= 0 and view[1] <= 0 and view[2] >= model.width and view[3] >= model.height:
            return None
        size = clamp(min(w, h) * 0.16, 70, 130)
        mw = size * min(1.0, model.width / model.height)
        mh = size * min(1.0, model.height / model.width)
        mx = canvas.right - mw - 12
        my = canvas.bottom - mh - 12
        k = mw / model.width
        box = pygame.Rect(round(mx - 1), round(my - 1), round(mw + 2), round(mh + 2))
        surf.fill((10, 13, 18), box)
        pygame.draw.rect(surf, blend((255, 255, 255), 0.3, BG), box, 1)
        for i in range(len(xs)):
            if hp[i] > 0:
                surf.fill(TEAM_COLORS[model.units[i].team], (round(mx + xs[i] * k - 1), round(my + ys[i] * k - 1), 2, 2))
        clip = surf.get_clip()
        surf.set_clip(box.clip(canvas))
        pygame.draw.rect(surf, blend((255, 255, 255), 0.8, BG),
                         (round(mx + view[0] * k), round(my + view[1] * k), round((view[2] - view[0]) * k), round((view[3] - view[1]) * k)), 1)
        surf.set_clip(clip)
        return (mx, my, mw, mh, k)
