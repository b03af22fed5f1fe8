"""`arena play`'s pygame window: posted mouse and key events become commands that move, attack,
pass and shoot in real matches, locally and on a server seat; the drawing stays fast."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import threading
import time
from pathlib import Path

import pytest

pygame = pytest.importorskip("pygame")

from arena.games.base import ArenaError
from arena.matches import play_match
from web_viewer.hub import client_model
from web_viewer.pygame_client import (
    Client,
    Controller,
    FrameSink,
    InputContext,
    LocalSource,
    RemoteSource,
    Renderer,
    websocket_url,
)


class Recorder:
    """A sink keeping every frame (the sink of the window keeps only the newest)."""

    def __init__(self):
        self.frames = []
        self.lock = threading.Lock()

    def start(self, header):
        pass

    def take_tick(self, record):
        frame = record.frame()
        with self.lock:
            self.frames.append(frame)

    def finish(self, result):
        return None

    def events(self, **match):
        with self.lock:
            frames = list(self.frames)
        return [e for f in frames for e in f["events"] if all(e.get(k) == v for k, v in match.items())]


def post(kind, **fields):
    pygame.event.post(pygame.event.Event(kind, **fields))


def key(k, mod=0):
    post(pygame.KEYDOWN, key=k, mod=mod, unicode="")


def step_until(client, predicate, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert client.step(), "the window closed"
        if predicate():
            return True
    return False


def local(game, scenario, vs, tps, tmp_path, seed=3, **options):
    source = LocalSource.create(game, scenario, vs, ticks_per_second=tps, seed=seed, replay_dir=tmp_path, **options)
    recorder = Recorder()
    source.match.sinks.append(recorder)
    client = Client(source, size=(1280, 800), fps=60)
    source.start()
    assert source.sink.wait(lambda s: s.cur is not None, 10), "no first frame"
    step_until(client, lambda: client.info.transform is not None, 5)
    return source, client, recorder


@pytest.fixture
def windows():
    made = []
    yield made
    for source, client in made:
        source.close()
        client.close()


def mean(values):
    values = list(values)
    return sum(values) / len(values)


def test_rts_select_all_move_east_then_attack_an_enemy(tmp_path, windows):
    source, client, recorder = local("rts", "10v10", "random", 50, tmp_path)
    windows.append((source, client))
    own = list(range(10))
    key(pygame.K_a)
    client.step()
    assert sorted(client.controller.selected) == own
    state = client.scene.state
    x0 = mean(state["x"][u] for u in own)
    target = (max(state["x"][u] for u in own) + 30.5, mean(state["y"][u] for u in own) + 0.5)
    post(pygame.MOUSEBUTTONDOWN, pos=tuple(round(v) for v in client.info.transform.to_screen(*target)), button=3)
    client.step()
    order = client.sent[-1]
    assert order["type"] == "order" and order["order"] == "move" and order["units"] == own
    assert abs(order["x"] - target[0]) <= 1 and abs(order["y"] - target[1]) <= 1
    assert step_until(client, lambda: mean(source.sink.cur["state"]["x"][u] for u in own) >= x0 + 10, 10), \
        "the marines walked east"

    # Right-click an enemy: an attack order, and a marine fires at that enemy.
    step_until(client, lambda: False, 0.1)
    marine = min((h for h in client.info.hits if h.id in own), key=lambda h: h.x)
    post(pygame.MOUSEBUTTONDOWN, pos=(round(marine.x), round(marine.y)), button=1)
    post(pygame.MOUSEBUTTONUP, pos=(round(marine.x), round(marine.y)), button=1)
    client.step()
    assert client.controller.selected == [marine.id]
    # (glyphs where the last frame drew them: what the next step's events are matched against)
    me = next(h for h in client.info.hits if h.id == marine.id)
    enemy = min((h for h in client.info.hits if h.id >= 10), key=lambda h: (h.x - me.x) ** 2 + (h.y - me.y) ** 2)
    post(pygame.MOUSEBUTTONDOWN, pos=(round(enemy.x), round(enemy.y)), button=3)
    client.step()
    assert client.sent[-1] == {"type": "order", "units": [marine.id], "order": "attack", "target": enemy.id}
    assert step_until(client, lambda: recorder.events(type="shot", unit=marine.id, target=enemy.id), 10), \
        "the marine fired at the enemy it was ordered to attack"

    # Esc quits and stops the match; the game is recorded.
    key(pygame.K_ESCAPE)
    assert not client.step()
    source.close()
    assert source.result["end_reason"] == "human quit"
    assert Path(source.result["replay"]).is_file() and Path(source.result["replay"]).parent == tmp_path


def test_rts_box_select_groups_hold_and_stop(tmp_path, windows):
    source, client, _ = local("rts", "10v10", "random", 20, tmp_path, seed=1)
    windows.append((source, client))
    hits = [h for h in client.info.hits if h.id < 10]
    xs, ys = [h.x for h in hits], [h.y for h in hits]
    post(pygame.MOUSEBUTTONDOWN, pos=(round(min(xs)) - 8, round(min(ys)) - 8), button=1)
    post(pygame.MOUSEMOTION, pos=(round(max(xs)) + 8, round(max(ys)) + 8), buttons=(1, 0, 0))
    post(pygame.MOUSEBUTTONUP, pos=(round(max(xs)) + 8, round(max(ys)) + 8), button=1)
    client.step()
    assert sorted(client.controller.selected) == list(range(10)), "a box around the squad selects it (and no enemy)"
    key(pygame.K_3, pygame.KMOD_LCTRL)
    key(pygame.K_h)
    client.step()
    assert client.controller.groups[3] == client.controller.selected
    assert client.sent[-1] == {"type": "order", "units": list(range(10)), "order": "hold"}
    post(pygame.MOUSEBUTTONDOWN, pos=(5, 300), button=1)  # empty ground: clears the selection
    post(pygame.MOUSEBUTTONUP, pos=(5, 300), button=1)
    client.step()
    assert client.controller.selected == []
    key(pygame.K_s)
    client.step()
    assert client.sent[-1]["order"] == "hold", "nothing selected: no order (a hint instead)"
    assert client.controller.toasts and "select marines first" in client.controller.toasts[-1].text
    key(pygame.K_3)
    key(pygame.K_s)
    client.step()
    assert client.sent[-1] == {"type": "order", "units": list(range(10)), "order": "stop"}
    key(pygame.K_p)
    client.step()
    assert client.sent[-1] == {"type": "pause", "paused": True} and source.match.paused
    held = source.sink.cur["tick"]
    step_until(client, lambda: False, 0.4)
    assert source.sink.cur["tick"] <= held + 1 and client.scene.paused
    key(pygame.K_p)
    client.step()
    assert not source.match.paused


def test_soccer_run_pass_and_shoot(tmp_path, windows):
    source, client, recorder = local("soccer", "4v4", "random", 20, tmp_path, seed=2)
    windows.append((source, client))
    team = [0, 1, 2, 3]

    # Lock a player (Q: the next teammate), hold the right arrow: it runs east.
    key(pygame.K_q)
    client.step()
    me = client.controller.chosen
    assert client.sent[-1] == {"type": "switch", "unit": me} and me in team
    x0 = source.sink.cur["state"]["x"][me]
    key(pygame.K_RIGHT)
    client.step()
    assert client.sent[-1] == {"type": "input", "direction": "E"}
    assert step_until(client, lambda: any(f["actions"][me] == 2 for f in recorder.frames[-20:])
                      and source.sink.cur["state"]["x"][me] > x0, 10), "the controlled player ran east"
    post(pygame.KEYUP, key=pygame.K_RIGHT, mod=0)
    key(pygame.K_e)
    client.step()
    assert list(client.sent)[-2:] == [{"type": "input", "direction": None}, {"type": "switch", "unit": None}]

    # With the ball (auto control: we play the holder), a number key passes to that teammate.
    def ours():
        return source.sink.cur["state"]["ball_holder"] in team

    deadline = time.monotonic() + 12
    passed = []
    while not passed and time.monotonic() < deadline:
        assert step_until(client, ours, 12), "our team gets the ball"
        holder = source.sink.cur["state"]["ball_holder"]
        mate = next(u for u in team if u != holder)
        key(pygame.K_1 + team.index(mate))
        client.step()
        step_until(client, lambda: False, 0.2)
        passed = recorder.events(type="pass", unit=holder, to=mate) + recorder.events(type="interception", unit=holder, to=mate)
    assert passed, "a number key while holding the ball passes"

    # Space shoots.
    shots = []
    while not shots and time.monotonic() < deadline + 10:
        assert step_until(client, ours, 12), "our team gets the ball"
        key(pygame.K_SPACE)
        client.step()
        step_until(client, lambda: False, 0.2)
        shots = [e for e in recorder.events(type="shot") if e["team"] == 0]
    assert shots, "Space shoots"


@pytest.fixture
def server(tmp_path):
    from web_viewer.server import ServerOptions, start_in_thread

    server = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path))
    yield server
    server.stop()
    server.thread.join(15)


def test_remote_seat_moves_marines_and_pauses(server, windows):
    live, _, token = server.start_human_match("rts", "10v10", "random", ticks_per_second=50, seed=3)
    source = RemoteSource(f"http://127.0.0.1:{server.port}/play/{live.id}?token={token}")  # the page's URL
    client = Client(source, size=(1280, 800), fps=60)
    windows.append((source, client))
    source.start()
    assert source.sink.wait(lambda s: s.cur is not None and s.seat == 0, 15), "the seat and a first frame"
    assert step_until(client, lambda: client.info.transform is not None, 5)
    own = list(range(10))
    key(pygame.K_a)
    client.step()
    state = client.scene.state
    x0 = mean(state["x"][u] for u in own)
    target = (max(state["x"][u] for u in own) + 30.5, mean(state["y"][u] for u in own) + 0.5)
    post(pygame.MOUSEBUTTONDOWN, pos=tuple(round(v) for v in client.info.transform.to_screen(*target)), button=3)
    client.step()
    assert client.sent[-1]["order"] == "move"
    assert step_until(client, lambda: mean(source.sink.cur["state"]["x"][u] for u in own) >= x0 + 10, 10), \
        "the server's match moved the marines east"
    key(pygame.K_p)
    client.step()
    assert step_until(client, lambda: client.scene.paused, 5), "the server says the match is paused"
    assert live.paused


def test_watch_url_spectates_without_commands(server, windows):
    live, _, _ = server.start_human_match("soccer", "4v4", "random", ticks_per_second=20, seed=1)
    source = RemoteSource(f"ws://127.0.0.1:{server.port}/ws/watch/{live.id}")
    client = Client(source, size=(1000, 700), fps=60)
    windows.append((source, client))
    source.start()
    assert source.sink.wait(lambda s: s.cur is not None, 15)
    key(pygame.K_SPACE)
    key(pygame.K_p)
    assert step_until(client, lambda: client.frames > 5, 5)
    assert client.side is None and not client.sent, "a spectator sends nothing"


def test_a_forged_token_is_an_error_in_the_window(server, windows):
    live, _, _ = server.start_human_match("rts", "10v10", "random", ticks_per_second=20, seed=1)
    source = RemoteSource(f"ws://127.0.0.1:{server.port}/ws/play/{live.id}?token=forged")
    client = Client(source, size=(900, 600), fps=60)
    windows.append((source, client))
    source.start()
    assert step_until(client, lambda: client.scene.error is not None, 10)
    assert "no such seat" in client.scene.error and client.scene.status == "closed"


@pytest.mark.parametrize("game, scenario, vs, opponent", [
    ("soccer", "4v4", "random", "random"),
    # `arena play --game rts --scenario 10v10 --vs cgrl:rts_10v10`, the shipped trained team
    ("rts", "10v10", "cgrl:rts_10v10", "cgrl(name=rts_10v10)"),
])
def test_play_local_returns_the_result_and_the_replay(tmp_path, game, scenario, vs, opponent):
    from web_viewer.pygame_client import play_local

    result = play_local(game, scenario, vs, ticks_per_second=50, seed=1, replay_dir=tmp_path,
                        size="800x600", until=lambda c: c.scene is not None and c.scene.tick >= 10)
    assert result["end_reason"] == "human quit" and result["ticks"] >= 10
    assert result["teams"][0] == 'human(name=human, assist="scripted")'
    assert result["teams"][1] == opponent
    assert Path(result["replay"]).is_file()


def test_urls():
    assert websocket_url("http://h:8765/play/m3?token=abc") == ("ws://h:8765/ws/play/m3?token=abc", "play")
    assert websocket_url("https://h/watch/m3") == ("wss://h/ws/watch/m3", "watch")
    assert websocket_url("ws://h:1/ws/play/m1?token=t") == ("ws://h:1/ws/play/m1?token=t", "play")
    for bad in ("h:1/play/m1?token=t", "http://h/replay/x.mcap", "http://h/play/m1"):
        with pytest.raises(ArenaError):
            websocket_url(bad)


def test_missing_shipped_opponent_is_one_clear_error(tmp_path):
    from ai.spec import SpecError

    with pytest.raises(SpecError, match="no shipped cgrl team"):
        LocalSource.create("rts", "10v10", "cgrl:rts_nonesuch", replay_dir=tmp_path)


def headless(game, scenario, max_ticks):
    """The header and frames of a short headless match."""
    frames = []

    class Keep:
        def start(self, header):
            frames.append(header)

        def take_tick(self, record):
            frames.append(record.frame())

        def finish(self, result):
            return None

    play_match(game, ("scripted", "aggressive"), scenario=scenario, seed=1, sinks=[Keep()], overrides={"max_ticks": max_ticks})
    return frames[0], frames[1:]


def test_soccer_direction_keys_stack_and_focus_loss_releases():
    header, frames = headless("soccer", "4v4", 3)
    sink = FrameSink()
    sink.start(header)
    sink.frame(frames[0])
    scene = sink.scene()
    ctx = InputContext(scene.model, scene.state, None, [], pygame.Rect(0, 0, 800, 600), 0)
    c = Controller()
    ev = pygame.event.Event
    assert c.handle(ev(pygame.KEYDOWN, key=pygame.K_UP, mod=0), ctx) == [{"type": "input", "direction": "N"}]
    assert c.handle(ev(pygame.KEYDOWN, key=pygame.K_d, mod=0), ctx) == [{"type": "input", "direction": "E"}]
    assert c.handle(ev(pygame.KEYUP, key=pygame.K_d, mod=0), ctx) == [{"type": "input", "direction": "N"}]
    assert c.handle(ev(pygame.WINDOWFOCUSLOST), ctx) == [{"type": "input", "direction": None}]
    assert c.handle(ev(pygame.KEYUP, key=pygame.K_UP, mod=0), ctx) == []


def test_render_time_is_well_under_a_60_fps_frame():
    pygame.display.init()
    pygame.font.init()
    screen = pygame.display.set_mode((1280, 800))
    try:
        for game, scenario in (("rts", "10v13"), ("soccer", "8v8")):
            header, frames = headless(game, scenario, 80)
            sink = FrameSink()
            sink.start(header)
            renderer, ui = Renderer(), Controller()
            ui.selected = list(range(10)) if game == "rts" else []
            times = []
            for f in frames:
                sink.frame(f)
                scene = sink.scene()
                scene.side = 0
                for alpha in (0.0, 0.5):
                    scene.alpha = alpha
                    start = time.thread_time()
                    renderer.draw(screen, scene, ui, 1 / 60)
                    times.append((time.thread_time() - start) * 1000)
            times = sorted(times[5:])  # past the first frames' font set-up
            assert mean(times) < 12, f"{game} {scenario}: {mean(times):.1f} ms a frame"
    finally:
        pygame.display.quit()


def test_the_window_describes_events_by_the_kit_the_server_sent():
    header, frames = headless("soccer", "4v4", 3)
    sink = FrameSink()
    kit = client_model(header)
    kit["unit_name"] = "player {index} of {team}"
    kit["events"] = {**kit["events"], "pass": {"variants": [{"text": "{@unit} finds {@to}"}]}}
    sink.start(header, kit)
    sink.frame({**frames[0], "events": [{"type": "pass", "unit": 0, "to": 1}]})
    assert [line.text for line in sink.scene().feed] == ["player 0 of blue finds player 1 of blue"]
    sink = FrameSink()
    sink.start(header)  # a local match: the kit is the game's own
    sink.frame({**frames[0], "events": [{"type": "pass", "unit": 0, "to": 1}]})
    assert [line.text for line in sink.scene().feed] == ["pass blue 0 → blue 1"]


def test_the_hud_gets_each_teams_timing_from_the_loops_health(tmp_path, windows):
    source, client, recorder = local("soccer", "4v4", "random", 50, tmp_path)
    windows.append((source, client))
    assert step_until(client, lambda: source.sink.stats is not None, 5), "no team stats within 5 s"
    stats = source.sink.stats
    assert len(stats) == 2 and all({"decision_ms_mean", "decision_ms_max", "bank_left_s", "faults"} <= set(t) for t in stats)
