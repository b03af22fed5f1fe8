"""Playing a human seat in a real browser (headless Chromium via Playwright) against the live server.

Key presses and clicks in the play page (/play/<id>?token=...) command the seat's units on the
server; a second page spectating the match (/watch/<id>) sees it.  Both pages expose
`window.arenaView` ({seat, selection, controlled, paused, sentCommands, lastCommand, camera,
lastState, events, glyphs, ...}), so the tests assert without comparing pixels.  Without Chromium
or Playwright they skip, unless CI=true.
"""

from __future__ import annotations

import math

import pytest

TIMEOUT_MS = 20_000
pytestmark = pytest.mark.usefixtures("needs_a_browser")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from web_viewer.server import ServerOptions, start_in_thread

    server = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path_factory.mktemp("replays"), write_replays=False))
    yield server
    server.stop()
    server.thread.join(15)




@pytest.fixture
def open_page(browser):
    """Open a URL in a page of its own browser context (a player and a spectator are two people)."""
    contexts = []
    errors: list[str] = []

    def make(url: str):
        context = browser.new_context(viewport={"width": 1280, "height": 800})
        contexts.append(context)
        page = context.new_page()
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.set_default_timeout(TIMEOUT_MS)
        page.goto(url)
        return page

    yield make
    for context in contexts:
        context.close()
    assert not errors, f"uncaught errors in the pages: {errors}"


def base(server) -> str:
    return f"http://127.0.0.1:{server.port}"


def view(page, key: str):
    return page.evaluate(f"window.arenaView && window.arenaView.{key}")


def human_match(server, open_page, game: str, scenario: str, *, side: int = 0, tps: float, seed: int):
    """A human match: its play page (ready, seat known) and a spectator page (ready)."""
    live, seat, token = server.start_human_match(game, scenario, "random", side=side, ticks_per_second=tps, seed=seed)
    units = 20 if game == "rts" else 8
    player = open_page(base(server) + f"/play/{live.id}?token={token}")
    watcher = open_page(base(server) + f"/watch/{live.id}")
    player.wait_for_function(f"window.arenaView && window.arenaView.ready && window.arenaView.seat === {seat}"
                             f" && window.arenaView.glyphs.length === {units}")
    watcher.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.lastState !== null")
    assert view(watcher, "seat") is None and view(watcher, "mode") == "live"
    assert view(player, "mode") == "play"
    return live, seat, player, watcher


def screen_point(page, x: float, y: float) -> tuple[float, float]:
    """The page point of the centre of map cell (x, y), by the camera the page last drew with."""
    camera = view(page, "camera")
    box = page.locator("#canvas").bounding_box()
    return box["x"] + camera["ox"] + (x + 0.5) * camera["s"], box["y"] + camera["oy"] + (y + 0.5) * camera["s"]


def test_the_lobby_play_form_takes_a_seat(server, open_page):
    lobby = open_page(base(server) + "/")
    lobby.wait_for_function("window.arenaLobby.updates > 0 && document.querySelectorAll('#p-opponent option').length > 0")
    lobby.select_option("#p-game", "soccer")
    assert lobby.input_value("#p-tps") == "5", "a human soccer seat defaults to 5 ticks/s"
    lobby.select_option("#p-scenario", "4v4")
    lobby.select_option("#p-opponent", "random")
    lobby.select_option("#p-side", "1")
    lobby.fill("#p-name", "tester")
    lobby.click("#p-submit")
    lobby.wait_for_url("**/play/*?token=*")
    lobby.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.seat === 1")
    assert "You play red" in lobby.text_content("#you-play")
    assert "Space" in lobby.inner_text("#play-help")
    match_id = lobby.url.split("/play/")[1].split("?")[0]
    match = server.matches[match_id]
    assert match.teams[1].startswith("human(name=tester") and match.teams[0] == "random"
    assert match.ticks_per_second == 5.0
    # The share button hands out the spectator link, never the seat's token.
    lobby.click("#btn-share")
    lobby.wait_for_function("window.arenaView.shareLink !== undefined")
    assert view(lobby, "shareLink") == base(server) + f"/watch/{match_id}"


def test_rts_select_all_and_right_click_moves_the_squad(server, open_page):
    live, seat, player, watcher = human_match(server, open_page, "rts", "10v10", tps=20, seed=11)
    own = list(range(10))
    player.keyboard.press("a")
    player.wait_for_function("window.arenaView.selection.length === 10")
    assert view(player, "selection") == own
    start = view(watcher, "lastState")
    mean_x = sum(start["x"][i] for i in own) / 10
    mean_y = sum(start["y"][i] for i in own) / 10
    target_x, target_y = round(mean_x) + 45, round(mean_y)
    px, py = screen_point(player, target_x, target_y)
    player.mouse.click(px, py, button="right")
    player.wait_for_function("window.arenaView.sentCommands >= 1")
    command = view(player, "lastCommand")
    assert command["type"] == "order" and command["order"] == "move" and command["units"] == own
    assert abs(command["x"] - target_x) <= 2 and abs(command["y"] - target_y) <= 2, (command, target_x, target_y)
    # The spectator sees the human's marines walk east, toward the clicked cell.
    watcher.wait_for_function(
        f"(() => {{ const s = window.arenaView.lastState; let t = 0; for (let i = 0; i < 10; i++) t += s.x[i];"
        f" return t / 10 >= {mean_x + 20}; }})()")
    state = view(watcher, "lastState")
    assert sum(abs(state["y"][i] - target_y) for i in own) / 10 <= sum(abs(start["y"][i] - target_y) for i in own) / 10 + 3


def test_rts_drag_selects_one_marine_after_zooming_and_moves_only_it(server, open_page):
    live, seat, player, watcher = human_match(server, open_page, "rts", "10v10", side=1, tps=20, seed=12)
    assert seat == 1 and "You play red" in player.text_content("#you-play")
    own = list(range(10, 20))
    glyphs = {g["id"]: g for g in view(player, "glyphs") if g["id"] in own}

    def spacing(k):
        return min(math.hypot(glyphs[k]["x"] - glyphs[j]["x"], glyphs[k]["y"] - glyphs[j]["y"]) for j in own if j != k)

    unit = max(own, key=spacing)
    # Zoom in over it (the camera turns manual): clicks must still land where the drawing is.
    scale = view(player, "camera")["s"]
    player.mouse.move(glyphs[unit]["x"] + player.locator("#canvas").bounding_box()["x"],
                      glyphs[unit]["y"] + player.locator("#canvas").bounding_box()["y"])
    for _ in range(3):
        player.mouse.wheel(0, -240)
        player.wait_for_timeout(60)
    player.wait_for_function(f"window.arenaView.camera.s > {scale * 2}")
    assert not player.is_checked("#opt-fit")
    glyphs = {g["id"]: g for g in view(player, "glyphs") if g["id"] in own}
    g = glyphs[unit]
    half = min(30.0, spacing(unit) / math.sqrt(2) - g["r"] / 2 - 2)
    assert half > 8, f"marine {unit} should stand apart from its squad once zoomed in ({half:.1f} px)"
    box = player.locator("#canvas").bounding_box()
    x, y = box["x"] + g["x"], box["y"] + g["y"]
    player.mouse.move(x - half, y - half)
    player.mouse.down()
    player.mouse.move(x, y, steps=4)
    player.mouse.move(x + half, y + half, steps=4)
    player.mouse.up()
    player.wait_for_function(f"JSON.stringify(window.arenaView.selection) === '[{unit}]'")

    start = view(watcher, "lastState")
    target_x, target_y = start["x"][unit] - 12, start["y"][unit]
    px, py = screen_point(player, target_x, target_y)
    player.mouse.click(px, py, button="right")
    player.wait_for_function("window.arenaView.lastCommand && window.arenaView.lastCommand.type === 'order'")
    command = view(player, "lastCommand")
    assert command["units"] == [unit] and command["order"] == "move"
    assert abs(command["x"] - target_x) <= 1 and abs(command["y"] - target_y) <= 1, (command, target_x, target_y)
    watcher.wait_for_function(f"window.arenaView.lastState.x[{unit}] <= {start['x'][unit] - 8}")
    state = view(watcher, "lastState")
    others = [j for j in own if j != unit]
    assert [(state["x"][j], state["y"][j]) for j in others] == [(start["x"][j], start["y"][j]) for j in others], \
        "the marines left out of the selection stay put"


def test_soccer_an_arrow_key_held_runs_the_controlled_player(server, open_page):
    live, seat, player, watcher = human_match(server, open_page, "soccer", "4v4", tps=10, seed=3)
    # Q pins control on one teammate, so it stays the controlled player while it runs.
    player.keyboard.press("q")
    player.wait_for_function("window.arenaView.lastCommand && window.arenaView.lastCommand.type === 'switch'")
    unit = view(player, "lastCommand")["unit"]
    assert 0 <= unit < 4
    player.wait_for_function(f"window.arenaView.controlled === {unit}")
    x0 = view(watcher, "lastState")["x"][unit]
    key, step = ("ArrowRight", 1) if x0 < 6 else ("ArrowLeft", -1)
    player.keyboard.down(key)
    try:
        assert view(player, "lastCommand") == {"type": "input", "direction": "E" if step > 0 else "W"}
        watcher.wait_for_function(f"window.arenaView.lastState.x[{unit}] * {step} >= {(x0 + 3 * step) * step}")
    finally:
        player.keyboard.up(key)
    assert view(player, "lastCommand") == {"type": "input", "direction": None}
    assert view(player, "controlled") == unit
    # E hands control back to "nearest the ball".
    player.keyboard.press("e")
    player.wait_for_function("window.arenaView.lastCommand.type === 'switch' && window.arenaView.lastCommand.unit === null")


OWN_BALL = ("(() => { const v = window.arenaView; const s = v.lastState;"
            " return Boolean(s) && v.controlled !== null && v.controlled === s.ball_holder; })()")


def _kick_until_seen(player, watcher, press, kinds: tuple[str, ...], attempts: int = 8) -> dict:
    """Wait until the human's player holds the ball, press, and return the event by that player the
    spectator sees; the ball can change hands between the frame and the key, so try again."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    for _ in range(attempts):
        player.wait_for_function(OWN_BALL, timeout=30_000)
        holder, tick = player.evaluate("[window.arenaView.controlled, window.arenaView.lastState.tick]")
        press(holder)
        wanted = ",".join(f"'{k}'" for k in kinds)
        found = (f"window.arenaView.events.find(e => [{wanted}].includes(e.type) && e.unit === {holder}"
                 f" && e.tick > {tick})")
        try:
            watcher.wait_for_function(f"Boolean({found})", timeout=4_000)
        except PlaywrightTimeout:
            continue
        return watcher.evaluate(found)
    raise AssertionError(f"no {kinds} event by the human's player after {attempts} tries")


def test_soccer_number_keys_pass_and_space_shoots(server, open_page):
    live, seat, player, watcher = human_match(server, open_page, "soccer", "4v4", tps=10, seed=4)

    def pass_to_next(holder):
        index = holder % 4  # the holder's key is index + 1; pass to the next teammate
        player.keyboard.press(str((index + 1) % 4 + 1))

    event = _kick_until_seen(player, watcher, pass_to_next, ("pass", "interception"))
    assert event["team"] == 0 and event["to"] == (event["unit"] + 1) % 4
    assert view(player, "lastCommand") == {"type": "kick", "action": "pass", "to": event["to"]}

    event = _kick_until_seen(player, watcher, lambda holder: player.keyboard.press("Space"), ("shot",))
    assert event["team"] == 0 and event["result"] in ("goal", "miss", "out_of_range", "blocked")
    assert view(player, "lastCommand") == {"type": "kick", "action": "shoot"}
    if event["result"] != "goal":
        watcher.wait_for_function(f"document.getElementById('feed').textContent.includes('shot by blue {event['unit']}')")


def test_p_pauses_and_resumes_the_match_for_everyone(server, open_page):
    live, seat, player, watcher = human_match(server, open_page, "rts", "10v10", tps=20, seed=13)
    watcher.wait_for_function("window.arenaView.tick >= 3")
    player.keyboard.press("p")
    watcher.wait_for_function("window.arenaView.paused === true")
    player.wait_for_function("window.arenaView.paused === true")
    assert "PAUSED" in watcher.inner_text("#paused")
    watcher.wait_for_timeout(400)  # a frame already on its way may still arrive
    held = view(watcher, "tick")
    watcher.wait_for_timeout(1000)
    assert view(watcher, "tick") == held, "the tick stands still while paused"
    # A spectator arriving now learns that the match is paused.
    late = open_page(base(server) + f"/watch/{live.id}")
    late.wait_for_function("window.arenaView && window.arenaView.ready && window.arenaView.paused === true")
    player.keyboard.press("p")
    watcher.wait_for_function("window.arenaView.paused === false")
    watcher.wait_for_function(f"window.arenaView.tick >= {held + 5}")
    assert watcher.is_hidden("#paused")
    late.wait_for_function("window.arenaView.paused === false")
