"""The generic renderer: a kit's scene description (arena/games/kit.py, "Scenes") as a grid,
rects and units as discs (web_viewer/static/draw_scene.js), for a game without a view of its own."""

from __future__ import annotations

import pygame

from web_viewer.pygame_client.controller import Controller
from web_viewer.pygame_client.geometry import DrawInfo, Hit, Transform
from web_viewer.pygame_client.look import BG, MUTED, SELECT_YELLOW, TEAM_COLORS, TEXT, blend, clamp, css_rgb, css_rgba
from web_viewer.pygame_client.model import Scene
from web_viewer.pygame_client.paint import Text, circle, cross, dashed_circle

SCENE_MARGIN_CELLS = 0.6


def _blend_fields(scene: Scene, x_field: str, y_field: str) -> tuple[list[float], list[float]]:
    """Cell centres of the units of a generic scene, blended from the previous frame (a jump of
    more than one cell snaps), as draw_scene.js does."""
    assert scene.cur is not None, "a scene is drawn from a frame"
    cur = scene.cur["state"]
    xs, ys = cur.get(x_field) or [], cur.get(y_field) or []
    prev = scene.prev["state"] if scene.prev else None
    a = scene.alpha
    px, py = (prev.get(x_field), prev.get(y_field)) if prev else (None, None)
    if not px or not py or a >= 1 or len(px) != len(xs):
        return [x + 0.5 for x in xs], [y + 0.5 for y in ys]
    out_x, out_y = [], []
    for x, y, x0, y0 in zip(xs, ys, px, py):
        if abs(x - x0) + abs(y - y0) <= 1:
            x, y = x0 + (x - x0) * a, y0 + (y - y0) * a
        out_x.append(x + 0.5)
        out_y.append(y + 0.5)
    return out_x, out_y


class SceneRenderer:
    """Draws any game whose kit describes a scene."""

    def __init__(self, text: Text) -> None:
        self.text = text

    def draw(self, surf: pygame.Surface, canvas: pygame.Rect, scene: Scene, ui: Controller, dt: float = 1 / 60) -> DrawInfo:
        """The kit's scene description (arena/games/kit.py, "Scenes"): grid, rects, units as discs."""
        model, state = scene.model, scene.state
        assert model is not None and state is not None, "draw is called with a model and a frame"
        spec = model.kit["scene"]
        fields = spec["units"]
        width, height = max(1, int(spec.get("width") or 1)), max(1, int(spec.get("height") or 1))
        margin = SCENE_MARGIN_CELLS
        s = min(canvas.w / (width + 2 * margin), canvas.h / (height + 2 * margin))
        T = Transform(s, canvas.x + canvas.w / 2 - width / 2 * s, canvas.y + canvas.h / 2 - height / 2 * s)
        surf.fill(BG, canvas)
        field = pygame.Rect(round(T.ox), round(T.oy), round(width * s), round(height * s))
        surf.fill(css_rgb(spec.get("ground"), BG), field)
        for rect in spec.get("rects") or []:
            area = pygame.Rect(round(T.ox + rect["x"] * s), round(T.oy + rect["y"] * s), round(rect["w"] * s), round(rect["h"] * s))
            rgb, alpha = css_rgba(rect.get("color"))
            surf.fill(blend(rgb, alpha, css_rgb(spec.get("ground"), BG)), area)
        grid = blend((255, 255, 255), 0.08, css_rgb(spec.get("ground"), BG))
        for x in range(1, width):
            pygame.draw.line(surf, grid, (round(T.ox + x * s), field.top), (round(T.ox + x * s), field.bottom))
        for y in range(1, height):
            pygame.draw.line(surf, grid, (field.left, round(T.oy + y * s)), (field.right, round(T.oy + y * s)))
        pygame.draw.rect(surf, blend((255, 255, 255), 0.45, BG), field, 2)
        for rect in spec.get("rects") or []:
            if rect.get("label"):
                center = (T.ox + (rect["x"] + rect["w"] / 2) * s, T.oy + (rect["y"] + rect["h"] / 2) * s)
                self.text.draw(surf, str(rect["label"]), round(clamp(s * 0.4, 10, 22)), MUTED, center, "center")

        xs, ys = (list(v) for v in _blend_fields(scene, fields["x"], fields["y"]))
        alive = state.get(fields["alive"]) if fields.get("alive") else None
        marker = state.get(fields["marker"]) if fields.get("marker") else None
        marked = set(marker) if isinstance(marker, list) else ({marker} if isinstance(marker, int) else set())
        r = clamp(s * 0.36, 5, 40)
        hits: list[Hit] = []
        for i, (cx, cy) in enumerate(zip(xs, ys)):
            team = model.units[i].team if i < len(model.units) else 0
            color = TEAM_COLORS[team] if team in (0, 1) else TEXT
            px, py = T.to_screen(cx, cy)
            hits.append(Hit(i, px, py, r))
            if alive is not None and not alive[i]:
                faint = blend(color, 0.45, css_rgb(spec.get("ground"), BG))
                circle(surf, faint, (px, py), r * 0.8, 2)
                cross(surf, px, py, r * 0.5, faint, 2)
            else:
                circle(surf, color, (px, py), r)
                circle(surf, blend((0, 0, 0), 0.55, color), (px, py), r, 2)
                index = model.units[i].index if i < len(model.units) else i
                self.text.draw(surf, str(index + 1), round(r * 0.95), BG, (px, py + 1), "center")
            if i in marked:
                circle(surf, (230, 230, 230), (px, py), r + 3, 2)
            if i == ui.inspect:
                dashed_circle(surf, SELECT_YELLOW, (px, py), r + 7, 5, 3)
        return DrawInfo(T, hits, canvas, len(hits))

