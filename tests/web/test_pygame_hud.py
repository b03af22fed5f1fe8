"""The pygame window's win-probability bar and end-of-match summary: the bar follows the frames'
``win_prob`` (in the HUD's model and in its pixels) and hides without one; the summary shows the
result's statistics and turning points after game over, live and from a replay file."""

import math
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import subprocess
import sys
import time
from pathlib import Path

import pytest

pygame = pytest.importorskip("pygame")

from arena.matches import play_match
from replays import ReplayError, ReplayWriter
from web_viewer.pygame_client import Client, Controller, FrameSink, Renderer, ReplaySource
from web_viewer.pygame_client.hud_model import summary_view, win_probability
from web_viewer.pygame_client.look import TEAM_COLORS
from web_viewer.pygame_client.model import Model

ROOT = Path(__file__).resolve().parents[2]


class Keep:
    """A sink keeping the header, every frame and the result."""

    def __init__(self):
        self.header, self.frames, self.result = None, [], None

    def start(self, header):
        self.header = header

    def take_tick(self, record):
        self.frames.append(record.frame())

    def finish(self, result):
        self.result = result


def recorded(game, scenario, **options):
    keep = Keep()
    play_match(game, ("scripted", "aggressive"), scenario=scenario, seed=1, sinks=[keep], **options)
    return keep


@pytest.fixture(scope="module")
def rts():
    """A whole 10v13 match: its shipped model puts ``win_prob`` in the header and every frame."""
    return recorded("rts", "10v13")


@pytest.fixture
def screen():
    pygame.display.init()
    pygame.font.init()
    yield pygame.display.set_mode((1280, 800))
    pygame.display.quit()


def team0_share(surface, rect):
    """The share of the bar's middle row in team 0's colour."""
    y = rect.centery
    blue = sum(tuple(surface.get_at((x, y)))[:3] == TEAM_COLORS[0] for x in range(rect.left, rect.right))
    return blue / rect.w


def test_the_bar_follows_the_frames_win_probability(rts, screen):
    assert isinstance(rts.header["initial"].get("win_prob"), float), "the scenario ships a model"
    sink, renderer, ui = FrameSink(), Renderer(), Controller()
    sink.start(rts.header)
    renderer.draw(screen, sink.scene(), ui)
    assert renderer.hud.win_prob == rts.header["initial"]["win_prob"], "before the first frame: the header's"
    seen = {}
    for frame in rts.frames:
        sink.frame(frame)
        scene = sink.scene()
        renderer.draw(screen, scene, ui)
        assert renderer.hud.win_prob == win_probability(scene) == frame["win_prob"]
        share = team0_share(screen, renderer.hud.win_prob_rect)
        assert abs(share - frame["win_prob"]) <= 2 / renderer.hud.win_prob_rect.w + 0.01, (frame["tick"], share)
        seen[round(frame["win_prob"], 1)] = share
    assert max(seen) - min(seen) >= 0.5, f"the match swings the probability: {sorted(seen)}"
    assert max(seen.values()) - min(seen.values()) >= 0.5, "and the bar's pixels follow"


def test_the_bar_is_hidden_without_a_win_probability(screen):
    """A custom config (no shipped model fits it) has no ``win_prob``: no bar, no room taken."""
    custom = recorded("soccer", "4v4", overrides={"max_ticks": 30})
    assert "win_prob" not in custom.header["initial"] and all("win_prob" not in f for f in custom.frames)
    with_prob = recorded("soccer", "4v4")
    shown = {}
    for name, match in (("with", with_prob), ("without", custom)):
        sink, renderer = FrameSink(), Renderer()
        sink.start(match.header)
        sink.frame(match.frames[5])
        renderer.draw(screen, sink.scene(), Controller())
        shown[name] = (renderer.hud.win_prob, renderer.hud.win_prob_rect, screen.copy())
    p, rect, _ = shown["with"]
    assert p is not None and rect is not None
    assert shown["without"][:2] == (None, None)
    assert team0_share(shown["without"][2], rect) < 0.2, "no bar where the other match drew one"


def test_the_summary_appears_after_game_over_with_the_results_stats(rts, screen):
    sink, renderer, ui = FrameSink(), Renderer(), Controller()
    sink.start(rts.header)
    for frame in rts.frames:
        sink.frame(frame)
    renderer.draw(screen, sink.scene(), ui)
    assert renderer.hud.summary is None, "no summary before the result"
    before = screen.copy()
    sink.finish(rts.result)
    renderer.draw(screen, sink.scene(), ui)
    view = renderer.hud.summary
    assert view is not None and renderer.hud.summary_rect is not None
    stats = rts.result["summary"]["stats"]
    teams, units = view.tables
    assert (teams.title, units.title) == ("teams", "units")
    assert teams.columns == ["", "blue", "red"], "the teams side by side, as the browser shows them"
    rows = {cells[0]: cells[1:] for _, cells in teams.rows}
    for key in ("damage_dealt", "damage_taken", "kills", "shots", "alive"):
        assert rows[key.replace("_", " ")] == [str(t[key]) for t in stats["teams"]]
    assert len(units.rows) == len(stats["units"]) == 23
    rates = [cells[units.columns.index("hit rate")] for _, cells in units.rows]
    assert rates == [f"{math.floor(100 * u['hit_rate'] + 0.5)}%" if u["hit_rate"] is not None else "–" for u in stats["units"]]
    assert [cells[0] for _, cells in units.rows[:2]] == ["marine 0 (blue)", "marine 1 (blue)"]
    points = rts.result["summary"]["turning_points"]
    assert points and [p.tick for p in view.turning_points] == sorted(p["tick"] for p in points), "in tick order"
    first = min(points, key=lambda p: p["tick"])
    assert view.turning_points[0].text.startswith(
        f"tick {first['tick']} blue {math.floor(100 * first['before'] + 0.5)}% → {math.floor(100 * first['after'] + 0.5)}%")
    assert view.turning_points[0].side == (0 if first["after"] >= first["before"] else 1)
    r = renderer.hud.summary_rect
    changed = sum(screen.get_at((x, y)) != before.get_at((x, y)) for x in range(r.left, r.right, 7)
                  for y in range(r.top, r.bottom, 7))
    assert changed > 100, "the panel is drawn over the canvas"
    ui.handle(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_F2, mod=0), None)
    renderer.draw(screen, sink.scene(), ui)
    assert renderer.hud.summary is None, "F2 hides it"


def test_soccer_summary_shows_team_stats_and_possession():
    match = recorded("soccer", "4v4")
    view = summary_view(Model(match.header), match.result)
    teams = view.tables[0]
    rows = {cells[0]: cells[1:] for _, cells in teams.rows}
    stats = match.result["summary"]["stats"]["teams"]
    assert rows["passes"] == [str(t["passes"]) for t in stats]
    pct = [t["possession_pct"] for t in stats]
    assert None not in pct and sum(pct) == pytest.approx(100, abs=0.2)
    assert rows["possession %"] == [f"{int(v) if float(v).is_integer() else v}%" for v in pct]


def test_a_third_games_stats_render_from_their_keys():
    header = recorded("soccer", "4v4", overrides={"max_ticks": 3}).header
    model = Model(header)
    result = {"winner": 1, "end_reason": "flag_captured",
              "summary": {"stats": {"teams": [{"team": 0, "flags": 2, "carry_rate": 0.5}, {"team": 1, "flags": 3, "carry_rate": None}],
                                    "zones": [{"name": "north", "held_ticks": 40, "share": 0.125}]},
                          "turning_points": None}}
    view = summary_view(model, result)
    assert [t.title for t in view.tables] == ["teams", "zones"]
    assert view.tables[0].columns == ["", "blue", "red"]
    assert [cells for _, cells in view.tables[0].rows] == [["flags", "2", "3"], ["carry rate", "50%", "–"]]
    assert view.tables[1].columns == ["", "name", "held ticks", "share"]
    assert view.tables[1].rows == [(None, ["north", "north", "40", "0.13"])], "halves round up, as in JS"
    assert view.turning_points is None, "no win probability: no turning points to list"
    assert summary_view(model, {"winner": 0}) is None, "a result without a summary shows none"
    assert summary_view(model, {"summary": {"stats": None, "turning_points": None}}) is None
    bare = summary_view(model, {"winner": None, "summary": {"stats": None, "turning_points": []}})
    assert bare.no_stats and bare.tables == [] and bare.turning_points == []


def test_a_player_sees_the_probability_only_once_the_match_is_over(rts):
    """It is the spectators' information, as in the browser's player view."""
    sink = FrameSink()
    sink.start(rts.header)
    sink.frame(rts.frames[10])
    scene = sink.scene()
    assert win_probability(scene) == rts.frames[10]["win_prob"]
    scene.side = 0
    assert win_probability(scene) is None
    sink.finish(rts.result)
    scene = sink.scene()
    scene.side = 0
    assert win_probability(scene) == rts.frames[10]["win_prob"]


def test_a_replay_file_plays_with_the_bar_and_ends_on_its_summary(tmp_path):
    result = play_match("rts", ("scripted", "aggressive"), scenario="10v13", seed=2, sinks=[ReplayWriter(tmp_path)])
    source = ReplaySource(result["replay"], speed=50)
    client = Client(source, size=(1280, 800), fps=0)
    source.start()
    try:
        probs = set()
        deadline = time.monotonic() + 30
        while client.renderer.hud.summary is None and time.monotonic() < deadline:
            assert client.step()
            scene = client.scene
            if scene.cur is not None:
                assert client.renderer.hud.win_prob == scene.cur["win_prob"]
                probs.add(client.renderer.hud.win_prob)
        view = client.renderer.hud.summary
        assert view is not None, "the summary shows at the replay's end"
        assert client.scene.replay and client.side is None, "a replay is watched, not played"
        assert len(probs) > 3, "the bar moved during the replay"
        kills = next(cells[1:] for _, cells in view.tables[0].rows if cells[0] == "kills")
        assert kills == [str(t["kills"]) for t in result["summary"]["stats"]["teams"]]
        assert source.result["end_reason"] == result["end_reason"]
    finally:
        source.close()
        client.close()


def test_a_replay_without_win_prob_plays_without_the_bar(tmp_path):
    """A replay of a custom config (no shipped model fits it) has no ``win_prob``: the view shows
    without the bar, and the summary has its statistics but no turning points to list."""
    result = play_match("soccer", ("scripted", "aggressive"), scenario="4v4", seed=2, sinks=[ReplayWriter(tmp_path)],
                        overrides={"max_ticks": 30})
    source = ReplaySource(result["replay"], speed=50)
    client = Client(source, size=(1280, 800), fps=0)
    source.start()
    try:
        deadline = time.monotonic() + 30
        while client.renderer.hud.summary is None and time.monotonic() < deadline:
            assert client.step()
            assert client.renderer.hud.win_prob is None and client.renderer.hud.win_prob_rect is None
        view = client.renderer.hud.summary
        assert view is not None and view.turning_points is None
        assert view.tables and view.tables[0].columns == ["", "blue", "red"]
        assert client.scene.error is None
    finally:
        source.close()
        client.close()


def test_a_bad_replay_file_is_one_clear_line(tmp_path):
    with pytest.raises(ReplayError, match="no such file"):
        ReplaySource(tmp_path / "none.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a replay")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "SDL_VIDEODRIVER": "dummy"}
    out = subprocess.run([sys.executable, "-m", "web_viewer.pygame_client", str(junk)], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [f"error: {junk}: not an MCAP file (an Arena replay is an .mcap file)"]
