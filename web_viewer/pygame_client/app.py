"""The window: `Renderer` draws a frame (the view's renderer, then the HUD) and `Client` ties a
source, the controller and the renderer together; `play_local`, `play_remote` and `play_replay`
open one."""

from __future__ import annotations

import os
import re
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import pygame

from arena.games.base import ArenaError
from web_viewer.pygame_client.controller import Controller, InputContext
from web_viewer.pygame_client.geometry import DrawInfo, hits_from_state, layout
from web_viewer.pygame_client.hud import Hud
from web_viewer.pygame_client.look import BAD, BG, MUTED
from web_viewer.pygame_client.model import FrameSink, Scene
from web_viewer.pygame_client.paint import Text
from web_viewer.pygame_client.renderers import ViewRenderer, make_renderer, renderer_key
from web_viewer.pygame_client.sources import LocalSource, RemoteSource, ReplaySource


class Renderer:
    """Draws a `Scene` and the controller's UI state onto a Surface, like the browser view: the
    canvas by the renderer of the match's view, then the overlays and the HUD."""

    def __init__(self) -> None:
        self.text = Text()
        self.hud = Hud(self.text)
        self.views: dict[str, ViewRenderer] = {}
        """The view renderers made so far, by `renderer_key` (each keeps its camera or field)."""

    def view(self, key: str) -> ViewRenderer:
        renderer = self.views.get(key)
        if renderer is None:
            renderer = self.views[key] = make_renderer(key, self.text)
        return renderer

    def draw(self, surf: pygame.Surface, scene: Scene, ui: Controller, dt: float = 1 / 60) -> DrawInfo:
        start = time.perf_counter()
        w, h = surf.get_size()
        lay = layout(w, h)
        info = DrawInfo(None, [], lay.canvas)
        model = scene.model
        if model is not None and scene.cur is not None:
            surf.set_clip(lay.canvas)
            key = renderer_key(model)
            if key is not None:
                info = self.view(key).draw(surf, lay.canvas, scene, ui, dt)
            self.hud.draw_overlays(surf, lay.canvas, scene, ui)
            surf.set_clip(None)
        else:
            surf.fill(BG, lay.canvas)
            message = scene.error or ("waiting for the match…" if model is None else "waiting for the first frame…")
            self.text.draw(surf, message, 15, BAD if scene.error else MUTED, lay.canvas.center, "center")
        self.hud.draw_top(surf, lay.top, scene)
        if lay.panel.w:
            self.hud.draw_panel(surf, lay.panel, scene, ui)
        self.hud.draw_bottom(surf, lay.bottom, scene)
        info.render_ms = (time.perf_counter() - start) * 1000
        return info


class Client:
    """The window: `step()` handles pending events and draws one frame; `run()` loops."""

    def __init__(self, source: Any, *, size: tuple[int, int] = (1280, 800), fps: float = 60,
                 title: str = "Arena", surface: pygame.Surface | None = None):
        pygame.display.init()
        pygame.font.init()
        if surface is None:
            surface = pygame.display.set_mode(size, pygame.RESIZABLE)
            pygame.display.set_caption(title)
            self._own_display = True
        else:
            self._own_display = False
        self.screen = surface
        self.source = source
        self.sink: FrameSink = source.sink
        self.controller = Controller()
        self.renderer = Renderer()
        self.clock = pygame.time.Clock()
        self.fps = fps
        self.frames = 0
        self.sent: deque[dict[str, Any]] = deque(maxlen=1000)
        """The commands sent, newest last (for tests and debugging)."""
        self.render_ms: deque[float] = deque(maxlen=600)
        w, h = surface.get_size()
        self.info = DrawInfo(None, [], layout(w, h).canvas)
        self.scene: Scene | None = None
        self._last = time.perf_counter()
        self._note_seq = 0
        self._status = ""

    @property
    def side(self) -> int | None:
        return self.source.side if getattr(self.source, "mode", "play") == "play" else None

    def context(self, scene: Scene) -> InputContext:
        hits = self.info.hits
        if not hits and scene.model is not None and scene.state is not None and self.info.transform is not None:
            hits = hits_from_state(scene.model, scene.state, self.info.transform)
        return InputContext(scene.model, scene.state, self.info.transform, hits, self.info.canvas, self.side, scene.paused,
                            self.info.minimap)

    def _send(self, commands: list[dict[str, Any]]) -> None:
        for command in commands:
            self.sent.append(command)
            self.source.send(command)

    def step(self) -> bool:
        """One frame; False once the window should close."""
        if self._own_display:
            self.screen = pygame.display.get_surface() or self.screen
        self.source.poll()
        scene = self.sink.scene()
        scene.side = self.side
        ctx = self.context(scene)
        if scene.note_seq != self._note_seq:  # a server error message: a toast
            self._note_seq = scene.note_seq
            if scene.note:
                self.controller.toast(f"server: {scene.note}")
        if scene.status == "live" and self._status == "reconnecting":
            self._send(self.controller.resync(ctx))
        self._status = scene.status
        for event in pygame.event.get():
            self._send(self.controller.handle(event, ctx))
        if self.controller.quit:
            return False
        now = time.perf_counter()
        dt, self._last = now - self._last, now
        self.scene = scene
        self.info = self.renderer.draw(self.screen, scene, self.controller, dt)
        self.render_ms.append(self.info.render_ms)
        if self._own_display:
            pygame.display.flip()
        self.frames += 1
        if self.fps:
            self.clock.tick(self.fps)
        return True

    def run(self, max_frames: int | None = None, until: Callable[[Client], bool] | None = None) -> None:
        while self.step():
            if max_frames is not None and self.frames >= max_frames:
                return
            if until is not None and until(self):
                return

    def screenshot(self, path: str | os.PathLike[str]) -> None:
        pygame.image.save(self.screen, str(path))

    def close(self) -> None:
        if self._own_display:
            pygame.display.quit()


def _parse_size(size: str | tuple[int, int]) -> tuple[int, int]:
    if isinstance(size, tuple):
        return size
    m = re.fullmatch(r"\s*(\d{2,5})\s*[xX]\s*(\d{2,5})\s*", size)
    if not m:
        raise ArenaError(f"--size is WIDTHxHEIGHT, got {size!r}")
    return int(m.group(1)), int(m.group(2))


def play_local(game: str, scenario: str | None = None, vs: str = "scripted", *, side: int = 0,
               ticks_per_second: float | None = None, assist: str = "scripted", name: str = "human",
               seed: int | None = None, replay_dir: str | os.PathLike[str] | None = "runs/replays",
               size: str | tuple[int, int] = (1280, 800), fps: float = 60, max_frames: int | None = None,
               until: Callable[[Client], bool] | None = None) -> dict[str, Any] | None:
    """Play a local match in a window; returns the result (with ``"replay"``), None if it never ran."""
    source = LocalSource.create(game, scenario, vs, side=side, ticks_per_second=ticks_per_second, assist=assist,
                                name=name, seed=seed, replay_dir=replay_dir)
    client = Client(source, size=_parse_size(size), fps=fps, title=f"Arena · {game} {scenario or ''} · you vs {vs}")
    source.start()
    try:
        client.run(max_frames=max_frames, until=until)
    finally:
        source.close("human quit")
        client.close()
    if source.exception is not None:
        raise source.exception
    return source.result


def play_remote(url: str, *, size: str | tuple[int, int] = (1280, 800), fps: float = 60,
                max_frames: int | None = None, until: Callable[[Client], bool] | None = None) -> tuple[dict[str, Any] | None, str | None]:
    """Join a server seat (or watch) in a window; returns (the result if the match ended, the last error)."""
    source = RemoteSource(url)
    client = Client(source, size=_parse_size(size), fps=fps, title=f"Arena · {source.mode} · {url}")
    return _run_window(source, client, max_frames, until)


def play_replay(path: str | os.PathLike[str], *, speed: float = 1.0, size: str | tuple[int, int] = (1280, 800),
                fps: float = 60, max_frames: int | None = None,
                until: Callable[[Client], bool] | None = None) -> tuple[dict[str, Any] | None, str | None]:
    """Watch a replay file in a window; returns (its result once played to the end, the error if
    the file went bad while playing).  A missing or unreadable file is a `ReplayError` first."""
    window = _parse_size(size)
    source = ReplaySource(path, speed=speed)
    client = Client(source, size=window, fps=fps, title=f"Arena · replay · {os.path.basename(str(path))}")
    return _run_window(source, client, max_frames, until)


def _run_window(source: RemoteSource | ReplaySource, client: Client, max_frames: int | None,
                until: Callable[[Client], bool] | None) -> tuple[dict[str, Any] | None, str | None]:
    """Run a window on a threaded source until it is closed; (the result, the source's last error)."""
    source.start()
    try:
        client.run(max_frames=max_frames, until=until)
    finally:
        source.close()
        client.close()
    return source.result, source.sink.error
