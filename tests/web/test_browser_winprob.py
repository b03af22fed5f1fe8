"""The win-probability panels in a real browser (headless Chromium via Playwright): the HUD's bar,
the timeline under the scrub bar, the turning points, the end-of-match summary and the lobby's
live probability (web_viewer/static/panels.js).  Without Chromium or Playwright they skip, unless
CI=true."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from arena.matches import play_match

TIMEOUT_MS = 15_000
pytestmark = pytest.mark.usefixtures("needs_a_browser")


@pytest.fixture(scope="module")
def replays_folder(tmp_path_factory) -> Path:
    """Three replays: an RTS fight and a soccer match with the probability in their frames, and a
    soccer match whose override (`max_ticks`) leaves it out, as an old replay's frames do."""
    import replays
    from replays import ReplayWriter

    folder = tmp_path_factory.mktemp("winprob-replays")
    play_match("rts", ["aggressive", "defensive"], scenario="10v10", seed=3, sinks=[ReplayWriter(folder, name="rts-fight")])
    play_match("soccer", ["scripted", "aggressive"], scenario="4v4", seed=2, sinks=[ReplayWriter(folder, name="soccer-match")])
    play_match("soccer", ["scripted", "aggressive"], scenario="4v4", seed=2, sinks=[ReplayWriter(folder, name="no-prob")],
               overrides={"max_ticks": 60})
    with replays.open(folder / "rts-fight.mcap") as replay:
        assert replay.summary()["turning_points"], "the fixture fight should have a turning point"
    with replays.open(folder / "no-prob.mcap") as replay:
        assert all(frame.get("win_prob") is None for frame in replay.frames()), "the fixture should have no win_prob"
    return folder


@pytest.fixture(scope="module")
def server(replays_folder) -> Iterator[Any]:
    from web_viewer.server import ServerOptions, start_in_thread

    server = start_in_thread(ServerOptions(port=0, replay_dir=replays_folder, write_replays=False))
    yield server
    server.stop()
    server.thread.join(10)


@pytest.fixture
def page(strict_page) -> Iterator[Any]:
    """A page that fails the test on any uncaught error or console error."""
    with strict_page(TIMEOUT_MS) as page:
        yield page


def base(server: Any) -> str:
    return f"http://127.0.0.1:{server.port}"


def open_replay(page: Any, server: Any, name: str, tick: int) -> None:
    """Open a replay paused at `tick`, once its summary and timeline are in."""
    page.goto(base(server) + f"/replay/{name}?tick={tick}")
    page.wait_for_function(f"window.arenaView && window.arenaView.ready && window.arenaView.tick === {tick}"
                           " && window.arenaView.panels.hasSummary")


def test_the_bar_follows_a_live_match_and_its_summary_appears_at_the_end(server, page):
    # 116 ticks at 40 per second: about three seconds of a fight that swings to blue.
    live = server.start_match("rts", "10v10", ("aggressive", "defensive"), 40.0, seed=3)
    page.goto(base(server) + f"/watch/{live.id}")
    page.wait_for_selector("#win-prob[data-p]")
    first = float(page.get_attribute("#win-prob", "data-p"))
    assert 0 <= first <= 1
    page.wait_for_function(f"Number(document.getElementById('win-prob').dataset.p) !== {first}")
    assert page.is_visible("#win-prob")
    assert "blue" in page.inner_text("#win-prob") and "%" in page.inner_text("#win-prob")
    # The timeline grows as frames arrive.
    grown = page.evaluate("window.arenaView.panels.timeline.points")
    page.wait_for_function(f"window.arenaView.panels.timeline.points > {grown}")
    assert page.is_visible("#timeline")
    # The result carries the summary: the panel opens by itself, with the per-unit figures.
    page.wait_for_selector("#summary-panel:not([hidden])")
    text = page.inner_text("#summary-panel")
    for column in ("damage dealt", "damage taken", "kills", "shots", "hit rate"):
        assert column in text, column
    assert "marine 0 (blue)" in text
    # The hook is a snapshot taken when the view draws, so it may trail the DOM by a frame.
    page.wait_for_function("window.arenaView.panels.summaryOpen === true")
    # The turning points are listed; live they cannot seek.
    assert page.is_visible("#turning-points")
    assert page.locator("#turning-points button.tp-jump").count() >= 1
    assert page.locator("#turning-points button.tp-jump").first.is_disabled()


def view_panels(page: Any) -> dict[str, Any]:
    return page.evaluate("window.arenaView.panels")


def test_clicking_the_timeline_seeks_the_replay(server, page):
    open_replay(page, server, "rts-fight.mcap", 0)
    panels = view_panels(page)
    assert panels["timeline"]["hasProbability"] and panels["timeline"]["marks"] > 0
    line = panels["timeline"]
    first, last, x0, x1 = line["first"], line["last"], line["x0"], line["x1"]
    # The ticks stand under the scrub bar's: its thumb at a tick is above that tick's x.
    scrub = page.locator("#scrub").bounding_box()
    box = page.locator("#timeline").bounding_box()
    assert abs(box["x"] + x0 - (scrub["x"] + 8)) <= 2 and abs(box["x"] + x1 - (scrub["x"] + scrub["width"] - 8)) <= 2
    for share in (0.75, 0.3):
        page.mouse.click(box["x"] + x0 + share * (x1 - x0), box["y"] + box["height"] / 2)
        wanted = first + share * (last - first)
        page.wait_for_function(f"Math.abs(window.arenaView.tick - {wanted}) <= 1")
        assert abs(int(page.get_attribute("#canvas", "data-tick")) - wanted) <= 1


def test_a_turning_point_jumps_to_its_tick(server, replays_folder, page):
    import replays

    with replays.open(replays_folder / "rts-fight.mcap") as replay:
        points = replay.summary()["turning_points"]
    open_replay(page, server, "rts-fight.mcap", 100)
    buttons = page.locator("#turning-points button.tp-jump")
    assert buttons.count() == len(points)
    target = points[0]["tick"]
    page.click(f'#turning-points button.tp-jump[data-tick="{target}"]')
    page.wait_for_function(f"window.arenaView.tick === {target}")
    assert page.url.endswith(f"?tick={target}")
    assert "blue" in page.inner_text("#turning-points")


def test_the_replay_summary_opens_at_the_end_and_shows_soccer_figures(server, page):
    open_replay(page, server, "soccer-match.mcap", 10)
    assert page.is_hidden("#summary-panel")
    assert page.is_visible("#btn-summary")
    page.keyboard.press("End")
    page.wait_for_selector("#summary-panel:not([hidden])")
    text = page.inner_text("#summary-panel")
    for figure in ("possession %", "passes", "shots", "tackles"):
        assert figure in text, figure
    page.click("#summary-close")
    assert page.is_hidden("#summary-panel")
    page.click("#btn-summary")
    assert page.is_visible("#summary-panel")


def test_a_replay_without_the_probability_shows_the_view_without_the_bar(server, page):
    open_replay(page, server, "no-prob.mcap", 30)
    assert page.evaluate("window.arenaView.unitsDrawn") == 8
    assert page.is_hidden("#win-prob")
    assert page.get_attribute("#win-prob", "data-p") is None
    panels = view_panels(page)
    assert panels["winProb"] is None and panels["timeline"]["hasProbability"] is False
    # The timeline still plots the score; there are no turning points to list.
    assert page.is_visible("#timeline") and panels["timeline"]["points"] > 0
    assert page.is_hidden("#turning-points")
    page.keyboard.press("ArrowRight")
    page.wait_for_function("window.arenaView.tick === 31")
    assert page.is_hidden("#win-prob")


def test_the_lobby_shows_the_live_probability(server, page):
    # Random teams never meet on the 240 x 240 map: the match runs 500 ticks (25 s) near even.
    live = server.start_match("rts", "10v10", ("random", "random"), 20.0, seed=5)
    page.goto(base(server) + "/")
    cell = page.locator(f'#matches tr[data-id="{live.id}"] td.winprob[data-p]')
    cell.wait_for()
    p = float(cell.get_attribute("data-p"))
    assert 0 <= p <= 1
    assert "%" in cell.inner_text()
    listed = next(m for m in page.evaluate("window.arenaLobby.matches") if m["id"] == live.id)
    row_classes = page.get_attribute(f'#matches tr[data-id="{live.id}"]', "class") or ""
    assert ("close" in row_classes.split()) == bool(listed["close"])
    assert (page.locator(f'#matches tr[data-id="{live.id}"] .close-tag').count() == 1) == bool(listed["close"])


def test_a_player_sees_no_probability_while_a_spectator_does(server, browser):
    live, _, token = server.start_human_match("rts", "10v10", "random", ticks_per_second=20.0, seed=5)
    contexts = [browser.new_context(viewport={"width": 1280, "height": 800}) for _ in range(2)]
    try:
        player, spectator = (context.new_page() for context in contexts)
        for page in (player, spectator):
            page.set_default_timeout(TIMEOUT_MS)
        spectator.goto(base(server) + f"/watch/{live.id}")
        player.goto(base(server) + f"/play/{live.id}?token={token}")
        spectator.wait_for_selector("#win-prob[data-p]")
        player.wait_for_function("window.arenaView && window.arenaView.seat === 0 && window.arenaView.tick > 5")
        assert player.is_hidden("#win-prob") and player.is_hidden("#timeline-bar")
        assert player.evaluate("window.arenaView.panels.winProb") is None
        assert spectator.is_visible("#timeline-bar")
    finally:
        for context in contexts:
            context.close()
