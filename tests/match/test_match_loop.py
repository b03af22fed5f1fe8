"""The match loop: determinism, time budgets, faults, forfeits, sinks, clocks."""

import os
import sys
import threading
import time
from pathlib import Path

import pytest

from ai.random_team import RandomTeam
from ai.registry import make_team
from ai.team import Team
from arena.match import Match, MatchSetup, TimeBudget
from arena.matches import new_match, play_match

BOTS = Path(__file__).parent / "bots"
FAST = TimeBudget(tick_ms=50, bank_s=0.1, max_faults=3)


class Recorder:
    def start(self, header):
        self.header = header
        self.frames = []

    def take_tick(self, record):
        self.frames.append(record.frame())

    def finish(self, result):
        self.result = result
        return {"recorded_frames": len(self.frames)}


class Sleeper(Team):
    def act(self, observation):
        time.sleep(3600)


class Raiser(Team):
    def act(self, observation):
        raise RuntimeError("boom")


class Garbage(Team):
    def act(self, observation):
        return "hello"


class Thief(Team):
    """Sends actions for the other team's units, and bad values for its own."""

    def act(self, observation):
        own = observation["units"].tolist()
        other = [u for u in range(len(observation["x"])) if u not in own]
        return {other[0]: 1, own[0]: float("nan"), own[1]: 10**5000, own[2]: 1}


def run(teams, game="rts", scenario="10v10", seed=1, budget=FAST, max_ticks=60, sinks=None, **options):
    recorder = Recorder()
    setup = MatchSetup(game=game, teams=("a", "b"), scenario=scenario, seed=seed,
                       overrides={"max_ticks": max_ticks}, budget=budget, **options)
    result = Match(setup, [recorder, *(sinks or [])], teams).run()
    return result, recorder


def events_of(recorder, kind):
    return [e for f in recorder.frames for e in f["events"] if e["type"] == kind]


def test_same_seed_same_specs_same_result_and_frames():
    a = play_match("rts", ["random", "random(seed=4)"], scenario="10v10", seed=9, sinks=[r1 := Recorder()],
                   overrides={"max_ticks": 80})
    b = play_match("rts", ["random", "random(seed=4)"], scenario="10v10", seed=9, sinks=[r2 := Recorder()],
                   overrides={"max_ticks": 80})
    assert r1.frames == r2.frames
    assert r1.header["initial"] == r2.header["initial"]
    strip = lambda r: {k: v for k, v in r.items() if k != "timing"}
    assert strip(a) == strip(b)
    c = play_match("rts", ["random", "random(seed=4)"], scenario="10v10", seed=10, overrides={"max_ticks": 80})
    assert c["final_hash"] != a["final_hash"]


def test_a_team_that_sleeps_forever_forfeits_and_does_not_hang_the_match():
    started = time.perf_counter()
    result, recorder = run([Sleeper(), RandomTeam()])
    elapsed = time.perf_counter() - started
    assert result["end_reason"] == "forfeit" and result["winner"] == 1
    assert result["forfeit"]["team"] == 0
    faults = events_of(recorder, "team_fault")
    assert faults[0]["reason"].startswith("no answer within 150 ms")
    assert "still running an earlier call" in faults[1]["reason"]
    assert elapsed < 2.0
    assert result["stats"]["teams"][0]["timeouts"] == 1


def test_a_raising_team_is_recorded_with_the_reason_and_forfeits():
    result, recorder = run([RandomTeam(), Raiser()])
    assert (result["winner"], result["end_reason"], result["ticks"]) == (0, "forfeit", 3)
    assert [e["reason"] for e in events_of(recorder, "team_fault")] == ["raised RuntimeError: boom"] * 3
    assert result["forfeit"] == {"team": 1, "reason": "raised RuntimeError: boom"}


def test_garbage_replies_are_faults():
    result, recorder = run([Garbage(), RandomTeam()])
    assert result["end_reason"] == "forfeit"
    assert "malformed reply" in events_of(recorder, "team_fault")[0]["reason"]


def test_actions_for_units_a_team_does_not_own_are_refused_without_a_fault():
    result, recorder = run([Thief(), RandomTeam()], max_ticks=5)
    assert result["end_reason"] == "max_ticks"
    assert not events_of(recorder, "team_fault")
    reasons = [e["reason"] for e in events_of(recorder, "invalid_action")[:3]]
    assert reasons == ["unit 10 is not one of this team's units", "action is not an integer", "action is not an integer"]
    # The good entry of a partly bad reply is played: unit 2 moves north.
    assert recorder.frames[0]["actions"][:3] == [0, 0, 1]


def test_the_noop_policy_keeps_playing_after_the_fault_limit():
    budget = TimeBudget(tick_ms=50, bank_s=0.1, max_faults=2, on_max_faults="noop")
    result, recorder = run([Raiser(), RandomTeam()], budget=budget, max_ticks=20)
    assert result["end_reason"] == "max_ticks" and result["ticks"] == 20
    assert len(events_of(recorder, "team_fault")) == 2
    assert len(events_of(recorder, "team_disabled")) == 1


def test_a_slow_answer_within_the_bank_is_used_and_charged():
    class Slow(Team):
        def act(self, observation):
            time.sleep(0.06)
            return [1] * len(observation["units"])

    budget = TimeBudget(tick_ms=20, bank_s=1.0)
    result, recorder = run([Slow(), RandomTeam()], budget=budget, max_ticks=3)
    stats = result["stats"]["teams"][0]
    assert stats["overruns"] == 3 and stats["faults"] == 0
    assert 0.7 < result["timing"]["teams"][0]["bank_left_s"] < 0.9
    assert all(a == 1 for a in recorder.frames[0]["actions"][:10])


def test_a_failing_sink_is_detached_and_reported():
    class Broken:
        def start(self, header):
            pass

        def take_tick(self, record):
            raise OSError("disk full")

        def finish(self, result):
            pass

    result, recorder = run([RandomTeam(), RandomTeam()], max_ticks=10, sinks=[Broken()])
    assert result["ticks"] == 10 and len(recorder.frames) == 10
    assert result["sink_errors"] == ["Broken: OSError: disk full"]
    assert result["recorded_frames"] == 10


def test_sinks_get_the_tick_records_and_share_one_frame():
    """Sinks get TickRecords, held as long as they like; a record builds its frame once, whichever
    sink asks first, and a frame built late (after the match) is the same data."""
    class Holder:
        def start(self, header):
            self.header = header
            self.records = []

        def take_tick(self, record):
            self.records.append(record)

        def finish(self, result):
            pass

    holder, late = Holder(), Holder()
    result, recorder = run([RandomTeam(), RandomTeam()], max_ticks=12, sinks=[holder])
    assert [r.tick for r in holder.records] == list(range(1, 13)) == [f["tick"] for f in recorder.frames]
    assert all(r.frame() is f for r, f in zip(holder.records, recorder.frames))
    # Alone, a record sink's frames are built only when asked, after the match here: the same data.
    setup = MatchSetup(game="rts", teams=("a", "b"), scenario="10v10", seed=1, overrides={"max_ticks": 12}, budget=FAST)
    Match(setup, [late], [RandomTeam(), RandomTeam()]).run()
    assert all(r.built_frame is None for r in late.records)
    assert [r.frame() for r in late.records] == recorder.frames


def test_an_object_that_is_not_a_sink_is_refused_at_once():
    class OldSink:
        def start(self, header):
            pass

        def frame(self, frame):
            pass

        def finish(self, result):
            pass

    setup = MatchSetup(game="rts", teams=("random", "random"))
    with pytest.raises(TypeError, match=r"OldSink is not a match sink: it has no take_tick \(a sink takes each tick's TickRecord"):
        Match(setup, [OldSink()], [RandomTeam(), RandomTeam()])
    with pytest.raises(TypeError, match="int is not a match sink: it has no start, take_tick, finish$"):
        Match(setup, [3], [RandomTeam(), RandomTeam()])


def test_real_time_clock_paces_ticks():
    started = time.perf_counter()
    result, recorder = run([RandomTeam(), RandomTeam()], max_ticks=10, ticks_per_second=50)
    assert 0.17 < time.perf_counter() - started < 1.0
    assert result["ticks"] == 10


def test_the_loops_health_is_data_taken_from_any_thread():
    class Slow(Team):
        def act(self, observation):
            time.sleep(0.03)
            return [0] * len(observation["units"])

    setup = MatchSetup(game="rts", teams=("slow", "random"), overrides={"max_ticks": 8}, ticks_per_second=100,
                       budget=TimeBudget(tick_ms=10, bank_s=5.0))
    match = Match(setup, teams=[Slow(), RandomTeam()])
    before = match.health()
    assert (before.ticks_timed, before.lateness_ms, before.late_ticks, before.teams) == (0, (), 0, ())
    seen = []

    def watch():
        for _ in range(40):
            seen.append(match.health())
            time.sleep(0.005)

    watcher = threading.Thread(target=watch)
    watcher.start()
    result = match.run()
    watcher.join()
    health = match.health()
    assert health.ticks_timed == result["ticks"] == 8 and len(health.lateness_ms) == 8
    assert health.late_ticks == 8 and len(health.late_tick_overrun_ms) == 8  # every tick overran its 10 ms
    # Each late tick ended before the slow team's deadline (its budget and its bank).
    assert all(ms < 0 for ms in health.late_tick_overrun_ms)
    assert [t["faults"] for t in health.teams] == [0, 0] and health.teams[0]["decision_ms_mean"] >= 25
    assert health.last_tick_at >= before.last_tick_at
    assert [h.ticks_timed for h in seen] == sorted(h.ticks_timed for h in seen)  # snapshots, in order
    with pytest.raises(AttributeError):
        health.late_ticks = 0  # frozen


def test_commands_reach_a_seat_that_takes_them():
    class Commanded(RandomTeam):
        def __init__(self):
            super().__init__()
            self.commands = []

        def push(self, command):
            self.commands.append(command)

    human, plain = Commanded(), RandomTeam()
    match = Match(MatchSetup(game="rts", teams=("human", "random")), teams=[human, plain])
    assert match.command(0, {"type": "stop"}) is True and human.commands == [{"type": "stop"}]
    assert match.command(1, {"type": "stop"}) is False  # this team takes no commands
    assert match.command(2, {"type": "stop"}) is False and match.command(-1, {"type": "stop"}) is False


def test_stop_from_another_thread_ends_the_match():
    setup = MatchSetup(game="rts", teams=("random", "random"), overrides={"max_ticks": 10_000}, ticks_per_second=200)
    match = new_match(setup)
    threading.Timer(0.1, match.stop, args=("server shutdown",)).start()
    result = match.run()
    assert result["end_reason"] == "server shutdown" and result["winner"] is None
    assert 0 < result["ticks"] < 10_000


def test_statistics_cover_teams_and_game():
    result = play_match("rts", ["random", "random"], seed=2, overrides={"max_ticks": 30})
    assert {"overruns", "timeouts", "faults"} <= set(result["stats"]["teams"][0])
    assert {"decision_ms_mean", "decision_ms_max"} <= set(result["timing"]["teams"][0])
    assert {"shots", "damage", "kills"} <= set(result["stats"]["game"])


def bot(mode, from_tick):
    return make_team(f"process(cmd='{sys.executable} {BOTS / 'misbehaving_bot.py'} {mode} {from_tick}')", "rts")


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as stat:
        return stat.read().split()[2] != "Z"


def test_a_subprocess_bot_that_dies_mid_match_forfeits_and_is_reaped():
    team = bot("exit", 5)
    result, recorder = run([team, RandomTeam()])
    assert result["end_reason"] == "forfeit" and result["winner"] == 1
    reason = events_of(recorder, "team_fault")[0]["reason"]
    assert "bot exited with code 3: about to exit" in reason
    assert recorder.frames[0]["actions"][:10] == [0] * 10


def test_a_subprocess_bot_printing_junk_gets_faults():
    result, recorder = run([bot("junk", 2), RandomTeam()])
    assert result["end_reason"] == "forfeit"
    assert "reply is not JSON" in events_of(recorder, "team_fault")[0]["reason"]


def test_a_hanging_subprocess_bot_is_killed_with_its_process_group():
    team = bot("hang", 3)
    started = time.perf_counter()
    holder = {}
    original_reset = team.reset

    def reset(info, seed):
        original_reset(info, seed)
        holder["pid"] = team.pid

    team.reset = reset
    result, recorder = run([team, RandomTeam()])
    assert result["end_reason"] == "forfeit"
    assert time.perf_counter() - started < 3.0
    assert not _alive(holder["pid"])


def test_a_flooding_bot_is_cut_off_at_the_reply_cap():
    result, recorder = run([bot("flood", 2), RandomTeam()])
    assert result["end_reason"] == "forfeit"
    assert any("longer than 64 KiB" in e["reason"] for e in events_of(recorder, "team_fault"))


def test_a_bot_that_never_starts_is_a_fault_at_reset():
    budget = TimeBudget(tick_ms=50, bank_s=0.1, setup_s=0.3, max_faults=1)
    result, recorder = run([bot("silent_start", 0), RandomTeam()], budget=budget)
    assert result["end_reason"] == "forfeit" and result["ticks"] == 0


def test_the_example_bot_plays_a_whole_match():
    example = Path(__file__).resolve().parents[2] / "examples" / "bots" / "nearest_enemy_bot.py"
    team = make_team(f"process(cmd='{sys.executable} {example}')", "rts")
    result, recorder = run([team, RandomTeam()], max_ticks=300, budget=TimeBudget())
    assert result["winner"] == 0 and result["end_reason"] == "elimination"
    assert not events_of(recorder, "team_fault")


@pytest.mark.parametrize("spec, message", [
    ("nonesuch", "unknown team 'nonesuch'"),
    ("random(sed=3)", "has no argument 'sed'"),
    ("random(seed=3", "expected name(key=value, ...)"),
])
def test_bad_team_specs_are_clear_errors(spec, message):
    from ai.spec import SpecError

    with pytest.raises(SpecError) as caught:
        make_team(spec, "rts")
    assert message in str(caught.value)
