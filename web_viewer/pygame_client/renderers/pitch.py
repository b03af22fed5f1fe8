"""The "pitch" view (web_viewer/static/draw_soccer.js): a fixed field with goals, players with
their ids and pass keys, the ball, the ball actions of the last ticks and the goal flash."""

from __future__ import annotations

from typing import Any

import pygame

from web_viewer.pygame_client.controller import Controller
from web_viewer.pygame_client.geometry import DrawInfo, Hit, Transform, blended_positions, controlled_player, soccer_radius, soccer_transform
from web_viewer.pygame_client.look import BG, CONTROLLED, PITCH, SELECT_YELLOW, TEAM_COLORS, Color, blend, clamp
from web_viewer.pygame_client.model import Model, Scene
from web_viewer.pygame_client.paint import Text, arrow, burst, circle, cross, dashed_circle

TRAIL_TICKS = 3
GOAL_FLASH_TICKS = 15


class PitchRenderer:
    """Draws the pitch view; keeps the field drawn once per window size."""

    def __init__(self, text: Text) -> None:
        self.text = text
        self._pitch_key: Any = None
        self._pitch_surface: pygame.Surface | None = None
        self._goal_key: Any = None
        self._goal_surface: pygame.Surface | None = None

    def draw(self, surf: pygame.Surface, canvas: pygame.Rect, scene: Scene, ui: Controller, dt: float = 1 / 60) -> DrawInfo:
        model, state = scene.drawn()
        width = model.width
        T = soccer_transform(model, canvas)
        s = T.s

        def sx(x: float) -> float:
            return T.ox + x * s

        def sy(y: float) -> float:
            return T.oy + y * s

        n = len(state["x"])
        xs, ys = blended_positions(scene, 2)
        tick = scene.tick
        surf.blit(self._pitch(model, canvas, T), canvas.topleft)

        scorer: Any = None
        flash_age: int | None = None
        for t, events in scene.recent:
            for e in events:
                if e.get("type") == "goal":
                    scorer, flash_age = e.get("team"), tick - int(e.get("tick", t))
        flashing = flash_age is not None and flash_age < GOAL_FLASH_TICKS
        fade = 1 - flash_age / GOAL_FLASH_TICKS if flash_age is not None and flashing else 0.0
        if flashing:  # the goal mouth scored into lights up
            self._goal_mouth(surf, model, T, 1 if scorer == 0 else -1, blend((255, 220, 90), 0.25 + 0.6 * fade, BG))

        # Ball actions of the last ticks (across a kick-off, from where the players stood).
        kickoff = any(e.get("type") == "kickoff" for e in (scene.cur or {}).get("events") or [])
        prev_state = scene.prev["state"] if scene.prev else state

        def start(uid: int) -> tuple[float, float]:
            if kickoff:
                return sx(prev_state["x"][uid] + 0.5), sy(prev_state["y"][uid] + 0.5)
            return sx(xs[uid]), sy(ys[uid])

        for t, events in scene.recent:
            age = tick - t
            if age >= TRAIL_TICKS:
                continue
            alpha = 0.95 if age == 0 else 0.35 / age
            for e in events:
                uid = e.get("unit")
                if not isinstance(uid, int) or not 0 <= uid < n:
                    continue
                rgb = (150, 205, 255) if e.get("team") == 0 else (255, 175, 165)
                color = blend(rgb, alpha, PITCH[0])
                kind = e.get("type")
                if kind in ("pass", "interception"):
                    to = e.get("to") if kind == "pass" else e.get("by")
                    if not isinstance(to, int) or not 0 <= to < n:
                        continue
                    p1 = start(to)
                    arrow(surf, start(uid), p1, color, 2, s * 0.25, (6, 4))
                    if kind == "interception":
                        cross(surf, p1[0], p1[1], s * 0.22, blend((255, 230, 120), alpha, PITCH[0]), 3)
                elif kind == "shot":
                    p0 = start(uid)
                    result = e.get("result")
                    by = e.get("by")
                    if result == "blocked" and isinstance(by, int) and 0 <= by < n:
                        p1 = start(by)
                    else:
                        goal = result == "goal"
                        p1 = (sx(width + (0.6 if goal else 0)) if e.get("team") == 0 else sx(-0.6 if goal else 0), p0[1])
                    shot_color = blend((255, 220, 90), alpha, PITCH[0]) if result == "goal" else color
                    arrow(surf, p0, p1, shot_color, 3, s * 0.35, (4, 4) if result == "out_of_range" else ())
                    if result != "goal" and result:
                        self.text.draw(surf, str(result).replace("_", " "), 12, blend((255, 255, 255), alpha, PITCH[0]),
                                       (p1[0], p1[1] - s * 0.45), "center")
                elif kind in ("tackle", "steal") and age == 0:
                    target = e.get("target") if kind == "tackle" else e.get("from")
                    if isinstance(target, int) and 0 <= target < n:
                        p1 = start(target)
                        burst(surf, p1[0], p1[1], s * 0.5, blend((255, 230, 120), alpha, PITCH[0]))

        # Players, with their ids; a player's own team also shows its pass keys (1..N) and the
        # controlled player's marker.
        seat = scene.side
        me = controlled_player(model, state, seat, ui.chosen) if seat is not None else None
        team = sorted(model.team_units(seat)) if seat is not None else []
        r = soccer_radius(s)
        hits: list[Hit] = []
        holder = state.get("ball_holder")
        for i in range(n):
            u = model.units[i]
            x, y = sx(xs[i]), sy(ys[i])
            hits.append(Hit(i, x, y, r))
            circle(surf, TEAM_COLORS[u.team], (x, y), r)
            circle(surf, blend((0, 0, 0), 0.55, TEAM_COLORS[u.team]), (x, y), r, 2)
            if i == holder:
                circle(surf, blend((255, 255, 255), 0.85, PITCH[0]), (x, y), r + 3, 2)
            if i == ui.inspect and seat is None:
                dashed_circle(surf, SELECT_YELLOW, (x, y), r + 7, 5, 3)
            self.text.draw(surf, str(i), round(r * 0.95), BG, (x, y + 1), "center")
            if seat is not None and u.team == seat:
                if i == me:
                    circle(surf, CONTROLLED, (x, y), r + 5.5, 3)
                    half = clamp(r * 0.45, 5, 14)
                    top = y - r - 9
                    pygame.draw.polygon(surf, CONTROLLED, [(x, top), (x - half, top - half * 1.3), (x + half, top - half * 1.3)])
                side = -1 if u.team == 0 else 1
                self._keycap(surf, str(team.index(i) + 1), x + side * r * 0.8, y + r * 0.8, clamp(r * 0.55, 11, 18), i == me)

        # The ball: at its holder, gliding from the previous holder on a pass.
        if isinstance(holder, int) and 0 <= holder < n:
            side = 1 if model.units[holder].team == 0 else -1
            bx, by = xs[holder] + side * 0.3, ys[holder] + 0.25
            prev_holder = scene.prev["state"].get("ball_holder") if scene.prev else None
            a = 1.0 if kickoff else scene.alpha
            if scene.prev and a < 1 and isinstance(prev_holder, int) and prev_holder != holder and 0 <= prev_holder < n:
                pside = 1 if model.units[prev_holder].team == 0 else -1
                bpx = scene.prev["state"]["x"][prev_holder] + 0.5 + pside * 0.3
                bpy = scene.prev["state"]["y"][prev_holder] + 0.75
                bx, by = bpx + (bx - bpx) * a, bpy + (by - bpy) * a
            br = clamp(s * 0.15, 3, 14)
            circle(surf, (255, 255, 255), (sx(bx), sy(by)), br)
            circle(surf, (17, 17, 17), (sx(bx), sy(by)), br, 2)

        if flashing:
            # A tint of the scoring side's colour: dst * (1 - a) + colour * a, in two blend fills.
            a = 0.18 * fade
            color = TEAM_COLORS[scorer] if scorer in (0, 1) else (255, 255, 255)
            keep = round(255 * (1 - a))
            surf.fill((keep, keep, keep), canvas, special_flags=pygame.BLEND_RGB_MULT)
            surf.fill(tuple(round(c * a) for c in color), canvas, special_flags=pygame.BLEND_RGB_ADD)
            text = self._goal_text(round(clamp(canvas.h * 0.16, 28, 120)), scorer)
            text.set_alpha(round(255 * fade))
            surf.blit(text, text.get_rect(center=(canvas.centerx, canvas.y + canvas.h * 0.2)))
        return DrawInfo(T, hits, canvas, n)

    def _keycap(self, surf: pygame.Surface, text: str, x: float, y: float, size: float, bright: bool) -> None:
        """A player's pass key: a small key cap at its lower side (draw_soccer.js keycap)."""
        w = h = size * 1.15
        rect = pygame.Rect(round(x - w / 2), round(y - h / 2 + size * 0.2), round(w), round(h))
        pygame.draw.rect(surf, CONTROLLED if bright else (244, 241, 222), rect, border_radius=max(1, round(size * 0.22)))
        pygame.draw.rect(surf, (40, 40, 36), rect, 1, border_radius=max(1, round(size * 0.22)))
        self.text.draw(surf, text, round(size * 0.85), BG, (rect.centerx, rect.centery + 1), "center")

    def _pitch(self, model: Model, canvas: pygame.Rect, T: Transform) -> pygame.Surface:
        """The field without players, drawn once per window size (narrow fills are slow in SDL)."""
        key = (id(model), canvas.size)
        if self._pitch_key == key and self._pitch_surface is not None:
            return self._pitch_surface
        layer = pygame.Surface(canvas.size)
        layer.fill(BG)
        L = Transform(T.s, T.ox - canvas.x, T.oy - canvas.y)
        s, width, height = L.s, model.width, model.height

        def sx(x: float) -> float:
            return L.ox + x * s

        def sy(y: float) -> float:
            return L.oy + y * s

        for x in range(width):
            x0, x1 = round(sx(x)), round(sx(x + 1))
            layer.fill(PITCH[(x // 2) % 2], (x0, round(sy(0)), x1 - x0, round(height * s)))
        grid = blend((255, 255, 255), 0.07, PITCH[0])
        for x in range(1, width):
            pygame.draw.line(layer, grid, (round(sx(x)), sy(0)), (round(sx(x)), sy(height)))
        for y in range(1, height):
            pygame.draw.line(layer, grid, (sx(0), round(sy(y))), (sx(width), round(sy(y))))
        line = blend((255, 255, 255), 0.55, PITCH[0])
        pygame.draw.rect(layer, line, (round(sx(0)), round(sy(0)), round(width * s), round(height * s)), 2)
        pygame.draw.line(layer, line, (sx(width / 2), sy(0)), (sx(width / 2), sy(height)), 2)
        pygame.draw.aacircle(layer, line, (sx(width / 2), sy(height / 2)), min(height / 4, width / 6) * s, 2)
        # Goal mouths: west is team 0's (it attacks east), east is team 1's.
        for side in (-1, 1):
            self._goal_mouth(layer, model, L, side, blend((255, 255, 255), 0.08, BG))
        self._pitch_key, self._pitch_surface = key, layer.convert() if pygame.display.get_surface() else layer
        return self._pitch_surface

    @staticmethod
    def _goal_mouth(surf: pygame.Surface, model: Model, T: Transform, side: int, fill: Color) -> None:
        s = T.s
        g0, g1 = model.goal_rows
        defender = 0 if side < 0 else 1
        gx = T.ox + (-0.9 if side < 0 else model.width) * s
        gy = T.oy + g0 * s
        gw, gh = 0.9 * s, (g1 - g0 + 1) * s
        surf.fill(fill, (round(gx), round(gy), round(gw), round(gh)))
        net = blend((255, 255, 255), 0.15, fill)
        for k in range(1, (g1 - g0 + 1) * 3):
            yy = round(gy + k * s / 3)
            pygame.draw.line(surf, net, (gx, yy), (gx + gw, yy))
        line_x = gx + gw if side < 0 else gx
        back_x = gx if side < 0 else gx + gw
        pygame.draw.lines(surf, TEAM_COLORS[defender], False, [(line_x, gy), (back_x, gy), (back_x, gy + gh), (line_x, gy + gh)], 3)

    def _goal_text(self, px: int, team: Any) -> pygame.Surface:
        key = (px, team)
        if self._goal_key != key or self._goal_surface is None:
            color = TEAM_COLORS[team] if team in (0, 1) else (255, 255, 255)
            shadow = self.text.font(px).render("GOAL!", True, (0, 0, 0))
            front = self.text.font(px).render("GOAL!", True, color)
            layer = pygame.Surface((front.get_width() + 8, front.get_height() + 8), pygame.SRCALPHA)
            shadow.set_alpha(150)
            for dx, dy in ((-3, 0), (3, 0), (0, -3), (0, 3), (-2, -2), (2, 2), (-2, 2), (2, -2)):
                layer.blit(shadow, (4 + dx, 4 + dy))
            layer.blit(front, (4, 4))
            self._goal_key, self._goal_surface = key, layer
        return self._goal_surface
