"""Both clients word a match's events alike: the browser's interpreter of the game kit's event
rules (web_viewer/static/events.js) gives the lines the Python one gives (arena/games/kit.py,
which the pygame window uses), for the events of real matches of each built-in game."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from arena.games.kit import describe_events
from arena.matches import play_match
from web_viewer.hub import client_model

pytestmark = pytest.mark.usefixtures("needs_a_browser")

STATIC = Path(__file__).resolve().parents[2] / "web_viewer" / "static"
ORIGIN = "http://kit.test"


class Events:
    """A match sink keeping the header and each tick's events."""

    def __init__(self):
        self.header: dict = {}
        self.ticks: list[tuple[int, list[dict]]] = []

    def start(self, header):
        self.header = header

    def take_tick(self, record):
        frame = record.frame()
        if frame["events"]:
            self.ticks.append((frame["tick"], frame["events"]))

    def finish(self, result):
        pass


MATCH_EVENTS = [
    {"type": "team_fault", "team": 1, "faults": 2, "reason": "timeout"},
    {"type": "team_fault", "team": 0, "reason": "crash"},
    {"type": "team_disabled", "team": 1, "reason": "too many faults"},
    {"type": "forfeit", "team": 0, "reason": "gone"},
    {"type": "something_new", "team": 0},
    {"type": "invalid_action", "unit": 0}, {"type": "invalid_action", "team": 1, "unit": 99},
    {"type": "invalid_action", "team": 1},
    {"type": "game_over", "winner": None, "score": [2, 2], "reason": "time_limit"},
]
"""Events of the match loop that real short matches rarely raise."""


def _cases() -> list[dict]:
    cases = []
    for game, scenario, teams in (("rts", "10v10", ("aggressive", "defensive")),
                                  ("soccer", None, ("scripted", "random"))):
        sink = Events()
        play_match(game, teams, scenario=scenario, seed=3, sinks=[sink])
        ticks = sink.ticks + [(sink.ticks[-1][0] + 1, MATCH_EVENTS)]
        cases.append({"game": game, "header": sink.header, "kit": client_model(sink.header), "ticks": ticks})
    return cases


def _python_lines(case: dict) -> list[list]:
    return [[line.tick, line.kind, line.text, [[text, team] for text, team in line.parts]]
            for tick, events in case["ticks"] for line in describe_events(case["kit"], tick, events)]


JS = """async (cases) => {
  const { buildModel } = await import('/common.js');
  const { describeEvents } = await import('/events.js');
  return cases.map((c) => {
    const model = buildModel(c.header, c.kit);
    return c.ticks.flatMap(([tick, events]) => describeEvents(model, tick, events).map((line) => [
      line.tick, line.kind, line.text, line.parts.map((p) => (typeof p === 'string' ? [p, null] : [p.text, p.team]))]));
  });
}"""


def _serve_static(route):
    name = route.request.url.removeprefix(ORIGIN + "/")
    if name == "":
        route.fulfill(status=200, content_type="text/html", body="<!doctype html><title>kit</title>")
        return
    path = STATIC / name
    if path.suffix == ".js" and path.is_file():
        route.fulfill(status=200, content_type="text/javascript", body=path.read_text(encoding="utf-8"))
    else:
        route.fulfill(status=404, body="")


def test_the_browser_and_python_word_every_event_alike(browser):
    cases = _cases()
    expected = [_python_lines(case) for case in cases]
    kinds = {case["game"]: {line[1] for line in lines} for case, lines in zip(cases, expected)}
    assert {"death", "invalid_action", "team_fault", "game_over"} <= kinds["rts"], kinds["rts"]
    assert {"pass", "kickoff", "goal", "forfeit"} <= kinds["soccer"], kinds["soccer"]
    context = browser.new_context()
    try:
        page = context.new_page()
        page.route(f"{ORIGIN}/**", _serve_static)
        page.goto(ORIGIN + "/")
        got = page.evaluate(JS, json.loads(json.dumps(cases)))
    finally:
        context.close()
    for case, want, have in zip(cases, expected, got):
        assert len(have) == len(want), case["game"]
        for w, h in zip(want, have):
            assert h == w, (case["game"], w, h)
