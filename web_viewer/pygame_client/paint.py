"""Drawing primitives the views and the HUD share: cached text and the canvas shapes of the
browser's renderers (dashed circles and lines, arrows, crosses, bursts)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import pygame


ARROWS = str.maketrans({"→": "->", "←": "<-"})
"""The default font has no arrows, which the kits' words use (the browser draws them)."""


class Text:
    """Fonts and rendered strings, cached (pygame-ce's default font; no external assets)."""

    def __init__(self) -> None:
        self._fonts: dict[int, pygame.font.Font] = {}
        self._cache: dict[tuple[str, int, tuple[int, ...]], pygame.Surface] = {}
        self._fits: dict[tuple[str, int, int], str] = {}

    def font(self, px: int) -> pygame.font.Font:
        px = max(6, int(px))
        font = self._fonts.get(px)
        if font is None:
            font = self._fonts[px] = pygame.font.Font(None, round(px * 1.32))
        return font

    def render(self, text: str, px: int, color: Sequence[int]) -> pygame.Surface:
        key = (text, int(px), tuple(color))
        surf = self._cache.get(key)
        if surf is None:
            if len(self._cache) > 4000:
                self._cache.clear()
            surf = self._cache[key] = self.font(px).render(text.translate(ARROWS), True, key[2])
        return surf

    def draw(self, target: pygame.Surface, text: str, px: int, color: Sequence[int], pos: tuple[float, float],
             anchor: str = "topleft") -> pygame.Rect:
        surf = self.render(text, px, color)
        rect = surf.get_rect(**{anchor: (round(pos[0]), round(pos[1]))})
        target.blit(surf, rect)
        return rect

    def width(self, text: str, px: int) -> int:
        return self.font(px).size(text.translate(ARROWS))[0]

    def fit(self, text: str, px: int, room: int) -> str:
        """`text`, cut with an ellipsis to fit `room` px."""
        key = (text, px, room)
        fitted = self._fits.get(key)
        if fitted is None:
            fitted = text
            while fitted and self.width(fitted, px) > room:
                fitted = fitted[:-2] + "…" if len(fitted) > 2 else ""
            if len(self._fits) > 500:
                self._fits.clear()
            self._fits[key] = fitted
        return fitted


def circle(surf: pygame.Surface, color: Sequence[int], center: tuple[float, float], r: float, width: int = 0) -> None:
    """A disc (antialiased), or a ring `width` px wide."""
    if width == 0:
        pygame.draw.aacircle(surf, color, center, r)
    else:
        pygame.draw.circle(surf, color, (round(center[0]), round(center[1])), round(r), width)


def dashed_circle(surf: pygame.Surface, color: Sequence[int], center: tuple[float, float], r: float,
                  dash: float, width: int = 1) -> None:
    """A ring of dashes about `dash` px long."""
    if r < 2:
        return
    steps = max(8, int(2 * math.pi * r / dash))
    if steps % 2:
        steps += 1
    cx, cy = center
    for k in range(0, steps, 2):
        a0, a1 = 2 * math.pi * k / steps, 2 * math.pi * (k + 1) / steps
        pygame.draw.line(surf, color, (cx + r * math.cos(a0), cy + r * math.sin(a0)),
                         (cx + r * math.cos(a1), cy + r * math.sin(a1)), width)


def dashed_line(surf: pygame.Surface, color: Sequence[int], p0: tuple[float, float], p1: tuple[float, float],
                width: int, dash: Sequence[float]) -> None:
    """A line dashed by the on/off lengths of `dash` (solid when empty)."""
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    length = math.hypot(dx, dy)
    if length < 1:
        return
    if not dash:
        pygame.draw.line(surf, color, p0, p1, width)
        return
    ux, uy = dx / length, dy / length
    pos, on, k = 0.0, True, 0
    while pos < length:
        step = dash[k % len(dash)]
        end = min(length, pos + step)
        if on:
            pygame.draw.line(surf, color, (p0[0] + ux * pos, p0[1] + uy * pos), (p0[0] + ux * end, p0[1] + uy * end), width)
        pos, on, k = end, not on, k + 1


def arrow(surf: pygame.Surface, p0: tuple[float, float], p1: tuple[float, float], color: Sequence[int], width: int,
          head: float, dash: Sequence[float] = ()) -> None:
    """A line from `p0` with a filled head at `p1`."""
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    length = math.hypot(dx, dy)
    if length < 1:
        return
    ux, uy = dx / length, dy / length
    head = max(6.0, min(head, length * 0.5))
    dashed_line(surf, color, p0, (p1[0] - ux * head * 0.8, p1[1] - uy * head * 0.8), width, dash)
    pygame.draw.polygon(surf, color, [
        p1,
        (p1[0] - ux * head - uy * head * 0.55, p1[1] - uy * head + ux * head * 0.55),
        (p1[0] - ux * head + uy * head * 0.55, p1[1] - uy * head - ux * head * 0.55),
    ])


def cross(surf: pygame.Surface, x: float, y: float, r: float, color: Sequence[int], width: float) -> None:
    """An X of half-size `r` (a dead unit, an interception)."""
    w = max(1, round(width))
    pygame.draw.line(surf, color, (x - r, y - r), (x + r, y + r), w)
    pygame.draw.line(surf, color, (x + r, y - r), (x - r, y + r), w)


def burst(surf: pygame.Surface, x: float, y: float, r: float, color: Sequence[int]) -> None:
    """Eight short rays around a point (a tackle, a steal)."""
    for k in range(8):
        a = k * math.pi / 4
        pygame.draw.line(surf, color, (x + math.cos(a) * r * 0.9, y + math.sin(a) * r * 0.9),
                         (x + math.cos(a) * r * 1.4, y + math.sin(a) * r * 1.4), 2)
