"""The look both clients share (web_viewer/static/style.css, common.js): colours, the window's
bars, and CSS colours read from a kit's scene.  No pygame here: every layer may use it."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

BG = (11, 14, 19)
MAP_BG = (20, 26, 34)
BAR_BG = (15, 19, 26)
PANEL_2 = (24, 30, 40)
BORDER = (35, 43, 55)
FEED_RULE = (23, 29, 38)
TEXT = (217, 222, 230)
MUTED = (131, 144, 162)
ACCENT = (77, 163, 255)
GOOD = (95, 208, 104)
WARN = (242, 193, 78)
BAD = (242, 95, 76)
GOLD = (255, 224, 138)
SELECT_YELLOW = (255, 224, 102)
SELECTED = (109, 255, 138)
CONTROLLED = (157, 255, 106)
TEAM_COLORS = ((77, 163, 255), (255, 94, 91))
TEAM_NAMES = ("blue", "red")
PITCH = ((26, 64, 41), (23, 58, 38))

Color = tuple[int, int, int]


def clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def blend(color: Sequence[int], alpha: float, under: Sequence[int]) -> Color:
    """`color` at opacity `alpha` over the opaque colour `under` (the canvas's rgba(...) colours)."""
    a = clamp(alpha, 0.0, 1.0)
    return (round(under[0] + (color[0] - under[0]) * a), round(under[1] + (color[1] - under[1]) * a),
            round(under[2] + (color[2] - under[2]) * a))


def css_rgba(text: Any) -> tuple[Color, float]:
    """A kit's CSS colour (``rgba(r,g,b,a)``, ``rgb(r,g,b)`` or ``#rrggbb``) as rgb and alpha;
    grey for anything else."""
    if isinstance(text, str):
        value = text.strip()
        if value.startswith("#") and len(value) == 7:
            try:
                return (int(value[1:3], 16), int(value[3:5], 16), int(value[5:7], 16)), 1.0
            except ValueError:
                pass
        elif value.startswith(("rgba(", "rgb(")) and value.endswith(")"):
            try:
                parts = [float(p) for p in value[value.index("(") + 1:-1].split(",")]
            except ValueError:
                parts = []
            if len(parts) in (3, 4):
                rgb = tuple(int(clamp(round(c), 0, 255)) for c in parts[:3])
                return (rgb[0], rgb[1], rgb[2]), clamp(parts[3], 0.0, 1.0) if len(parts) == 4 else 1.0
    return (128, 128, 128), 1.0


def css_rgb(text: Any, under: Sequence[int]) -> Color:
    """A kit's CSS colour blended over `under` by its alpha."""
    rgb, alpha = css_rgba(text)
    return blend(rgb, alpha, under)

