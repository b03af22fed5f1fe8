"""A spectator who joins a live match late sees its whole timeline, in a real browser (headless
Chromium via Playwright): the server's `history` message (web_viewer/hub.py `TimelineHistory`)
drawn by panels.js before the frames that follow, and a reconnect that doubles no tick or mark.
Without Chromium or Playwright it skips, unless CI=true."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest

TIMEOUT_MS = 15_000
JOIN_AFTER_TICKS = 75
pytestmark = [pytest.mark.usefixtures("needs_a_browser"), pytest.mark.slow]

# Every socket the page opens, so that the test can drop the spectator's and watch it reconnect.
KEEP_SOCKETS = """
window.__sockets = [];
const PageSocket = window.WebSocket;
window.WebSocket = class extends PageSocket {
  constructor(...args) { super(...args); window.__sockets.push(this); }
};
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    from web_viewer.server import ServerOptions, start_in_thread

    server: Any = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path_factory.mktemp("history"), write_replays=False))
    yield server
    server.stop()
    server.thread.join(10)


@pytest.fixture
def page(strict_page: Any) -> Iterator[Any]:
    """A page that keeps its sockets and fails the test on any uncaught error or console error."""
    with strict_page(TIMEOUT_MS, KEEP_SOCKETS) as page:
        yield page


def timeline(page: Any) -> dict[str, Any]:
    line: dict[str, Any] = page.evaluate("window.arenaView.panels.timeline")
    return line


def test_a_late_spectator_sees_the_timeline_from_the_first_tick_and_a_reconnect_doubles_nothing(server: Any, page: Any) -> None:
    # 142 ticks at 15 per second: a fight of about nine seconds, its first deaths at ticks 69 and 72.
    live = server.start_match("rts", "10v10", ("aggressive", "random"), 15.0, seed=3)
    deadline = time.monotonic() + TIMEOUT_MS / 1000
    while live.tick < JOIN_AFTER_TICKS and time.monotonic() < deadline:
        time.sleep(0.05)
    joined_at = live.tick
    assert joined_at >= JOIN_AFTER_TICKS, "the match did not get going"
    page.goto(f"http://127.0.0.1:{server.port}/watch/{live.id}")
    page.wait_for_function("window.arenaView && window.arenaView.panels && window.arenaView.panels.timeline.points > 0")
    first = timeline(page)
    # The history came before the frames: the first timeline drawn already starts at the match's start.
    assert first["firstPoint"] == 0 and first["points"] >= joined_at + 1 and first["increasing"]
    assert first["marks"] >= 1, "the deaths before the join are marked"
    assert page.is_visible("#timeline")

    # Drop the spectator's socket: the page reconnects and gets the header and the history again.
    page.evaluate("window.__sockets[window.__sockets.length - 1].close()")
    page.wait_for_function("window.__sockets.length >= 2")
    # The match is over, so every frame is in, once the view has drawn since: the hook it reads is
    # a snapshot taken at each draw.
    page.wait_for_function("window.arenaView.panels.summaryOpen === true")
    final = timeline(page)
    assert live.result is not None
    history = live.channel.history
    assert final["firstPoint"] == 0 and final["lastPoint"] == live.tick == history.newest
    assert final["increasing"] and final["points"] == live.tick + 1, "every tick once: none doubled, none lost"
    assert final["markTicks"] == [mark["tick"] for mark in history.marks], "every death marked once"


# A fresh Panels fed by hand on the view page: a history, then a conflated frame whose skipped
# events reach back before the history's newest tick, then a reconnect's longer history.
FEED_BY_HAND = """async () => {
  const { Panels } = await import('/static/panels.js');
  const model = { kit: { score_label: 'alive', jumps: ['death'] }, header: { initial: {}, unit_teams: [0, 1] }, maxTicks: 100 };
  const panels = new Panels(model);
  const death = (team, tick) => ({ type: 'death', team, ...(tick === undefined ? {} : { tick }) });
  const state = { hp: [1, 1] };
  const read = () => ({ ...panels.hookData().timeline });
  panels.setHistory({ ticks: [0, 1, 2], win_prob: [0.5, 0.6, 0.7], score: [[1, 1], [1, 1], [1, 0]],
                      marks: [{ tick: 2, type: 'death', team: 1 }], newest: 3 });
  const joined = read();
  panels.liveFrame({ tick: 3, state, win_prob: 0.7 }, [death(0)]);  // covered by the history
  panels.liveFrame({ tick: 12, state, win_prob: 0.4 }, [death(0, 3), death(1, 9), death(0)]);
  const conflated = read();
  const ticks = Array.from({ length: 13 }, (_, i) => i);
  panels.setHistory({ ticks, win_prob: ticks.map(() => 0.5), score: ticks.map(() => [1, 1]),
                      marks: [2, 3, 9, 12].map((tick) => ({ tick, type: 'death', team: 0 })), newest: 12 });
  return { joined, conflated, reconnected: read() };
}"""


def test_frames_a_history_covers_add_nothing_and_a_later_history_replaces_what_it_covers(server: Any, page: Any) -> None:
    live = server.start_match("soccer", "4v4", ("random", "random"), 50.0, seed=1, overrides={"max_ticks": 30})
    page.goto(f"http://127.0.0.1:{server.port}/watch/{live.id}")
    page.wait_for_function("window.arenaView && window.arenaView.panels")
    seen = page.evaluate(FEED_BY_HAND)
    assert seen["joined"]["markTicks"] == [2] and seen["joined"]["points"] == 3
    # Tick 3 and the skipped death at tick 3 were in the history; the death at 9 and the frame at 12 are new.
    assert seen["conflated"]["markTicks"] == [2, 9, 12] and seen["conflated"]["lastPoint"] == 12
    assert seen["conflated"]["points"] == 4 and seen["conflated"]["increasing"]
    assert seen["reconnected"]["markTicks"] == [2, 3, 9, 12] and seen["reconnected"]["points"] == 13
    assert seen["reconnected"]["increasing"]
