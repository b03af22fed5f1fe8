"""`arena play` and ``python -m web_viewer.pygame_client REPLAY``: a pygame-ce window to play
against agents or to watch, locally, on a server or from a replay file.

The window draws what the browser view draws (web_viewer/static/draw_*.js, hud.js: the same
colours, glyphs and HUD layout) and takes the same commands as a human seat (docs/live-protocol.md,
"Playing"; ai/human.py).  Its layers, each testable on its own (the import contract in
pyproject.toml keeps them pointing down):

- `app`: `Renderer` (a view's renderer, then the HUD) and `Client`, the window; `play_*` open one;
- `hud`: the top bar, side panel, win-probability bar, end-of-match summary and overlays;
- `hud_model`: what the bar and the summary show, as plain data;
- `renderers`: one per kit `view` ("squads", "pitch") and the generic scene renderer;
- `controller`: pygame events -> protocol commands, with the UI state (selection, groups, ...);
- `paint`: cached text and drawing primitives;
- `sources`: where frames come from (`LocalSource`, `RemoteSource`, `ReplaySource`);
- `geometry`: the window's layout, world <-> pixel transforms and glyph hit-testing;
- `model`: the match's `Model` (header + kit client model), the `FrameSink` store and `Scene`;
- `look`: the colours and CSS colour parsing both clients share.

`Client.step()` handles the pending events and draws one frame; `run()` loops at 60 fps until Esc,
the window closing, `max_frames` or an `until(client)` hook.
"""

from __future__ import annotations

import os

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

from web_viewer.pygame_client.app import Client, Renderer, play_local, play_remote, play_replay  # noqa: E402
from web_viewer.pygame_client.controller import Controller, InputContext  # noqa: E402
from web_viewer.pygame_client.geometry import DrawInfo, Hit, Transform, layout  # noqa: E402
from web_viewer.pygame_client.model import FrameSink, Model, Scene, describe_events  # noqa: E402
from web_viewer.pygame_client.sources import LocalSource, RemoteSource, ReplaySource, websocket_url  # noqa: E402

__all__ = ["Client", "Controller", "DrawInfo", "FrameSink", "Hit", "InputContext", "LocalSource", "Model",
           "RemoteSource", "Renderer", "ReplaySource", "Scene", "Transform", "describe_events", "layout",
           "play_local", "play_remote", "play_replay", "websocket_url"]
