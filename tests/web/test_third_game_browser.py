"""Grid tag (examples/games/tag, found on ARENA_GAME_PATH) in a real browser: the generic scene
renderer (web_viewer/static/draw_scene.js) draws its units, live and in a replay, in their team's
colours.  Without Chromium or Playwright it skips, unless CI=true."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from arena.games import list_games

GAMES = Path(__file__).resolve().parents[2] / "examples" / "games"
TEAM_RGB = {0: (77, 163, 255), 1: (255, 94, 91)}
pytestmark = pytest.mark.usefixtures("needs_a_browser")


@pytest.fixture(scope="module", autouse=True)
def tag_on_the_game_path() -> Iterator[None]:
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ARENA_GAME_PATH", str(GAMES))
        assert "tag" in {g.name for g in list_games()}
        yield


@pytest.fixture(scope="module")
def tag_server(tmp_path_factory) -> Iterator[Any]:
    from web_viewer.server import ServerOptions, start_in_thread

    from arena.matches import play_match
    from replays import ReplayWriter

    folder = tmp_path_factory.mktemp("tag-replays")
    play_match("tag", ("dash", "random"), scenario="3v3", seed=1, sinks=[ReplayWriter(folder, name="tag-fixture")])
    server = start_in_thread(ServerOptions(port=0, replay_dir=folder, write_replays=False))
    yield server
    server.stop()
    server.thread.join(10)


def _browser_page(browser: Any) -> Any:
    context = browser.new_context(viewport={"width": 1100, "height": 760})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.set_default_timeout(15_000)
    return context, page, errors


def _assert_units_painted(page: Any) -> None:
    """Every glyph the hook reports is painted in its team's colour on the canvas.  Glyphs, pixels
    and state are read in one script, so a live frame drawn in between cannot mix two ticks."""
    seen = page.evaluate("""() => {
      const glyphs = window.arenaView.glyphs;
      const ctx = document.getElementById('canvas').getContext('2d');
      const dpr = window.devicePixelRatio || 1;
      const colours = glyphs.map((g) => Array.from(ctx.getImageData(Math.round((g.x - g.r / 2) * dpr), Math.round(g.y * dpr), 1, 1).data.slice(0, 3)));
      return {glyphs, colours, alive: window.arenaView.lastState.alive};
    }""")
    assert len(seen["glyphs"]) == 6
    teams = [0, 0, 0, 1, 1, 1]
    for glyph, colour in zip(seen["glyphs"], seen["colours"]):
        if seen["alive"][glyph["id"]]:
            assert tuple(colour) == TEAM_RGB[teams[glyph["id"]]], (glyph, colour)


def test_the_browser_draws_tag_live_and_in_replay_with_the_generic_renderer(browser, tag_server):
    base = f"http://127.0.0.1:{tag_server.port}"
    live = tag_server.start_match("tag", "3v3", ("random", "random"), 5.0, seed=4)
    context, page, errors = _browser_page(browser)
    try:
        page.goto(base + f"/watch/{live.id}")
        page.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.unitsDrawn === 6")
        assert page.evaluate("window.arenaView.game") == "tag" and page.evaluate("window.arenaView.mode") == "live"
        assert page.evaluate("window.arenaView.error") is None
        page.evaluate("new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)))")
        _assert_units_painted(page)
        page.goto(base + "/replay/tag-fixture.mcap?tick=5")
        page.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.tick === 5")
        assert page.evaluate("window.arenaView.unitsDrawn") == 6
        page.evaluate("new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)))")
        _assert_units_painted(page)
        # A click on a unit selects it; the panel names it by the kit and says whether it is in play.
        glyph = page.evaluate("window.arenaView.glyphs[4]")
        box = page.locator("#canvas").bounding_box()
        page.mouse.click(box["x"] + glyph["x"], box["y"] + glyph["y"])
        page.wait_for_function("window.arenaView.selected === 4")
        panel = page.inner_text("#selection")
        assert "red 1" in panel and "status" in panel
    finally:
        context.close()
    assert not errors, f"uncaught errors in the page: {errors}"
