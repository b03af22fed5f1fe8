"""Proof by a third game: grid tag (examples/games/tag) plugs in from its own folder.

With only ``ARENA_GAME_PATH`` pointing at examples/games, and no file outside that folder written
for it, the game passes `check_game`, plays `arena match`, records replays `arena replay verify`
accepts, plays a rated `arena tournament`, and shows in the pygame client (its generic scene renderer),
from frames and live from the server.  tests/web/test_third_game_browser.py does the browser.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from arena.games import ConfigError, get_game, get_kit, list_games
from arena.testing import check_game

ROOT = Path(__file__).resolve().parents[2]
GAMES = ROOT / "examples" / "games"
TEAM_RGB = {0: (77, 163, 255), 1: (255, 94, 91)}
"""The team colours both clients draw units in (web_viewer/static/common.js, web_viewer/pygame_client/look.py)."""


@pytest.fixture(scope="module", autouse=True)
def tag_on_the_game_path() -> Iterator[None]:
    """The plug-in as a user sets it up: ARENA_GAME_PATH names the folder of games."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ARENA_GAME_PATH", str(GAMES))
        assert "tag" in {g.name for g in list_games()}
        yield


def _arena(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "ARENA_GAME_PATH": str(GAMES)}
    return subprocess.run([sys.executable, "-m", "arena.cli", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)


def _frames(scenario: str, teams: tuple[str, str], seed: int, folder: Path | None = None) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The header and frames of a headless tag match (recorded into `folder` when given)."""
    from arena.matches import play_match

    kept: list[dict[str, Any]] = []

    class Keep:
        def start(self, header: dict[str, Any]) -> None:
            kept.append(header)

        def take_tick(self, record: Any) -> None:
            kept.append(record.frame())

        def finish(self, result: dict[str, Any]) -> None:
            return None

    sinks: list[Any] = [Keep()]
    if folder is not None:
        from replays import ReplayWriter

        sinks.append(ReplayWriter(folder, name="tag-fixture"))
    play_match("tag", teams, scenario=scenario, seed=seed, sinks=sinks)
    return kept[0], kept[1:]


def test_the_game_is_found_on_the_path_and_passes_check_game():
    report = check_game("tag", seeds=(0, 1))
    assert set(report["scenarios"]) == {"3v3", "duel"} and all(s["ticks"] > 0 for s in report["scenarios"].values())
    assert get_game("tag").rules_id == "tag_v1"
    model = get_kit("tag").client_model({"game": "tag", "unit_teams": [0, 1], "config": {"width": 5, "height": 3, "players": 1}})
    assert model["view"] == "scene" and model["scene"]["units"] == {"x": "x", "y": "y", "alive": "alive"}
    assert model["scene"]["width"] == 5 and len(model["scene"]["rects"]) == 4


def test_a_bad_game_path_is_one_clear_error(tmp_path, monkeypatch):
    from arena.games import _load_plugins

    monkeypatch.setenv("ARENA_GAME_PATH", str(tmp_path / "nowhere"))
    with pytest.raises(ConfigError, match="ARENA_GAME_PATH: .*nowhere is not a folder"):
        _load_plugins()
    broken = tmp_path / "broken_game"
    broken.mkdir()
    (broken / "__init__.py").write_text("raise RuntimeError('half written')\n")
    monkeypatch.setenv("ARENA_GAME_PATH", str(tmp_path))
    for _ in range(2):  # a broken game stays an error: it is not marked loaded
        with pytest.raises(ConfigError, match="the game 'broken_game' .* failed to load: RuntimeError: half written"):
            _load_plugins()


def test_arena_match_records_a_replay_that_verifies(tmp_path):
    played = _arena("match", "--game", "tag", "--teams", "dash", "random", "--seed", "1", "--json",
                    "--replay-dir", str(tmp_path))
    assert played.returncode == 0, played.stderr
    result = json.loads(played.stdout)
    assert result["rules"] == "tag_v1" and result["ticks"] > 0 and result["end_reason"] in ("target_score", "elimination", "max_ticks")
    replay = Path(result["replay"])
    assert replay.is_file()
    verified = _arena("replay", "verify", str(replay))
    assert verified.returncode == 0 and "all" in verified.stdout and "state hashes match" in verified.stdout, verified.stdout + verified.stderr


def test_arena_tournament_rates_the_tag_teams(tmp_path):
    played = _arena("tournament", "--game", "tag", "--scenario", "duel", "--teams", "dash", "random",
                    "--games", "2", "--runner", "serial", "--out", str(tmp_path / "t"), "--json")
    assert played.returncode == 0, played.stderr
    summary = json.loads(played.stdout)
    assert summary["matches_played"] == 2 and summary["matches_failed"] == 0
    standings = {row["team"]: row for row in summary["standings"]}
    assert set(standings) == {"dash", "random"}
    assert all(isinstance(row["rating"], float) for row in standings.values())


def test_the_pygame_client_draws_the_units_with_the_generic_renderer():
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    pygame = pytest.importorskip("pygame")
    from web_viewer.pygame_client import Controller, FrameSink, Renderer

    header, frames = _frames("3v3", ("random", "random"), seed=2)
    pygame.display.init()
    pygame.font.init()
    try:
        screen = pygame.display.set_mode((1000, 700))
        sink = FrameSink()
        sink.start(header)
        sink.frame(frames[0])
        scene = sink.scene()
        info = Renderer().draw(screen, scene, Controller())
        assert info.units_drawn == 6 and len(info.hits) == 6
        for hit in info.hits:
            team = header["unit_teams"][hit.id]
            assert tuple(screen.get_at((round(hit.x - hit.r / 2), round(hit.y)))[:3]) == TEAM_RGB[team]
    finally:
        pygame.display.quit()


def test_the_pygame_client_watches_a_live_tag_match_from_the_server():
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    pytest.importorskip("pygame")
    import time

    from web_viewer.pygame_client import Client, RemoteSource
    from web_viewer.server import ServerOptions, start_in_thread

    server = start_in_thread(ServerOptions(port=0, write_replays=False))
    source = client = None
    try:
        live = server.start_match("tag", "3v3", ("random", "dash"), 20.0, seed=3)
        source = RemoteSource(f"ws://127.0.0.1:{server.port}/ws/watch/{live.id}")
        client = Client(source, size=(900, 600), fps=60)
        source.start()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and not (client.frames > 5 and client.info.units_drawn == 6):
            assert client.step(), "the window closed"
        assert client.info.units_drawn == 6 and client.scene.model.kit["view"] == "scene"
        assert client.scene.error is None
    finally:
        if source is not None:
            source.close()
        if client is not None:
            client.close()
        server.stop()
        server.thread.join(10)


def test_an_installed_distribution_registers_its_game_by_an_entry_point(tmp_path, monkeypatch):
    import importlib.metadata

    import arena.games as registry

    (tmp_path / "entry_point_tag.py").write_text(
        "from arena.games import register\nfrom tag import Tag, TagKit\n\n\n"
        "class EntryTag(Tag):\n    name = 'entry_tag'\n\n\nregister(EntryTag(), TagKit())\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    points = [importlib.metadata.EntryPoint("entry_tag", "entry_point_tag", registry.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(registry, "entry_points", lambda group: points if group == registry.ENTRY_POINT_GROUP else [])
    monkeypatch.setitem(registry._scanned, "entry_points", False)
    try:
        assert get_game("entry_tag").rules_id == "entry_tag_v1"
        assert get_kit("entry_tag").view == "scene"
    finally:
        registry._GAMES.pop("entry_tag_v1", None)
        registry._KITS.pop("entry_tag", None)
        registry._plugins_loaded.discard("entry:entry_tag")
    points[:] = [importlib.metadata.EntryPoint("missing", "no_such_game_module", registry.ENTRY_POINT_GROUP)]
    registry._scanned["entry_points"] = False
    for _ in range(2):  # a broken game stays an error: it is not marked loaded
        with pytest.raises(ConfigError, match="arena.games: the game 'no_such_game_module' .* failed to load"):
            get_game("rts")


def test_random_plays_any_game_and_is_listed_for_each():
    from ai.registry import ANY_GAME, list_teams, make_team

    assert {(e.name, e.game) for e in list_teams("tag")} == {("dash", "tag"), ("random", "tag")}
    everything = list_teams()
    assert not [e for e in everything if e.game == ANY_GAME]
    assert {("random", "rts"), ("random", "soccer"), ("random", "tag")} <= {(e.name, e.game) for e in everything}
    assert make_team("random(seed=3)", "tag").spec == "random(seed=3)"
