"""Damaged replays: a file cut at every byte, or with a flipped bit, gives a prefix of its frames or
a `ReplayError`, within 1 s, never a hang or a `MemoryError`; the server serves none of them.

The golden files are real replays of short seeded matches (RTS and soccer), recorded by the
fixture.  The sweeps run in worker subprocesses, one per file, with an address-space cap (so an
allocation of more than `MEMORY_HEADROOM` is a `MemoryError`, which the readers must not cause),
per-case alarms (a case using more than `CASE_LIMIT_S` of CPU, or blocked for `WALL_LIMIT_S`, fails
as a hang: CPU time, because this shared machine's wall clock says more about its load than about
the reader), and a progress file naming the case under way, so that a worker stuck where no signal
reaches it is killed by the parent and the case reported.

Every truncation goes through `replays.open` (it must refuse the file) and, from the end of the
shared schema block on, `replays.salvage`, whose output must hold exactly the frames of the chunks
that were complete, with the original header.  In the summary section (after the data section,
where a cut removes nothing but the index) salvage runs every `SUMMARY_STRIDE`-th byte and at
every record boundary; `bench/replay_corruption.py --summary-stride 1 --flips 10000` runs the
exhaustive sweep and prints its figures.
"""

from __future__ import annotations

import io
import json
import os
import random
import resource
import signal
import struct
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

CASE_LIMIT_S = 1.0
"""The floor: every read of a damaged file ends within this much CPU time."""
WALL_LIMIT_S = 20.0
"""A case that waits this long (in wall time) without using the CPU is a hang too."""
WORKER_TIMEOUT_S = 240.0
MEMORY_HEADROOM = 512 << 20
"""A worker may allocate this much beyond what it holds at its start; more is a MemoryError."""
SUMMARY_STRIDE = 64
FLIPS = 1000
FLIP_SEED = 20251212
START = "2025-01-01T12:00:00+00:00"

_RTS_SQUADS = {"squads": [{"count": 3, "unit": "marine", "spawn": [100, 110, 4, 4]},
                          {"count": 3, "unit": "marine", "spawn": [116, 110, 4, 4]}]}
GOLDEN = [
    # game, scenario, teams, overrides, seed: 21 ticks, three chunks (the header and ticks 1-10,
    # ticks 11-20, the last tick and the result).
    ("rts", "10v10", ("scripted", "random(seed=5)"), {"max_ticks": 21, **_RTS_SQUADS}, 3),
    ("soccer", "4v4", ("scripted", "random(seed=2)"), {"max_ticks": 21}, 4),
]

OP_SCHEMA, OP_CHUNK, OP_METADATA, OP_DATA_END, OP_FOOTER = 0x03, 0x06, 0x0C, 0x0F, 0x02


def record_golden(directory: Path) -> list[Path]:
    """The golden replays: short seeded matches of each game (the same bytes every time)."""
    sys.path.insert(0, str(ROOT))
    from arena.match import MatchSetup, TimeBudget
    from arena.matches import new_match
    from replays import ReplayWriter

    paths = []
    for game, scenario, teams, overrides, seed in GOLDEN:
        setup = MatchSetup(game=game, teams=teams, scenario=scenario, seed=seed, overrides=overrides,
                           budget=TimeBudget(enforce=False), start_time=START)
        result = new_match(setup, [ReplayWriter(directory / game)]).run()
        assert "sink_errors" not in result, result
        paths.append(Path(result["replay"]))
    return paths


def layout(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, total length) of every top-level record of an MCAP file, read with struct."""
    records, position = [], 8
    while position + 9 <= len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, position)
        records.append((position, opcode, 9 + length))
        position += 9 + length
        if opcode == OP_FOOTER:
            break
    return records


# -- the worker (runs in a subprocess) -------------------------------------------------------------

class CaseTimeout(BaseException):
    """A case ran past its limit (a BaseException, so no `except Exception` in the code swallows it)."""


def _on_alarm(signum: int, frame: Any) -> None:
    raise CaseTimeout("CPU" if signum == signal.SIGPROF else "wall")


def _cap_memory() -> None:
    with open("/proc/self/status") as f:
        size = next(int(line.split()[1]) << 10 for line in f if line.startswith("VmSize:"))
    resource.setrlimit(resource.RLIMIT_AS, (size + MEMORY_HEADROOM, size + MEMORY_HEADROOM))


class Sweep:
    """One golden file's cases, each timed, capped and checked; failures are collected, not raised."""

    def __init__(self, spec: dict[str, Any]):
        from mcap.data_stream import ReadDataStream
        from mcap.reader import make_reader
        from mcap.records import Channel, Chunk
        from mcap.stream_reader import breakup_chunk

        import replays
        from replays.schema import from_metadata

        self.replays = replays
        self.spec = spec
        self.golden = Path(spec["golden"])
        self.data = self.golden.read_bytes()
        self.work = Path(spec["work"])
        self.work.mkdir(parents=True, exist_ok=True)
        self.out = self.work / "out.mcap"
        # What the intact file holds, read by mcap's own reader (and by ours, which must agree).
        with open(self.golden, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            self.frames = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/arena/frames"])]
            metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        self.header = from_metadata(metadata["arena"], "arena")
        self.result = from_metadata(metadata["arena.result"], "arena.result")
        with replays.open(self.golden) as replay:
            assert (replay.header, replay.result, list(replay.frames())) == (self.header, self.result, self.frames)
        self.records = layout(self.data)
        # Expected salvage outcomes, from the record layout and mcap's own chunk decoder.
        channels = {}
        for offset, opcode, length in self.records:
            if opcode == 0x04:
                channel = Channel.read(ReadDataStream(io.BytesIO(self.data[offset + 9:offset + length])))
                channels[channel.topic] = channel.id
        self.frames_channel, self.result_channel = channels["/arena/frames"], channels["/arena/result"]
        self.chunks = []  # (end offset, frames in it, holds the result)
        for offset, opcode, length in self.records:
            if opcode == OP_CHUNK:
                chunk = Chunk.read(ReadDataStream(io.BytesIO(self.data[offset + 9:offset + length])))
                messages = breakup_chunk(chunk)
                self.chunks.append((offset + length,
                                    sum(1 for m in messages if getattr(m, "channel_id", None) == self.frames_channel),
                                    any(getattr(m, "channel_id", None) == self.result_channel for m in messages)))
        self.header_end = next(o + n for o, op, n in self.records if op == OP_METADATA)
        self.data_end = next(o + n for o, op, n in self.records if op == OP_DATA_END)
        self.failures: list[str] = []
        self.counts: dict[str, int] = {}
        self.slowest = (0.0, "")
        """The case that used the most CPU: (seconds, case)."""
        self.slowest_wall = 0.0
        self.progress = os.open(spec["progress"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC)

    def fail(self, case: str, what: str) -> None:
        if len(self.failures) < 20:
            self.failures.append(f"{self.golden.parent.name} {case}: {what}")

    def count(self, key: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1

    def run_case(self, case: str, fn: Any, *args: Any) -> None:
        os.pwrite(self.progress, case.encode().ljust(80), 0)
        started, started_cpu = time.perf_counter(), time.process_time()
        signal.setitimer(signal.ITIMER_PROF, CASE_LIMIT_S)
        signal.setitimer(signal.ITIMER_REAL, self.spec.get("wall_limit_s", WALL_LIMIT_S))
        try:
            fn(case, *args)
        except CaseTimeout as exc:
            limit = f"{CASE_LIMIT_S} s of CPU" if str(exc) == "CPU" else f"{self.spec.get('wall_limit_s', WALL_LIMIT_S)} s"
            self.fail(case, f"took more than {limit} (a hang)")
        except BaseException as exc:  # anything undocumented is the finding
            self.fail(case, f"undocumented {type(exc).__name__}: {str(exc)[:200]}")
        finally:
            signal.setitimer(signal.ITIMER_PROF, 0)
            signal.setitimer(signal.ITIMER_REAL, 0)
            if self.out.exists():
                self.out.unlink()
        cpu, wall = time.process_time() - started_cpu, time.perf_counter() - started
        if cpu > self.slowest[0]:
            self.slowest = (cpu, case)
        self.slowest_wall = max(self.slowest_wall, wall)

    def _error(self, exc: Exception, case: str, what: str) -> None:
        """A ReplayError must be one line, and never a disguised MemoryError."""
        text = str(exc)
        if "\n" in text or "MemoryError" in text:
            self.fail(case, f"{what}: bad error text {text[:200]!r}")

    def _read(self, case: str, path: Path) -> None:
        """Open and read `path`: a ReplayError, or exactly the golden frames, as far as they go."""
        replays = self.replays
        try:
            replay = replays.open(path)
        except replays.ReplayError as exc:
            self._error(exc, case, "open")
            self.count("open refused")
            return
        with replay:
            got = []
            try:
                for frame in replay.frames():
                    got.append(frame)
            except replays.ReplayError as exc:
                self._error(exc, case, "frames")
            if got != self.frames[:len(got)]:
                self.fail(case, f"frames() gave {len(got)} frames that are not a prefix of the golden frames")
            try:
                state = replay.state_at(replay.ticks)
                if replay.game.state_hash(state) != self.frames[-1]["hash"]:
                    self.fail(case, "state_at(last tick) gave a state the match never had")
            except replays.ReplayError as exc:
                self._error(exc, case, "state_at")
            self.count("opened")

    def _salvage(self, case: str, path: Path, expect_ok: bool | None, expect_frames: int | None,
                 expect_result: bool | None) -> None:
        """Salvage `path`: a ReplayError, or a file with the golden header and a prefix of its frames."""
        replays = self.replays
        try:
            report = replays.salvage(path, output=self.out, remove_partial=False)
        except replays.ReplayError as exc:
            self._error(exc, case, "salvage")
            if expect_ok:
                self.fail(case, f"salvage refused a file whose header is intact: {exc}")
            self.count("salvage refused")
            return
        if expect_ok is False:
            self.fail(case, "salvage made a replay out of a file without a header")
        with replays.open(report["output"]) as replay:
            replay.check()
            got = list(replay.frames())
            header, result = replay.header, replay.result
        if header != self.header:
            self.fail(case, "the salvaged header differs from the original")
        if got != self.frames[:len(got)] or report["ticks_kept"] != len(got):
            self.fail(case, f"salvage kept {report['ticks_kept']} ticks, {len(got)} frames, not a prefix")
        if expect_frames is not None and len(got) != expect_frames:
            self.fail(case, f"salvage kept {len(got)} frames, the complete chunks hold {expect_frames}")
        if result not in (None, self.result) or (expect_result is not None and (result is not None) != expect_result):
            self.fail(case, f"salvaged result {result!r}")
        self.count("salvaged")

    # -- truncations ---------------------------------------------------------------------------
    def _cut(self, case: str, part: Path, cut: int, salvage: bool) -> None:
        replays = self.replays
        try:
            replays.open(part).close()
            self.fail(case, "a truncated file opened as a finished replay")
        except replays.ReplayError as exc:
            self._error(exc, case, "open")
        if salvage:
            complete = [c for c in self.chunks if c[0] <= cut]
            self._salvage(case, part, cut >= self.header_end, sum(c[1] for c in complete),
                          any(c[2] for c in complete))

    def truncations(self) -> None:
        part = self.work / "cut.mcap.part"
        part.write_bytes(self.data)
        boundaries = {o for o, _, _ in self.records} | {o + n for o, _, n in self.records}
        stride, phase = self.spec["summary_stride"], self.spec["seed"] % self.spec["summary_stride"]
        for cut in range(len(self.data) - 1, -1, -1)[:self.spec.get("max_cases")]:  # one file, shortened
            os.truncate(part, cut)
            in_summary = cut > self.data_end
            salvage = cut >= self.spec["salvage_from"] and (
                not in_summary or cut % stride == phase or cut in boundaries or cut - 1 in boundaries)
            self.count("salvage at cuts" if salvage else "open-only cuts")
            self.run_case(f"cut at {cut}", self._cut, part, cut, salvage)

    # -- damage ----------------------------------------------------------------------------------
    def _damaged(self, case: str, path: Path) -> None:
        replays = self.replays
        self._read(case, path)
        for name, check in (("check", replays.check), ("verify", replays.verify)):
            try:
                check(path)
                self.fail(case, f"{name} passed a damaged file")
            except replays.ReplayError as exc:
                self._error(exc, case, name)
        self._salvage(case, path, None, None, None)

    def flips(self) -> None:
        rng = random.Random(self.spec["seed"])
        n = self.spec["flips"]
        schema_bodies = [range(o + 9, o + n_) for o, op, n_ in self.records if op == OP_SCHEMA]
        outside = [i for i in range(len(self.data)) if not any(i in r for r in schema_bodies)]
        # Half anywhere (mostly the schemas, which are most of a short file), half in the rest.
        positions = [rng.randrange(len(self.data)) for _ in range(n - n // 2)] + \
                    [rng.choice(outside) for _ in range(n // 2)]
        path = self.work / "flip.mcap"
        path.write_bytes(self.data)
        fd = os.open(path, os.O_WRONLY)
        try:
            for position in positions:
                bit = rng.randrange(8)
                os.pwrite(fd, bytes([self.data[position] ^ (1 << bit)]), position)
                self.count("flips")
                self.run_case(f"bit {bit} of byte {position} flipped", self._damaged, path)
                os.pwrite(fd, self.data[position:position + 1], position)
            for case, patch in self.hostile_patches():
                damaged = bytearray(self.data)
                for at, value in patch:
                    damaged[at:at + len(value)] = value
                path.write_bytes(bytes(damaged))
                self.count("hostile fields")
                self.run_case(case, self._damaged, path)
        finally:
            os.close(fd)

    def hostile_patches(self) -> list[tuple[str, list[tuple[int, bytes]]]]:
        """Length fields claiming gigabytes, and every bit of each chunk's zstd frame descriptor
        (whose size field would otherwise ask for up to 2**64 bytes)."""
        patches = []
        for offset, opcode, _ in self.records:
            for claim in (len(self.data) * 3, 2**31, 2**32 + 7, 2**62):
                patches.append((f"record {opcode:#x} at {offset} claims {claim} bytes",
                                [(offset + 1, struct.pack("<Q", claim))]))
            if opcode == OP_CHUNK:
                body = offset + 9
                name_length = struct.unpack_from("<I", self.data, body + 28)[0]
                payload_length_at = body + 32 + name_length
                payload = payload_length_at + 8
                for claim in (2**31, 2**40):
                    patches.append((f"chunk at {offset}: compression name of {claim} bytes",
                                    [(body + 28, struct.pack("<I", min(claim, 2**32 - 1)))]))
                    patches.append((f"chunk at {offset}: payload of {claim} bytes",
                                    [(payload_length_at, struct.pack("<Q", claim))]))
                    patches.append((f"chunk at {offset}: {claim} bytes uncompressed",
                                    [(body + 16, struct.pack("<Q", claim))]))
                for bit in range(8):
                    patches.append((f"chunk at {offset}: bit {bit} of the zstd frame descriptor",
                                    [(payload + 4, bytes([self.data[payload + 4] ^ (1 << bit)]))]))
        return patches

    def report(self) -> dict[str, Any]:
        return {"failures": self.failures, "counts": self.counts, "slowest_cpu_s": round(self.slowest[0], 4),
                "slowest_case": self.slowest[1], "slowest_wall_s": round(self.slowest_wall, 4),
                "max_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)}


def worker_main() -> None:
    """Entry point of a worker subprocess: the path of a JSON spec as its argument, a JSON report on stdout."""
    spec = json.loads(Path(sys.argv[1]).read_text())
    sys.path.insert(0, str(ROOT))
    signal.signal(signal.SIGALRM, _on_alarm)
    signal.signal(signal.SIGPROF, _on_alarm)
    sweep = Sweep(spec)
    exec(spec.get("inject", ""))  # the harness's own tests plant a hang here
    _cap_memory()
    getattr(sweep, spec["mode"])()
    print(json.dumps(sweep.report()))


# -- the parent --------------------------------------------------------------------------------------

WORKER = f"import sys; sys.path.insert(0, {str(HERE)!r}); import test_replay_corruption as t; t.worker_main()"


def run_workers(specs: list[dict[str, Any]], timeout_s: float = WORKER_TIMEOUT_S) -> list[dict[str, Any]]:
    """Run the workers in parallel; a worker that overruns is killed and the case it was on named."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONHASHSEED": "0"}
    procs = []
    for spec in specs:
        spec_path = Path(spec["progress"]).with_suffix(".spec.json")
        spec_path.parent.mkdir(parents=True, exist_ok=True)
        spec_path.write_text(json.dumps(spec))
        procs.append(subprocess.Popen([sys.executable, "-c", WORKER, str(spec_path)], stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=ROOT, text=True))
    deadline = time.monotonic() + timeout_s
    reports = []
    try:
        for proc, spec in zip(procs, specs):
            try:
                out, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
                progress = Path(spec["progress"])
                case = progress.read_bytes().decode(errors="replace").strip() if progress.exists() else "its start"
                pytest.fail(f"a {spec['mode']} worker on {spec['golden']} hung at: {case}")
            assert proc.returncode == 0, f"worker failed ({proc.returncode}): {err[-3000:]}"
            reports.append(json.loads(out.strip().splitlines()[-1]))
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return reports


def specs_for(golden: list[Path], work: Path, mode: str, **options: Any) -> list[dict[str, Any]]:
    shared = len(os.path.commonprefix([p.read_bytes() for p in golden]))
    return [{"golden": str(path), "work": str(work / f"{mode}{i}"), "mode": mode, "seed": FLIP_SEED + i,
             "progress": str(work / f"{mode}{i}.progress"), "summary_stride": SUMMARY_STRIDE, "flips": FLIPS,
             # A cut inside the bytes every golden file shares (magic, schemas, channels) is the
             # same file whichever it came from: the first worker salvages those cuts.
             "salvage_from": 0 if i == 0 else shared, **options}
            for i, path in enumerate(golden)]


@pytest.fixture(scope="module")
def golden(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return record_golden(tmp_path_factory.mktemp("golden"))


def test_the_golden_files_have_what_the_sweeps_need(golden):
    for path in golden:
        data = path.read_bytes()
        records = layout(data)
        assert sum(1 for _, op, _ in records if op == OP_CHUNK) >= 3, path.name
        assert records[-1][1] == OP_FOOTER and records[-1][0] + records[-1][2] + 8 == len(data)
        assert len(data) < 64 * 1024, f"{path.name}: {len(data)} bytes; the sweeps cost grows with the size"


@pytest.mark.slow
def test_every_truncation_gives_the_complete_chunks_or_a_replay_error(golden, tmp_path):
    reports = run_workers(specs_for(golden, tmp_path, "truncations"))
    for path, report in zip(golden, reports):
        print(f"{path.parent.name}: {report}")
        assert report["failures"] == [], "\n".join(report["failures"])
        counts = report["counts"]
        assert counts["salvaged"] > 1000 and counts.get("salvage refused", 0) > 0
        assert counts["salvage at cuts"] + counts["open-only cuts"] == len(path.read_bytes())
        assert report["slowest_cpu_s"] < CASE_LIMIT_S


@pytest.mark.slow
def test_flipped_bits_and_hostile_lengths_give_a_prefix_or_a_replay_error(golden, tmp_path):
    reports = run_workers(specs_for(golden, tmp_path, "flips"))
    for path, report in zip(golden, reports):
        print(f"{path.parent.name}: {report}")
        assert report["failures"] == [], "\n".join(report["failures"])
        counts = report["counts"]
        assert counts["flips"] == FLIPS and counts["hostile fields"] > 100
        assert counts["salvaged"] > 0 and counts["open refused"] > 0 and counts["opened"] > 0
        assert report["slowest_cpu_s"] < CASE_LIMIT_S


# Readers that hang: one spinning (the CPU alarm ends the case), one waiting (the wall alarm), one
# where no signal reaches it (the alarms are blocked, as in a long C call: the parent kills it).
HANGS = {
    "spinning": "import replays; replays.open = lambda path: [None for _ in iter(int, 1)]",
    "waiting": "import time, replays; replays.open = lambda path: time.sleep(3600)",
    "unreachable": "import signal, time, replays; replays.open = lambda path: "
                   "(signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM, signal.SIGPROF}), time.sleep(3600))",
}


@pytest.mark.parametrize("hang", list(HANGS))
def test_the_harness_fails_a_hanging_reader_and_names_the_case(golden, tmp_path, hang):
    spec = {**specs_for(golden[:1], tmp_path, "truncations")[0], "max_cases": 1, "inject": HANGS[hang],
            "wall_limit_s": 1.0 if hang == "waiting" else WALL_LIMIT_S}
    if hang == "unreachable":
        with pytest.raises(pytest.fail.Exception, match=rf"hung at: cut at {len(golden[0].read_bytes()) - 1}"):
            run_workers([spec], timeout_s=6.0)
        return
    (report,) = run_workers([spec])
    limit = "1.0 s of CPU" if hang == "spinning" else "1.0 s"
    assert report["failures"] == [f"rts cut at {len(golden[0].read_bytes()) - 1}: took more than {limit} (a hang)"]


# -- the server ----------------------------------------------------------------------------------------

def _get(port: int, path: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=10) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as error:
        return error.code, error.read()


def test_the_server_serves_no_damaged_replay_and_keeps_serving(golden, tmp_path):
    import replays
    from web_viewer.server import ServerOptions, start_in_thread

    folder = tmp_path / "replays"
    folder.mkdir()
    rng = random.Random(FLIP_SEED)
    damaged, partial = [], []
    for i, path in enumerate(golden):
        data = path.read_bytes()
        (folder / f"good{i}.mcap").write_bytes(data)
        start = next(o for o, op, _ in layout(data) if op == OP_METADATA)
        for k in range(25):
            flipped = bytearray(data)
            at = rng.randrange(start, len(data))
            flipped[at] ^= 1 << rng.randrange(8)
            damaged.append(f"flip{i}-{k}.mcap")
            (folder / damaged[-1]).write_bytes(bytes(flipped))
        for k in range(8):
            damaged.append(f"cut{i}-{k}.mcap")
            (folder / damaged[-1]).write_bytes(data[:rng.randrange(len(data))])
        for k in range(3):  # killed writers' files: salvaged when the server starts
            cut = rng.randrange(start + 2000, len(data))
            (folder / f"part{i}-{k}.mcap.part").write_bytes(data[:cut])
            partial.append(f"part{i}-{k}.mcap")
    (folder / "garbage.mcap").write_bytes(bytes(range(256)) * 40)
    damaged.append("garbage.mcap")
    server = start_in_thread(ServerOptions(port=0, replay_dir=folder))
    try:
        status, body = _get(server.port, "/api/replays")
        assert status == 200
        listed = {entry["file"] for entry in json.loads(body)["replays"]}
        assert {"good0.mcap", "good1.mcap", *partial, *damaged} <= listed
        for name in damaged:
            for route in (f"/api/replays/{name}", f"/api/replays/{name}/frames?from=0&to=999",
                          f"/api/replays/{name}/events", f"/replays/{name}"):
                status, body = _get(server.port, route)
                assert status == 422, (route, status, body[:200])
                assert not body.startswith(b"\x89MCAP")
        for i, path in enumerate(golden):
            status, body = _get(server.port, f"/replays/good{i}.mcap")
            assert status == 200 and body == path.read_bytes()
        for name in (*partial, "good0.mcap", "good1.mcap"):
            status, body = _get(server.port, f"/api/replays/{name}/frames?from=0&to=999")
            assert status == 200, (name, body[:200])
            replays.check(folder / name)
        status, body = _get(server.port, "/healthz")
        assert status == 200 and json.loads(body)["ok"]
        assert server.thread.is_alive()
    finally:
        server.stop()
        server.thread.join(10)

