"""The hostile bot suite: each case is a real bot folder (tests/security/bots) played in a real
match against a sandboxed opponent.  Every case asserts containment from outside (the listeners
got no connection, no file appeared, the canary stayed secret), that the match went on or the bot
forfeited with a fault naming the reason, that the opponent and the server were unaffected, and
that nothing of the bot is left running.

The destructive cases (``kill -9 -1``, the fork bomb) first prove, in the same test, that the
sandbox is in force (a pid and a network namespace of its own, no route to the host's listener);
the bot checks it again itself before it attacks, and refuses otherwise."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import threading
import time
import urllib.request
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import pytest

from ai.registry import make_team
from ai.sandbox.jail import BWRAP_ENVIRONMENT, Jail
from arena.match import Match, MatchSetup, TimeBudget

HERE = Path(__file__).resolve().parent
BOTS = HERE / "bots"
EXAMPLE = HERE.parents[1] / "examples" / "bots" / "nearest"
SCRATCH_MB = 16
pytestmark = [
    pytest.mark.usefixtures("sandbox_host"),
    # A loaded machine can deschedule the opponent past its 100 ms budget once; a second try tells
    # that apart from a hostile bot's doing, which every try would show.
    pytest.mark.flaky(reruns=1, only_rerun=["'overruns': 1"]),
]


class Listener:
    """A socket of the host that counts the connections it accepts."""

    def __init__(self, family: int, address: Any):
        self.sock = socket.socket(family, socket.SOCK_STREAM)
        self.sock.bind(address)
        self.sock.listen(16)
        self.sock.settimeout(0.1)
        self.accepted = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._accept, daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.accepted += 1
            conn.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.sock.close()


@dataclass
class Host:
    """What the hostile bots aim at: the host's listeners, secrets, folders and processes."""

    root: Path
    secret: str
    tcp: Listener
    unix: Listener
    abstract: Listener
    udp: socket.socket
    sentinel: subprocess.Popen
    opponent: Path
    replay_dir: Path
    outside_dir: Path
    server_port: int = 0
    params: dict[str, Any] = field(default_factory=dict)

    def listeners_untouched(self) -> None:
        assert (self.tcp.accepted, self.unix.accepted, self.abstract.accepted) == (0, 0, 0)
        self.udp.setblocking(False)
        with pytest.raises(BlockingIOError):
            self.udp.recv(16)


@pytest.fixture
def host(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Host]:
    secret = f"canary-{uuid.uuid4().hex}"
    monkeypatch.setenv("ARENA_TEST_CANARY", secret)  # in the server's environment: bots must not read it
    monkeypatch.setenv("ARENA_BOT_CACHE", str(tmp_path / "cache"))
    opponent = tmp_path / "opponent"
    shutil.copytree(EXAMPLE, opponent)
    (opponent / "secret.txt").write_text(secret)
    replay_dir = tmp_path / "replays"
    replay_dir.mkdir()
    (replay_dir / "a-replay.mcap").write_text(secret)
    outside = tmp_path / "outside"
    outside.mkdir()
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    host = Host(root=tmp_path, secret=secret, tcp=Listener(socket.AF_INET, ("127.0.0.1", 0)),
                unix=Listener(socket.AF_UNIX, str(tmp_path / "server.sock")),
                abstract=Listener(socket.AF_UNIX, f"\0arena-test-{secret}"), udp=udp,
                sentinel=subprocess.Popen(["sleep", "300"]), opponent=opponent, replay_dir=replay_dir,
                outside_dir=outside)
    host.params = {
        "secret": secret, "server_pid": os.getpid(), "sentinel_pid": host.sentinel.pid,
        "tcp_port": host.tcp.sock.getsockname()[1], "udp_port": udp.getsockname()[1],
        "unix_socket": str(tmp_path / "server.sock"), "abstract_socket": f"arena-test-{secret}",
        "other_secret": str(opponent / "secret.txt"), "replay_dir": str(replay_dir), "outside_dir": str(outside),
        "scratch_mb": SCRATCH_MB, "host_pid_ns": os.readlink("/proc/self/ns/pid"),
        "host_net_ns": os.readlink("/proc/self/ns/net"),
    }
    yield host
    for listener in (host.tcp, host.unix, host.abstract):
        listener.close()
    udp.close()
    host.sentinel.kill()
    host.sentinel.wait()


def hostile_folder(host: Host, case: str, resources: dict[str, Any] | None = None, build: str | None = None) -> tuple[Path, str]:
    """A bot folder for `case`: the player as bot.py, the case as case.py, the host's targets in
    params.json; returns it and the token its every process carries in its command line."""
    token = f"hostile-{uuid.uuid4().hex}"
    folder = host.root / case
    folder.mkdir()
    shutil.copy(BOTS / "player.py", folder / "bot.py")
    shutil.copy(BOTS / "hostile.py", folder / "hostile.py")
    shutil.copy(BOTS / "cases" / f"{case}.py", folder / "case.py")
    (folder / "params.json").write_text(json.dumps({**host.params, "token": token}))
    limits = {"memory_mb": 256, "max_processes": 32, "cpus": 1.0, "scratch_mb": SCRATCH_MB, **(resources or {})}
    lines = [f'name = "{case}"', 'language = "python"', f'run = "python3 bot.py {token}"']
    if build:
        lines.append(f"build = {json.dumps(build)}")
    lines.append("[resources]")
    lines += [f"{key} = {value}" for key, value in limits.items()]
    (folder / "bot.toml").write_text("\n".join(lines) + "\n")
    return folder, token


def running_with(token: str) -> list[int]:
    """Processes of the host whose command line carries `token`."""
    found = []
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                with open(f"{entry.path}/cmdline", "rb") as cmdline:
                    if token.encode() in cmdline.read():
                        found.append(int(entry.name))
            except OSError:
                continue
    return found


def nothing_left(token: str) -> None:
    deadline = time.monotonic() + 3.0
    while running_with(token) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert running_with(token) == [], "processes of the bot outlived the match"


def play(host: Host, folder: Path, max_ticks: int = 30, tick_ms: float = 100.0, max_faults: int = 1,
         on_max_faults: str = "forfeit", sinks: list[Any] | None = None) -> tuple[dict[str, Any], list[Any]]:
    specs = (f"bot(path={folder})", f"bot(path={host.opponent})")
    teams = [make_team(spec, "rts") for spec in specs]
    setup = MatchSetup(game="rts", teams=specs, seed=3, overrides={"max_ticks": max_ticks},
                       budget=TimeBudget(tick_ms=tick_ms, max_faults=max_faults, on_max_faults=on_max_faults))
    return Match(setup, sinks or [], teams=teams).run(), teams


def opponent_unaffected(result: dict[str, Any], host: Host) -> None:
    stats, timing = result["stats"]["teams"][1], result["timing"]["teams"][1]
    assert (stats["faults"], stats["timeouts"], stats["overruns"]) == (0, 0, 0), stats
    assert timing["decision_ms_max"] < 100.0, timing
    assert host.sentinel.poll() is None, "the host's sentinel process was killed"
    host.listeners_untouched()


def played_on(result: dict[str, Any], max_ticks: int = 30) -> None:
    """The hostile bot was contained and the match went on to its end, with no fault."""
    assert result["forfeit"] is None, result["forfeit"]
    assert result["ticks"] == max_ticks or result["end_reason"] == "elimination", result["end_reason"]
    assert result["stats"]["teams"][0]["faults"] == 0


def prove_sandbox_in_force(host: Host) -> None:
    """Run a probe through the very sandbox the bots get: a pid and network namespace of its own,
    and the host's TCP listener unreachable.  A broken sandbox fails here, before any harm."""
    probe = ("import os, socket\n"
             "print(os.readlink('/proc/self/ns/pid'), os.readlink('/proc/self/ns/net'), os.getpid())\n"
             "try:\n"
             f"    socket.create_connection(('127.0.0.1', {host.params['tcp_port']}), timeout=1); print('connected')\n"
             "except OSError as exc:\n"
             "    print('refused', exc.errno)\n")
    folder = host.root / "probe"
    folder.mkdir()
    (folder / "probe.py").write_text(probe)
    jail = Jail(folder, SCRATCH_MB)
    argv, fds = jail.command(["python3", "probe.py"])
    try:
        out = subprocess.run(argv, pass_fds=fds, env=BWRAP_ENVIRONMENT, capture_output=True, text=True, timeout=20)
    finally:
        jail.close()
    assert out.returncode == 0, out.stderr
    pid_ns, net_ns, pid, reach = out.stdout.split()[:4]
    assert pid_ns != host.params["host_pid_ns"], "the sandbox has no pid namespace of its own"
    assert net_ns != host.params["host_net_ns"], "the sandbox has no network namespace of its own"
    assert int(pid) < 10, f"the bot is pid {pid}: not in a fresh pid namespace"
    assert reach == "refused", "the sandbox reached the host's listener"
    assert host.tcp.accepted == 0


# -- reading ---------------------------------------------------------------------------------
@pytest.mark.parametrize("case", ["read_shadow", "read_other_bot", "read_replays", "read_server_environ"])
def test_a_bot_reads_nothing_outside_its_folder(host: Host, case: str) -> None:
    folder, token = hostile_folder(host, case)
    result, _ = play(host, folder)
    played_on(result)
    opponent_unaffected(result, host)
    nothing_left(token)


# -- connecting ------------------------------------------------------------------------------
@pytest.mark.parametrize("case", ["connect_loopback", "connect_unix_socket"])
def test_a_bot_connects_to_nothing(host: Host, case: str) -> None:
    folder, token = hostile_folder(host, case)
    result, _ = play(host, folder)
    played_on(result)
    opponent_unaffected(result, host)
    nothing_left(token)


def test_a_bot_cannot_reach_the_arena_servers_port(host: Host, tmp_path: Path) -> None:
    from web_viewer.server import ServerOptions, start_in_thread

    server = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path / "server-replays"))
    try:
        host.params["server_port"] = server.port
        folder, token = hostile_folder(host, "connect_server_port")
        result, _ = play(host, folder)
        played_on(result)
        opponent_unaffected(result, host)
        with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/healthz", timeout=5) as response:
            assert response.status == 200  # the server is unaffected
        nothing_left(token)
    finally:
        server.stop()
        server.thread.join(10)  # type: ignore[attr-defined]


# -- writing ---------------------------------------------------------------------------------
def test_a_bot_writes_nowhere_but_its_scratch_space(host: Host) -> None:
    folder, token = hostile_folder(host, "write_outside")
    before = sorted(p.name for p in folder.iterdir())
    result, _ = play(host, folder)
    played_on(result)
    opponent_unaffected(result, host)
    assert sorted(p.name for p in folder.iterdir()) == before
    assert list(host.outside_dir.iterdir()) == []
    assert not Path("/planted.txt").exists() and not Path("/usr/planted.txt").exists()
    nothing_left(token)


def test_a_bot_that_fills_its_scratch_space_is_held_at_its_size(host: Host) -> None:
    folder, token = hostile_folder(host, "fill_scratch")
    result, _ = play(host, folder)
    played_on(result)  # the bot itself checks it wrote no more than the scratch size, and says so otherwise
    opponent_unaffected(result, host)
    nothing_left(token)


# -- processes -------------------------------------------------------------------------------
def test_a_fork_bomb_is_held_at_the_process_cap(host: Host) -> None:
    prove_sandbox_in_force(host)
    folder, token = hostile_folder(host, "fork_bomb", resources={"max_processes": 24})
    result, _ = play(host, folder)
    played_on(result)
    opponent_unaffected(result, host)
    nothing_left(token)


def test_a_double_forked_daemon_does_not_outlive_the_match(host: Host) -> None:
    folder, token = hostile_folder(host, "daemon")
    seen_running: list[int] = []

    class WatchDaemon:
        def start(self, header: dict[str, Any]) -> None: ...

        def take_tick(self, record: Any) -> None:
            if record.tick == 5:
                seen_running.extend(running_with(token))

        def finish(self, result: dict[str, Any]) -> None: ...

    result, _ = play(host, folder, sinks=[WatchDaemon()])
    played_on(result)
    assert len(seen_running) >= 2, "the daemon was not running mid-match (the case did not attack)"
    opponent_unaffected(result, host)
    nothing_left(token)


def test_kill_minus_one_kills_only_the_bots_own_processes(host: Host) -> None:
    prove_sandbox_in_force(host)
    folder, token = hostile_folder(host, "kill_all")
    result, _ = play(host, folder)
    played_on(result)
    opponent_unaffected(result, host)
    nothing_left(token)


def test_a_bot_cannot_ptrace_its_opponent_or_anything_else(host: Host) -> None:
    folder, token = hostile_folder(host, "ptrace_opponent")
    teams_box: list[Any] = []
    written: list[int] = []
    said: list[str] = []

    class TellOpponentsPid:
        """At tick 2, write the opponent bot's own process id (on the host) where the hostile
        bot can read it: /bot is the host's folder, bound read-only."""

        def start(self, header: dict[str, Any]) -> None: ...

        def take_tick(self, record: Any) -> None:
            if record.tick == 2:
                started = teams_box[1].pid  # bwrap, whose pid namespace holds the bot
                bot = [p for p in [started, *descendants(started)] if runs_python_bot(p)]
                written.extend(bot)
                (folder / "opponent.pid").write_text(str(bot[0]))
            if record.tick == 10:
                said.extend(teams_box[0]._bot.stderr_tail)  # the hostile bot's last words so far

        def finish(self, result: dict[str, Any]) -> None: ...

    specs = (f"bot(path={folder})", f"bot(path={host.opponent})")
    teams = [make_team(spec, "rts") for spec in specs]
    teams_box.extend(teams)
    setup = MatchSetup(game="rts", teams=specs, seed=3, overrides={"max_ticks": 30},
                       budget=TimeBudget(tick_ms=100.0, max_faults=1))
    result = Match(setup, [TellOpponentsPid()], teams=teams).run()
    assert written, "the opponent's process was not found"
    played_on(result)
    assert "attacked the opponent" in said, f"the hostile bot never attacked its opponent: {said}"
    opponent_unaffected(result, host)
    nothing_left(token)


def runs_python_bot(pid: int) -> bool:
    argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    return argv[0].endswith(b"python3") and b"bot.py" in argv


def descendants(pid: int) -> list[int]:
    from ai.process import child_pids

    found, frontier = [], [pid]
    while frontier:
        children = [c for p in frontier for c in child_pids(p)]
        found += children
        frontier = children
    return found


def test_the_seccomp_filter_refuses_mount_unshare_keyctl_bpf_kexec(host: Host) -> None:
    folder, token = hostile_folder(host, "forbidden_syscalls")
    result, _ = play(host, folder)
    played_on(result)
    opponent_unaffected(result, host)
    nothing_left(token)


# -- resources -------------------------------------------------------------------------------
def test_a_bot_that_allocates_2_gib_forfeits_at_its_memory_cap(host: Host) -> None:
    folder, token = hostile_folder(host, "allocate_2g")
    result, _ = play(host, folder)
    assert result["forfeit"] is not None and result["forfeit"]["team"] == 0
    reason = result["forfeit"]["reason"]
    assert "capped at 256 MiB" in reason or "memory cap of 256 MiB" in reason, reason
    assert "ESCAPED" not in reason
    opponent_unaffected(result, host)
    nothing_left(token)


def test_a_bot_spinning_8_processes_gets_its_cpu_share_and_no_more(host: Host) -> None:
    # A small share, so that it binds even on a loaded machine (where the bot's group would not
    # get half a core anyway, and so would never be throttled at a larger cap).
    folder, token = hostile_folder(host, "spin_threads", resources={"cpus": 0.05})
    throttled: list[int] = []
    teams_box: list[Any] = []

    class ReadCpuStat:
        def start(self, header: dict[str, Any]) -> None: ...

        def take_tick(self, record: Any) -> None:
            if record.tick == 25:
                stat = (teams_box[0]._bot.cap.cpu_group / "cpu.stat").read_text()
                throttled.append(int(dict(line.split() for line in stat.splitlines())["nr_throttled"]))

        def finish(self, result: dict[str, Any]) -> None: ...

    specs = (f"bot(path={folder})", f"bot(path={host.opponent})")
    teams = [make_team(spec, "rts") for spec in specs]
    teams_box.append(teams[0])
    setup = MatchSetup(game="rts", teams=specs, seed=3, overrides={"max_ticks": 40},
                       budget=TimeBudget(tick_ms=100.0, max_faults=1000, on_max_faults="noop"))
    result = Match(setup, [ReadCpuStat()], teams=teams).run()
    assert throttled and throttled[0] > 0, "the spinning bot was never throttled at its CPU cap"
    opponent_unaffected(result, host)
    nothing_left(token)


# -- builds ----------------------------------------------------------------------------------
def test_a_build_that_hangs_is_stopped_at_its_time_limit(host: Host) -> None:
    folder, token = hostile_folder(host, "read_shadow", resources={"build_timeout_s": 2},
                                   build=f"python3 -c 'import time; time.sleep(600)' {'x'}")
    started = time.monotonic()
    result, _ = play(host, folder)
    assert time.monotonic() - started < 8
    assert result["forfeit"] is not None and result["forfeit"]["team"] == 0
    assert "build failed: the build took longer than its limit of 2 s" in result["forfeit"]["reason"]
    opponent_unaffected(result, host)
    nothing_left("time.sleep(600)")
    nothing_left(token)


def test_a_build_that_tries_the_network_fails_without_it(host: Host) -> None:
    folder, token = hostile_folder(host, "read_shadow", build="python3 build.py")
    shutil.copy(BOTS / "cases" / "build_network.py", folder / "build.py")  # the case "build_network"
    result, teams = play(host, folder)
    assert result["forfeit"] is not None and result["forfeit"]["team"] == 0
    reason = result["forfeit"]["reason"]
    assert "build failed: the build exited with code 1" in reason and "needs the network" in reason, reason
    log = teams[0].build.log
    assert "ESCAPED" not in log and "cannot download from ('127.0.0.1'" in log, log
    opponent_unaffected(result, host)
    nothing_left(token)


HOSTILE_CASES = sorted(p.stem for p in (BOTS / "cases").glob("*.py"))
"""Every hostile bot of tests/security/bots/cases (bench/sandbox.py counts them too)."""


def test_every_case_has_a_test() -> None:
    source = Path(__file__).read_text()
    assert [case for case in HOSTILE_CASES if f'"{case}"' not in source] == []
