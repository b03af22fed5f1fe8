"""The misbehaving-bot matrix: each way a team can fail, as a real subprocess bot and in process.

Every behaviour is played under both policies of `TimeBudget.on_max_faults` against a team that
holds, and every match must:

- end as the policy says: "forfeit" ends it as team 0's loss at its third fault; "noop" closes
  the team at its third fault (`team_disabled`) and plays its no-ops to ``max_ticks``;
- record the faults the loop records (``team_fault`` with a reason naming the cause);
- finish every late tick (one in which a team overran its tick budget) within its deadline
  (budget + bank) + 20 ms, as the loop measures it (`Match.health().late_tick_overrun_ms`), with
  `LATE_MARGIN_MS` more for this shared 2-core machine;
- tear down (end + close of both teams, `result["timing"]["teardown_seconds"]`) within 1 s;
- leave no process of the bot running and no zombie of this process (orphans of a bot belong
  to init, which reaps them in its own time: they must be gone within `ORPHANS_REAPED_S`).

In-process teams (`ai.team.Team` on the match's worker thread) get the nearest analogue:

| behaviour | subprocess bot (tests/fault/bots/matrix_bot.py) | in-process team |
|---|---|---|
| sleeps forever | sleeps | blocks until closed |
| busy-loops from tick 5 | spins a CPU | spins in pure Python (shares the GIL) until closed |
| exits at a random tick | exits with status 3 | raises SystemExit on every later call |
| killed at a random tick | SIGKILL from this test | its worker thread is stopped by an exception raised into it |
| floods stdout | 10 MB without a newline, or 20,000 junk lines, a tick | returns a 10 M list, a 1 M map, a 50 MB string |
| never reads stdin | its stdin pipe fills | returns a reply that blocks when read |
| allocates 2 GiB | capped address space: MemoryError | raises MemoryError (no cap in process) |
| fork bomb | forks until its process cap refuses | not applicable: it would fork the server |
| floods stderr | past 1 MiB its stderr is closed | not applicable |

The garbage corpus (tests/fault/bots/garbage_corpus.py, reproducible from `CORPUS_SEED`) is read
whole by the reply path (10,000 items), sent through a real bot's pipe (`PIPE_ITEMS` of them) and
returned by an in-process team (10,000); hostile Python objects go in process only.  Larger runs:
bench/bot_matrix.py.
"""

from __future__ import annotations

import ctypes
import gc
import importlib.util
import numbers
import os
import random
import signal
import sys
import threading
import time
from collections.abc import Sequence
from decimal import Decimal
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from ai.process import BotError, ProcessTeam, decode_reply, process_table
from ai.process_cap import enforcement, memory_enforcement
from ai.registry import make_team
from ai.team import Team
from arena.match import Match, MatchSetup, TimeBudget
from arena.match.actions import MalformedReply, sanitize_actions
from arena.testing.skips import missing

BOTS = Path(__file__).parent / "bots"


def _load(name):
    """A module of the bots' folder (the bots import it as a plain module beside them)."""
    spec = importlib.util.spec_from_file_location(f"fault_bots.{name}", BOTS / f"{name}.py")
    module = sys.modules[spec.name] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


garbage_corpus = _load("garbage_corpus")

LATE_FLOOR_MS = 20.0
LATE_MARGIN_MS = 25.0
"""Scheduling noise allowed on top of the floor: 2 cores shared with other jobs.  Asking the two
teams one after the other (the bug this suite found) overran by a whole deadline, 150 ms."""
TEARDOWN_S = 1.0

pytestmark = pytest.mark.flaky(reruns=2, only_rerun=["late ticks over the deadline", "teardown took"])
"""A wall-clock bound on a shared machine misses now and then (CI once saw one late tick of 80 ms
while its neighbours were busy); a real regression, such as asking the teams one after the other,
misses it every time, so a test fails only if three runs in a row miss it."""
ORPHANS_REAPED_S = 5.0
"""This sandbox's init reaps orphans about every 2 s."""
MAX_TICKS = 40
CORPUS_SEED = 20261212
PIPE_ITEMS = 3_000
RNG = random.Random(CORPUS_SEED)
EXIT_TICK, KILL_TICK, IN_EXIT_TICK, IN_KILL_TICK = (RNG.randint(2, 15) for _ in range(4))


def budget(policy: str, **changes) -> TimeBudget:
    return TimeBudget(**{"tick_ms": 50, "bank_s": 0.1, "setup_s": 10, "max_faults": 3, "on_max_faults": policy,
                         **changes})


class Holder(Team):
    """Plays HOLD: passive, so the match lasts to max_ticks unless a team forfeits."""

    def act(self, observation):
        return [0] * len(observation["units"])


class Recorder:
    def start(self, header):
        self.frames = []

    def take_tick(self, record):
        self.frames.append(record.frame())

    def finish(self, result):
        return None


class AtTick:
    """A sink that calls `action()` once, when the frame of `tick` is out (before tick `tick` is asked)."""

    def __init__(self, tick, action):
        self.tick, self.action = tick, action

    def start(self, header):
        pass

    def take_tick(self, record):
        frame = record.frame()
        if frame["tick"] == self.tick:
            self.action()

    def finish(self, result):
        return None


class GoneOnceDisabled:
    """A sink checking, after every tick from the one that disabled the team, that none of the
    bot's processes runs (the 'noop' policy kills the bot then, not at the end of the match)."""

    def __init__(self, team):
        self.team, self.disabled_at, self.running = team, None, []

    def start(self, header):
        pass

    def take_tick(self, record):
        frame = record.frame()
        if any(e["type"] == "team_disabled" for e in frame["events"]):
            self.disabled_at = frame["tick"]
        if self.disabled_at is not None:
            self.running += [p for p in processes() if p["pgid"] == self.team.pid and p["state"] != "Z"]

    def finish(self, result):
        return None


class GroupPeak:
    """A sink counting, after every tick, the processes in a bot's process group."""

    def __init__(self, team):
        self.team, self.peak = team, 0

    def start(self, header):
        pass

    def take_tick(self, record):
        self.peak = max(self.peak, len([p for p in processes() if p["pgid"] == self.team.pid]))

    def finish(self, result):
        return None


def play(team, policy, max_ticks=MAX_TICKS, sinks=(), opponent=None, **budget_changes):
    recorder = Recorder()
    setup = MatchSetup(game="rts", teams=("misbehaving", "holder"), scenario="10v10", seed=3,
                       overrides={"max_ticks": max_ticks}, budget=budget(policy, **budget_changes))
    match = Match(setup, [recorder, *sinks], [team, opponent or Holder()])
    result = match.run()
    return result, recorder.frames, match


def faults(frames, team=0):
    """(tick asked, reason) of each fault of `team`."""
    return [(f["tick"] - 1, e["reason"]) for f in frames for e in f["events"]
            if e["type"] == "team_fault" and e["team"] == team]


def events(frames, kind, team=0):
    return [e for f in frames for e in f["events"] if e["type"] == kind and e.get("team") == team]


# -- processes, from /proc ---------------------------------------------------------------------
def processes():
    return [{"pid": pid, "state": state, "ppid": ppid, "pgid": pgid} for pid, state, ppid, pgid in process_table()]


def assert_nothing_left(pgid):
    """No process of the group `pgid` runs, no zombie is this process's, and init reaps the rest."""
    left = [p for p in processes() if p["pgid"] == pgid]
    assert [p for p in left if p["state"] != "Z"] == [], f"processes of bot group {pgid} still run"
    assert [p for p in processes() if p["ppid"] == os.getpid() and p["state"] == "Z"] == []
    deadline = time.monotonic() + ORPHANS_REAPED_S
    while left and time.monotonic() < deadline:
        time.sleep(0.05)
        left = [p for p in processes() if p["pgid"] == pgid]
    assert left == [], f"{len(left)} zombies of bot group {pgid} not reaped within {ORPHANS_REAPED_S} s"


def assert_timing(match, result, late_expected):
    overruns = list(match.health().late_tick_overrun_ms)
    if late_expected:
        assert overruns, "a team overran its tick budget, but no late tick was recorded"
    assert max(overruns, default=0.0) <= LATE_FLOOR_MS + LATE_MARGIN_MS, f"late ticks over the deadline: {overruns}"
    assert result["timing"]["teardown_seconds"] <= TEARDOWN_S, f"teardown took {result['timing']['teardown_seconds']} s"


def assert_policy(result, frames, policy, reason, first_tick=None, every_fault=False):
    """The match ended as `policy` says, after three faults, the first (or every one) of which
    names `reason`."""
    seen = faults(frames)
    assert len(seen) == 3, seen
    assert all(reason in r for _, r in (seen if every_fault else seen[:1])), seen
    if first_tick is not None:
        assert seen[0][0] == first_tick, seen
    if policy == "forfeit":
        assert (result["end_reason"], result["winner"], result["forfeit"]["team"]) == ("forfeit", 1, 0)
        assert result["ticks"] == seen[-1][0] + 1 and len(events(frames, "forfeit")) == 1
    else:
        assert (result["end_reason"], result["ticks"], result["forfeit"]) == ("max_ticks", MAX_TICKS, None)
        assert len(events(frames, "team_disabled")) == 1
        assert all(f["actions"][:10] == [0] * 10 for f in frames[seen[-1][0] + 1:])


# -- subprocess bots ---------------------------------------------------------------------------
def bot(mode, from_tick, **args):
    extra = "".join(f", {key}={value}" for key, value in args.items())
    return make_team(f"process(cmd='{sys.executable} {BOTS / 'matrix_bot.py'} {mode} {from_tick}'{extra})", "rts")


SUBPROCESS_CASES = {
    # name: (mode, from tick, fragment of the first fault's reason, tick of the first fault, late tick expected)
    "sleeps forever": ("sleep", 3, "no answer within 150 ms", 3, True),
    "busy-loops from tick 5": ("spin", 5, "no answer within 150 ms", 5, True),
    "exits at a random tick": ("exit", EXIT_TICK, "bot exited with code 3: matrix_bot: exiting on purpose", EXIT_TICK, False),
    "floods stdout": ("flood", 2, "reply longer than 64 KiB", 2, False),
    "floods stdout with lines": ("flood_lines", 2, "reply is not JSON", 2, False),
    "never reads stdin": ("no_stdin", 2, "no answer within", None, True),
    "allocates 2 GiB": ("alloc", 2, "bot exited with code 1 (its address space is capped at 512 MiB): MemoryError", 2, False),
    "floods stderr": ("flood_err", 0, "(it wrote more than 1 MiB to stderr, which was then closed)", None, False),
}
GONE = ("exit", "alloc", "flood_err", "forkbomb")
"""Modes in which the bot is gone: every fault, from the first, must say why."""


@pytest.mark.parametrize("policy", ["forfeit", "noop"])
@pytest.mark.parametrize("case", list(SUBPROCESS_CASES))
def test_subprocess_bot(case, policy):
    mode, from_tick, reason, first_tick, late = SUBPROCESS_CASES[case]
    team = bot(mode, from_tick)
    gone = GoneOnceDisabled(team)
    result, frames, match = play(team, policy, sinks=[gone])
    assert_policy(result, frames, policy, reason, first_tick, every_fault=mode in GONE)
    assert_timing(match, result, late)
    assert gone.running == []
    assert_nothing_left(team.pid)


@pytest.mark.parametrize("policy", ["forfeit", "noop"])
def test_subprocess_bot_killed_from_outside_at_a_random_tick(policy):
    team = bot("play", 0)
    killer = AtTick(KILL_TICK, lambda: os.kill(team.pid, signal.SIGKILL))
    result, frames, match = play(team, policy, sinks=[killer])
    assert_policy(result, frames, policy, "bot was killed by signal 9", KILL_TICK, every_fault=True)
    assert_timing(match, result, late_expected=False)
    assert_nothing_left(team.pid)


def test_a_team_object_replayed_after_a_flood_starts_clean():
    """A match that ended while the rest of an over-long reply was being dropped leaves nothing
    for the next match of the same team object (its first reply is not dropped with it)."""
    team = bot("flood", 0)
    for _ in range(2):
        result, frames, match = play(team, "forfeit", setup_s=2.0)
        assert faults(frames)[0] == (0, "raised BotError: reply longer than 64 KiB")


@pytest.mark.skipif(enforcement() is None, reason="no process cap can be enforced here (root without a writable pids cgroup)")
@pytest.mark.parametrize("policy", ["forfeit", "noop"])
def test_a_fork_bomb_is_held_at_the_process_cap(policy):
    team = bot("forkbomb", 2, max_processes=24)
    peak = GroupPeak(team)
    result, frames, match = play(team, policy, sinks=[peak])
    # cgroup: exact; rlimit: the user's other threads come and go while the bot runs.
    slack = 0 if team.process_cap == "cgroup" else 8
    assert 16 <= peak.peak <= 24 + slack, peak.peak
    reason = "(it reached its cap of 24 processes)" if team.process_cap == "cgroup" else "Resource temporarily unavailable"
    assert_policy(result, frames, policy, reason, 2, every_fault=True)
    assert_timing(match, result, late_expected=False)
    assert_nothing_left(team.pid)


@pytest.mark.parametrize("policy", ["forfeit", "noop"])
def test_children_holding_more_than_the_memory_cap_together_fail_the_bot(policy):
    """Four children of 200 MiB each pass no process's address-space cap, but together they pass
    the bot's memory cap of 512 MiB: the kernel kills one, and the fault names the cap."""
    if memory_enforcement() is None:
        missing("no memory cgroup can be made here (root with the cgroup v1 memory hierarchy writable)")
    team = bot("alloc_children", 2)
    result, frames, match = play(team, policy, tick_ms=10_000)
    assert team.memory_cap == "cgroup"
    reason = ("bot exited with code 5 (its processes together reached their memory cap of 512 MiB): "
              "matrix_bot: a child was killed by signal 9")
    assert_policy(result, frames, policy, reason, 2, every_fault=True)
    assert_nothing_left(team.pid)


@pytest.mark.skipif(enforcement() != "cgroup", reason="only a cgroup knows the processes that left the bot's group")
def test_a_child_that_left_the_bot_process_group_is_killed_too(tmp_path):
    pid_file = tmp_path / "daemon.pid"
    team = make_team(f"process(cmd='{sys.executable} {BOTS / 'matrix_bot.py'} daemon 2 {pid_file}')", "rts")
    result, frames, match = play(team, "forfeit")
    assert_policy(result, frames, "forfeit", "bot exited with code 4", 2, every_fault=True)
    daemon = int(pid_file.read_text())
    assert [p["state"] for p in processes() if p["pid"] == daemon] in ([], ["Z"])
    assert_nothing_left(team.pid)


def test_both_teams_late_in_the_same_tick_cost_one_deadline():
    """Both teams are asked at once: two sleepers cost the tick one deadline, not two."""
    sleeper = InSleep(3)
    result, frames, match = play(bot("sleep", 3), "forfeit", opponent=sleeper)
    assert result["end_reason"] == "forfeit"
    assert faults(frames, 0)[0] == (3, "no answer within 150 ms")
    assert faults(frames, 1)[0] == (3, "no answer within 150 ms")
    assert_timing(match, result, late_expected=True)


def test_a_bot_with_a_full_output_pipe_is_killed_and_reaped_within_a_second():
    """The end of a match finds the bot blocked writing 10 MB: close still kills and reaps it."""
    team = bot("flood", 0)
    result, frames, match = play(team, "forfeit")
    started = time.perf_counter()
    team.close()  # a second close is a no-op
    assert time.perf_counter() - started < 0.1
    assert result["timing"]["teardown_seconds"] <= TEARDOWN_S
    assert_nothing_left(team.pid)


# -- in-process teams --------------------------------------------------------------------------
class Misbehaving(Team):
    """Holds until `from_tick`, then `misbehave`s; `close` releases whatever it blocks on."""

    def __init__(self, from_tick):
        self.from_tick = from_tick
        self.released = threading.Event()

    def act(self, observation):
        if observation["tick"] >= self.from_tick:
            return self.misbehave(observation)
        return [0] * len(observation["units"])

    def close(self):
        self.released.set()


class InSleep(Misbehaving):
    def misbehave(self, observation):
        self.released.wait()
        return [0] * len(observation["units"])


class InSpin(Misbehaving):
    def misbehave(self, observation):
        spins = 0
        while not self.released.is_set():
            spins += 1
        return [0] * len(observation["units"])


class InExit(Misbehaving):
    def misbehave(self, observation):
        raise SystemExit(3)


class InKilled(Misbehaving):
    """Its worker thread is stopped from outside (an exception raised into it) at `from_tick`."""

    def __init__(self, from_tick):
        super().__init__(from_tick)
        self.thread = None

    def act(self, observation):
        self.thread = threading.get_ident()
        return [0] * len(observation["units"])

    def kill(self):
        done = ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self.thread), ctypes.py_object(SystemExit))
        assert done == 1


class InFlood(Misbehaving):
    def __init__(self, from_tick):
        super().__init__(from_tick)
        self.floods = [[0] * 10_000_000, {unit: 0 for unit in range(1_000_000)}, "x" * 50_000_000]

    def misbehave(self, observation):
        return self.floods[(observation["tick"] - self.from_tick) % len(self.floods)]


class BlockingReply(Sequence):
    """A reply that blocks when read, as a bot's pipe blocks when nobody reads it."""

    def __init__(self, released):
        self.released = released

    def __len__(self):
        return 10

    def __getitem__(self, k):
        self.released.wait()
        raise IndexError(k)


class InBlockingReply(Misbehaving):
    def misbehave(self, observation):
        return BlockingReply(self.released)


class InAlloc(Misbehaving):
    def misbehave(self, observation):
        raise MemoryError("cannot allocate 2 GiB")


IN_PROCESS_CASES = {
    # name: (team, fragment of the first fault's reason, tick of the first fault, late tick expected)
    "sleeps forever": (lambda: InSleep(3), "no answer within 150 ms", 3, True),
    "busy-loops from tick 5": (lambda: InSpin(5), "no answer within 150 ms", 5, True),
    "exits at a random tick": (lambda: InExit(IN_EXIT_TICK), "raised SystemExit: 3", IN_EXIT_TICK, False),
    "floods its reply": (lambda: InFlood(2), "malformed reply: expected 10 actions, got 10000000", 2, False),
    "reply blocks when read": (lambda: InBlockingReply(2), "no answer within 150 ms", 2, True),
    "allocates 2 GiB": (lambda: InAlloc(2), "raised MemoryError: cannot allocate 2 GiB", 2, False),
}


@pytest.mark.parametrize("policy", ["forfeit", "noop"])
@pytest.mark.parametrize("case", list(IN_PROCESS_CASES))
def test_in_process_team(case, policy):
    make, reason, first_tick, late = IN_PROCESS_CASES[case]
    team = make()
    threads = threading.active_count()
    result, frames, match = play(team, policy)
    assert_policy(result, frames, policy, reason, first_tick)
    assert_timing(match, result, late)
    assert team.released.is_set()
    deadline = time.monotonic() + 1.0  # closed, its worker returns and ends
    while threading.active_count() > threads and time.monotonic() < deadline:
        time.sleep(0.01)
    assert threading.active_count() <= threads


@pytest.mark.parametrize("policy", ["forfeit", "noop"])
def test_in_process_team_whose_worker_is_killed_at_a_random_tick(policy):
    team = InKilled(IN_KILL_TICK)
    result, frames, match = play(team, policy, sinks=[AtTick(IN_KILL_TICK, team.kill)])
    assert_policy(result, frames, policy, "the team's worker thread was stopped by SystemExit", IN_KILL_TICK)
    assert [r for _, r in faults(frames)[1:]] == ["the team's worker thread was stopped by SystemExit"] * 2
    assert_timing(match, result, late_expected=False)


# -- the garbage corpus ------------------------------------------------------------------------
def read_whole(line):
    """What the reply path makes of one line: ("ok", actions, refused entries) or ("fault", reason)."""
    refused = []
    try:
        actions = sanitize_actions(decode_reply(line), garbage_corpus.UNITS, 0, refused)
    except BotError as exc:
        return "fault", str(exc)
    except MalformedReply as exc:
        return "fault", f"malformed reply: {exc}"
    return "ok", tuple(actions), len(refused)


def test_every_corpus_item_is_read_as_labelled():
    kinds = {"ok": 0, "fault": 0}
    for index, item in enumerate(garbage_corpus.corpus(CORPUS_SEED)):
        got = read_whole(item.line)
        if item.kind == "ok":
            assert got == ("ok", item.actions, item.invalid), (index, item.label, item.line[:100])
        else:
            assert got[0] == "fault" and item.reason in got[1], (index, item.label, item.line[:100], got)
        if "deep" in item.label and "500" not in item.label:
            assert "(RecursionError)" in got[1]  # caught as such, not as a decode error
        kinds[item.kind] += 1
    assert kinds["ok"] > 3000 and kinds["fault"] > 3000


def check_frames(frames, items, kind_of, team=0):
    """Each frame's actions, refused entries and faults of `team` are what its item's label says."""
    for frame, item in zip(frames, items):
        kind, reason = kind_of(item)
        team_faults = [e["reason"] for e in frame["events"] if e["type"] == "team_fault" and e["team"] == team]
        refused = [e for e in frame["events"] if e["type"] == "invalid_action" and e.get("team") == team]
        where = (frame["tick"] - 1, item.label, item.line[:80])
        if kind == "ok":
            assert (team_faults, tuple(frame["actions"][:10]), len(refused)) == ([], item.actions, item.invalid), where
        else:
            assert len(team_faults) == 1 and reason in team_faults[0] and not refused, (where, team_faults)
            assert frame["actions"][:10] == [0] * 10, where


def play_corpus(make, count, kind_of, start=0, **budget_changes):
    """Play items start .. start + count - 1 of the corpus, one a tick, over as many matches as it takes."""
    played = 0
    while played < count:
        team = make(start + played)
        items = list(garbage_corpus.corpus(CORPUS_SEED, count - played, start + played))
        result, frames, match = play(team, "noop", max_ticks=count - played, tick_ms=5000, bank_s=0.0,
                                     max_faults=10**9, **budget_changes)
        assert not events(frames, "team_disabled") and result["ticks"] == len(frames) >= 1
        check_frames(frames, items, kind_of)
        assert result["timing"]["teardown_seconds"] <= TEARDOWN_S
        if isinstance(team, ProcessTeam):
            assert_nothing_left(team.pid)
        played += len(frames)  # an elimination ends a match early: the next one goes on from there


def garbage_bot(start, max_reply_kb=64):
    cmd = f"{sys.executable} {BOTS / 'garbage_bot.py'} {CORPUS_SEED} {start}"
    return make_team(f"process(cmd='{cmd}', max_reply_kb={max_reply_kb})", "rts")


def test_garbage_through_a_real_pipe():
    play_corpus(garbage_bot, PIPE_ITEMS, lambda item: item.through_pipe())


def test_replies_nested_100000_deep_through_the_pipe_fail_to_parse_not_to_decode():
    """With a cap large enough to take them whole, the deepest replies reach the parser."""
    deep = [k for k, item in enumerate(garbage_corpus.SPECIAL) if item.label.startswith("nested 100,000")]
    assert deep == [deep[0], deep[0] + 1]
    team = garbage_bot(deep[0], max_reply_kb=1024)
    result, frames, match = play(team, "noop", max_ticks=2, tick_ms=5000, bank_s=0.0, max_faults=10)
    assert [reason for _, reason in faults(frames)] == [
        "raised BotError: reply is not JSON: nested deeper than it can be read (RecursionError)"] * 2


class CorpusTeam(Team):
    """An in-process team returning the decoded corpus, one item a tick (a reply that is not JSON raises)."""

    def __init__(self, start):
        self.start = start

    def act(self, observation):
        return decode_reply(garbage_corpus.item(CORPUS_SEED, self.start + observation["tick"]).line)


def in_process_kind(item):
    kind, reason = item.kind, item.reason
    return kind, (f"raised BotError: {reason}" if reason in (garbage_corpus.NOT_JSON, garbage_corpus.NO_ACTIONS) else reason)


@pytest.mark.slow
def test_garbage_from_an_in_process_team():
    play_corpus(CorpusTeam, garbage_corpus.SIZE, in_process_kind)


class Unreadable(Sequence):
    def __len__(self):
        raise RuntimeError("no length")

    def __getitem__(self, k):
        raise IndexError(k)


class ExplodingSequence(list):
    def __getitem__(self, k):
        raise KeyError(k)

    def __iter__(self):
        raise KeyError("iter")


class ExplodingMap(dict):
    def items(self):
        raise OSError("items")


@numbers.Integral.register
class BadInt:
    """Claims to be an integer; converting it raises."""

    def __int__(self):
        raise ArithmeticError("no int")


class Unprintable(Exception):
    def __str__(self):
        raise ValueError("no str")


class StrangeKey(str):
    def isdigit(self):
        raise LookupError("isdigit")


def hostile_objects():
    recursive: list = []
    recursive.append(recursive)
    ten = [0] * 10
    return [
        # (label, the reply, "ok" actions / refused count, or a fault reason fragment)
        ("__len__ raises", Unreadable(), "malformed reply: reading it raised RuntimeError: no length"),
        ("__iter__ raises", ExplodingSequence(ten), "malformed reply: reading it raised KeyError: 'iter'"),
        ("items() raises", ExplodingMap({1: 1}), "malformed reply: reading it raised OSError: items"),
        ("__int__ raises", [BadInt()] + ten[1:], "malformed reply: reading it raised ArithmeticError: no int"),
        ("key.isdigit raises", {StrangeKey("3"): 1}, "malformed reply: reading it raised LookupError: isdigit"),
        ("generator", (a for a in ten), "malformed reply: expected a list of 10 actions or a {unit: action} map, got generator"),
        ("1 M map", dict.fromkeys(range(1_000_000), 0), "malformed reply: expected at most 10 entries"),
        ("array (10, 1)", np.zeros((10, 1), dtype=np.int64), "malformed reply: expected a flat array of 10 actions, got shape (10, 1)"),
        ("0-d array", np.array(3), "malformed reply: expected a flat array of 10 actions, got shape ()"),
        ("huge array", np.zeros(50_000_000, dtype=np.int8), "malformed reply: expected a flat array of 10 actions, got shape (50000000,)"),
        ("float array with NaN", np.array([np.nan, np.inf, 1.0, 2.5] + [0.0] * 6), ((0, 0, 1, 0, 0, 0, 0, 0, 0, 0), 3)),
        ("numpy ints and bools", [np.int64(4), np.uint8(2), np.bool_(True), np.float32(3)] + ten[4:], ((4, 2, 0, 3, 0, 0, 0, 0, 0, 0), 1)),
        ("Fraction, Decimal, complex", [Fraction(6, 2), Decimal("NaN"), Decimal(1), 1 + 0j] + ten[4:], ((3, 0, 0, 0, 0, 0, 0, 0, 0, 0), 3)),
        ("recursive list", [recursive] + ten[1:], (tuple(ten), 1)),
        ("object entries", [object(), type, print, Ellipsis, None] + ten[5:], (tuple(ten), 5)),
        ("raises an unprintable exception", Unprintable(), "raised Unprintable: <unprintable>"),
    ]


class HostileTeam(Team):
    def __init__(self, replies):
        self.replies = replies

    def act(self, observation):
        reply = self.replies[observation["tick"]]
        if isinstance(reply, BaseException):
            raise reply
        return reply


def test_hostile_objects_from_an_in_process_team():
    cases = hostile_objects()
    result, frames, match = play(HostileTeam([reply for _, reply, _ in cases]), "noop", max_ticks=len(cases),
                                 tick_ms=5000, max_faults=10**9)
    assert len(frames) == len(cases)
    for frame, (label, _, expected) in zip(frames, cases):
        team_faults = [e["reason"] for e in frame["events"] if e["type"] == "team_fault" and e["team"] == 0]
        refused = [e for e in frame["events"] if e["type"] == "invalid_action" and e.get("team") == 0]
        if isinstance(expected, str):
            assert len(team_faults) == 1 and expected in team_faults[0], (label, team_faults)
        else:
            assert (team_faults, tuple(frame["actions"][:10]), len(refused)) == ([], *expected), label
    assert max(match.health().late_tick_overrun_ms, default=0.0) <= LATE_FLOOR_MS + LATE_MARGIN_MS


# -- leaks across many crash matches -----------------------------------------------------------
def rss_kib():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def crash_match(k):
    """One crash match, of four kinds in turn: a bot exits, a bot is killed, a team raises, a worker is killed."""
    kind = k % 4
    if kind == 0:
        team, sinks = bot("exit", 1), []
    elif kind == 1:
        team = bot("play", 0)
        sinks = [AtTick(2, lambda: os.kill(team.pid, signal.SIGKILL))]
    elif kind == 2:
        team, sinks = InExit(1), []
    else:
        team = InKilled(2)
        sinks = [AtTick(2, team.kill)]
    result, frames, match = play(team, "forfeit", sinks=sinks)
    assert result["end_reason"] == "forfeit"
    if isinstance(team, ProcessTeam):
        assert_nothing_left(team.pid)


def test_crash_matches_leak_no_memory_threads_or_fds():
    for k in range(8):  # warm-up: imports, caches, allocator arenas
        crash_match(k)
    gc.collect()
    before = rss_kib(), threading.active_count(), len(os.listdir("/proc/self/fd"))
    for k in range(40):
        crash_match(k)
    gc.collect()
    after = rss_kib(), threading.active_count(), len(os.listdir("/proc/self/fd"))
    assert after[0] - before[0] < 10 * 1024, f"RSS grew by {(after[0] - before[0]) / 1024:.1f} MiB over 40 crash matches"
    assert after[1] <= before[1] + 1 and after[2] <= before[2] + 2, (before, after)
