"""One renderer per kit `view` (web_viewer/static/draw_rts.js, draw_soccer.js), and the generic
scene renderer for a game whose kit describes a scene instead (draw_scene.js).

A renderer draws a frame into the window's canvas and returns a `DrawInfo` (the transform and the
glyphs drawn) for the controller; it keeps its own state between frames (a camera, a cached field).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import pygame

from web_viewer.pygame_client.controller import Controller
from web_viewer.pygame_client.geometry import DrawInfo
from web_viewer.pygame_client.model import Model, Scene
from web_viewer.pygame_client.paint import Text
from web_viewer.pygame_client.renderers.pitch import PitchRenderer
from web_viewer.pygame_client.renderers.scene import SceneRenderer
from web_viewer.pygame_client.renderers.squads import SquadsRenderer


class ViewRenderer(Protocol):
    def draw(self, surf: pygame.Surface, canvas: pygame.Rect, scene: Scene, ui: Controller,
             dt: float = 1 / 60) -> DrawInfo: ...


VIEWS: dict[str, Callable[[Text], ViewRenderer]] = {"squads": SquadsRenderer, "pitch": PitchRenderer}
"""The renderers of the kits' named views."""


def renderer_key(model: Model) -> str | None:
    """Which renderer draws `model`'s frames: its kit's view, else the generic scene, else none."""
    if model.view in VIEWS:
        return model.view
    return "scene" if model.kit.get("scene") else None


def make_renderer(key: str, text: Text) -> ViewRenderer:
    """A new renderer for `key` (a value of `renderer_key`)."""
    return SceneRenderer(text) if key == "scene" else VIEWS[key](text)


__all__ = ["VIEWS", "PitchRenderer", "SceneRenderer", "SquadsRenderer", "ViewRenderer", "make_renderer", "renderer_key"]
