"""The spectator pages in a real browser (headless Chromium via Playwright) against the live server.

The pages expose `window.arenaView` ({tick, mode, game, unitsDrawn, selected, lastEventJump,
ready, ...}, refreshed on every drawn frame) and `window.arenaLobby`, so these tests assert what
is drawn without comparing pixels.  Without Chromium or Playwright they skip, unless CI=true.
"""

from __future__ import annotations

import pytest

from arena.matches import play_match

TIMEOUT_MS = 15_000
pytestmark = pytest.mark.usefixtures("needs_a_browser")


class DeathTicks:
    """A match sink noting the ticks of `death` events."""

    def __init__(self):
        self.ticks: list[int] = []
        self.last_tick = 0

    def start(self, header):
        pass

    def take_tick(self, record):
        frame = record.frame()
        self.last_tick = frame["tick"]
        if any(e["type"] == "death" for e in frame["events"]):
            self.ticks.append(frame["tick"])

    def finish(self, result):
        return None


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    """A recorded RTS fight (10v10, aggressive vs defensive): its file name and death ticks."""
    from replays import ReplayWriter

    folder = tmp_path_factory.mktemp("replays")
    deaths = DeathTicks()
    result = play_match("rts", ["aggressive", "defensive"], scenario="10v10", seed=3,
                        sinks=[ReplayWriter(folder), deaths])
    files = sorted(p.name for p in folder.glob("*.mcap"))
    assert len(files) == 1, files
    assert deaths.ticks, "the fixture fight should have kills"
    assert deaths.last_tick >= 60, "the fixture replay should be long enough to seek to tick 50"
    return {"folder": folder, "file": files[0], "deaths": deaths.ticks, "ticks": result["ticks"]}


@pytest.fixture(scope="module")
def server(replay):
    from web_viewer.server import ServerOptions, start_in_thread

    server = start_in_thread(ServerOptions(port=0, replay_dir=replay["folder"], write_replays=False))
    yield server
    server.stop()
    server.thread.join(10)




@pytest.fixture
def page(browser):
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.set_default_timeout(TIMEOUT_MS)
    yield page
    context.close()
    assert not errors, f"uncaught errors in the page: {errors}"


def base(server) -> str:
    return f"http://127.0.0.1:{server.port}"


def view(page, key: str):
    return page.evaluate(f"window.arenaView && window.arenaView.{key}")


def live_match(server, tps: float = 20.0):
    # Random teams never meet on the 240 x 240 map: the match runs its full 500 ticks (25 s).
    return server.start_match("rts", "10v10", ("random", "random"), tps, seed=5)


def test_lobby_lists_a_live_match(server, page):
    live = live_match(server)
    page.goto(base(server) + "/")
    link = page.locator(f'#matches a.watch-link[href="/watch/{live.id}"]')
    link.wait_for()
    row = page.locator(f'#matches tr[data-id="{live.id}"]')
    assert "rts" in row.inner_text() and "10v10" in row.inner_text() and "random" in row.inner_text()
    # The recorded replay is listed too, linking to its view.
    page.locator('#replays a.replay-link').first.wait_for()
    hrefs = page.eval_on_selector_all('#replays a.replay-link', "links => links.map(a => a.getAttribute('href'))")
    assert any(h.startswith("/replay/") and h.endswith(".mcap") for h in hrefs), hrefs
    # Following the link opens the live view of that match.
    link.click()
    page.wait_for_url(f"**/watch/{live.id}")
    page.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.mode === 'live'")


def test_lobby_form_starts_a_match_and_opens_its_view(server, page):
    page.goto(base(server) + "/")
    page.wait_for_function("window.arenaLobby.updates > 0 && document.querySelectorAll('#f-game option').length > 0")
    page.select_option("#f-game", "rts")
    page.select_option("#f-scenario", "10v10")
    page.select_option("#f-team0", "random")
    page.select_option("#f-team1", "random")
    page.fill("#f-tps", "20")
    page.click("#f-submit")
    page.wait_for_url("**/watch/*")
    page.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.unitsDrawn > 0")
    assert view(page, "game") == "rts"


def test_live_view_advances_and_draws_units(server, page):
    live = live_match(server)
    page.goto(base(server) + f"/watch/{live.id}")
    page.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.unitsDrawn > 0")
    assert view(page, "mode") == "live"
    assert view(page, "game") == "rts"
    assert view(page, "unitsDrawn") == 20
    first = view(page, "tick")
    page.wait_for_function(f"window.arenaView.tick >= {first + 10}")
    # Read in one go: the hook, the canvas attribute and the label change in the same frame.
    tick, canvas_tick, label = page.evaluate(
        "[window.arenaView.tick, document.getElementById('canvas').dataset.tick, document.getElementById('tick-label').textContent]")
    assert canvas_tick == str(tick)
    assert label == f"tick {tick} / 500"
    assert view(page, "unitsDrawn") == 20
    assert "random" in page.inner_text("#scoreboard")


def test_live_view_of_an_unknown_match_says_so(server, page):
    page.goto(base(server) + "/watch/demo")
    page.wait_for_function("window.arenaView && window.arenaView.error", timeout=TIMEOUT_MS)
    assert "not found" in view(page, "error").lower()


def test_replay_opens_at_the_tick_in_the_url(server, replay, page):
    page.goto(base(server) + f"/replay/{replay['file']}?tick=50")
    page.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.tick === 50")
    assert view(page, "mode") == "replay"
    assert view(page, "unitsDrawn") > 0
    assert page.get_attribute("#canvas", "data-tick") == "50"
    assert "tick 50" in page.inner_text("#tick-label")
    # A shared moment opens paused: it stays at tick 50.
    page.wait_for_timeout(500)
    assert view(page, "tick") == 50
    # Stepping moves one tick and writes it into the URL.
    page.keyboard.press("ArrowRight")
    page.wait_for_function("window.arenaView.tick === 51")
    assert page.url.endswith("?tick=51")
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("ArrowLeft")
    page.wait_for_function("window.arenaView.tick === 49")
    assert page.url.endswith("?tick=49")
    # The scrub bar seeks anywhere.
    page.eval_on_selector("#scrub", "(s) => { s.value = '80'; s.dispatchEvent(new Event('input', {bubbles: true})); }")
    page.wait_for_function("window.arenaView.tick === 80")
    assert page.url.endswith("?tick=80")


def test_replay_plays(server, replay, page):
    page.goto(base(server) + f"/replay/{replay['file']}?tick=0")
    page.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.tick === 0")
    page.select_option("#speed", "4")
    page.keyboard.press("Space")
    page.wait_for_function("window.arenaView.tick >= 20")
    page.keyboard.press("Space")
    page.wait_for_function("window.arenaView.playing === false")
    paused = view(page, "tick")
    page.wait_for_timeout(300)
    assert view(page, "tick") == paused
    assert page.url.endswith(f"?tick={paused}")


def test_event_jump_lands_on_a_kill(server, replay, page):
    deaths = replay["deaths"]
    page.goto(base(server) + f"/replay/{replay['file']}?tick=0")
    page.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.tick === 0")
    page.click("#btn-next-event")
    page.wait_for_function("window.arenaView.lastEventJump !== null")
    jump = view(page, "lastEventJump")
    assert jump["tick"] in deaths
    assert jump["tick"] == deaths[0]
    page.wait_for_function(f"window.arenaView.tick === {deaths[0]}")
    assert "killed" in page.inner_text("#feed")
    # The next jump goes on to the next kill; the previous one comes back.
    page.keyboard.press("]")
    page.wait_for_function(f"window.arenaView.tick === {deaths[1]}")
    assert view(page, "lastEventJump")["tick"] == deaths[1]
    page.keyboard.press("[")
    page.wait_for_function(f"window.arenaView.tick === {deaths[0]}")
    assert page.url.endswith(f"?tick={deaths[0]}")


def test_clicking_a_unit_selects_it(server, replay, page):
    page.goto(base(server) + f"/replay/{replay['file']}?tick=10")
    page.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.tick === 10")
    glyph = page.evaluate("window.arenaView.glyphs[0]")
    box = page.locator("#canvas").bounding_box()
    page.mouse.click(box["x"] + glyph["x"], box["y"] + glyph["y"])
    page.wait_for_function(f"window.arenaView.selected === {glyph['id']}")
    panel = page.inner_text("#selection")
    assert "40 / 40" in panel and "cooldown" in panel


def test_soccer_replay_draws_players(server, replay, page):
    from replays import ReplayWriter

    writer = ReplayWriter(replay["folder"], name="soccer-fixture")
    play_match("soccer", ["scripted", "aggressive"], scenario="4v4", seed=2, sinks=[writer], overrides={"max_ticks": 60})
    assert (replay["folder"] / "soccer-fixture.mcap").is_file()
    page.goto(base(server) + "/replay/soccer-fixture.mcap?tick=30")
    page.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.tick === 30")
    assert view(page, "game") == "soccer"
    assert view(page, "unitsDrawn") == 8


def test_replay_of_a_missing_file_says_so(server, page):
    # The server answers 404 for the page itself; the view would say so if it were served.
    page.goto(base(server) + "/replay/missing.mcap")
    assert "no such replay" in page.inner_text("body")


def test_lobby_lists_tournaments_with_their_standings(browser, tmp_path):
    from arena.cli import main
    from web_viewer.server import ServerOptions, start_in_thread

    folder = tmp_path / "tournaments"
    assert main(["tournament", "--game", "soccer", "--teams", "random", "aggressive", "--games", "2", "--max-ticks", "30",
                 "--workers", "1", "--name", "ladder", "--out", str(folder / "ladder"), "--json"]) == 0
    server = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path / "replays", tournament_dir=folder))
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    try:
        page = context.new_page()
        page.set_default_timeout(TIMEOUT_MS)
        page.goto(base(server) + "/")
        row = page.locator('#tournaments tr[data-name="ladder"]')
        row.wait_for()
        text = row.inner_text()
        assert "finished" in text and "2 / 2" in text and "aggressive" in text and "random" in text
    finally:
        context.close()
        server.stop()
        server.thread.join(10)
