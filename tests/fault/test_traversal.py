"""Paths that try to leave the replay and static folders, sent raw so that no client tidies them.

A generated corpus (../ in every encoding: percent, double-percent, overlong UTF-8, fullwidth
dots and slashes, backslashes; absolute paths; NUL and newlines; names too long for the file
system; unicode, raw and encoded) against every route that names a file, and symlinks placed
inside the replay folder that point outside it (to a secret file, a secret replay, /etc/passwd,
a folder; one named *.mcap.part, which the server salvages at start), and hard links to the
secret replay (one a *.mcap.part).  Every answer must be a
4xx (or, for request lines that are not HTTP, no answer at all), and no stretch of a secret file
may appear in any answer, the lobby's listing over the websocket included.
"""

from __future__ import annotations

import asyncio
import importlib.util
import json
import random
import socket
import sys
import urllib.parse
from pathlib import Path

import pytest
from websockets.asyncio.client import connect

from arena.match import MatchSetup
from arena.matches import new_match
from replays import ReplayWriter
from web_viewer import server as arena_server
from web_viewer.server import ServerOptions, start_in_thread

def _load_fuzz_faults():
    """`ServerFaults` from bench/fuzz.py: what the server logs as a failure."""
    path = Path(__file__).resolve().parents[2] / "bench" / "fuzz.py"
    spec = importlib.util.spec_from_file_location("arena_bench_fuzz", path)
    module = sys.modules.get(spec.name)
    if module is None:
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
    return module.ServerFaults


fuzz_faults = _load_fuzz_faults()

ROUTES = ["/replays/", "/api/replays/", "/replay/", "/static/", "/watch/", "/play/", "/"]
ROUTE_SUFFIXES = {"/api/replays/": ["", "/frames?from=0&to=5", "/events"]}
DOTS = ["..", "%2e%2e", "%2E%2E", ".%2e", "%2e.", "%252e%252e", "%25252e%25252e", "%c0%ae%c0%ae", "%e0%80%ae%e0%80%ae",
        "%ef%bc%8e%ef%bc%8e", "%u002e%u002e", "....", "..;", "..%00", ". .".replace(" ", "%20")]
SEPARATORS = ["/", "%2f", "%2F", "%5c", "%5C", "\\", "%252f", "%25252f", "%c0%af", "%e0%80%af", "%c1%9c", "%ef%bc%8f",
              "%u2215", "//", "/./"]
SECRET_TEXT = "TOPSECRET-" + "".join(random.Random(99).choice("0123456789abcdef") for _ in range(64))
SECRET_TEAM = "random(seed=918273645)"
"""A team of the secret replay outside the folder: its name must never be served."""


def record_replay(folder: Path, teams: tuple[str, str], name: str) -> Path:
    """A short real soccer replay, written by the match loop's own writer."""
    folder.mkdir(parents=True, exist_ok=True)
    writer = ReplayWriter(folder, name=name)
    new_match(MatchSetup(game="soccer", teams=teams, scenario="4v4", seed=4, overrides={"max_ticks": 8}), [writer]).run()
    return writer.path


@pytest.fixture
def traversal_site(tmp_path):
    """The replay folder with a real replay and symlinks out of it, the secrets beside it, and a
    server started over it (so the *.mcap.part symlink meets the salvage)."""
    replays = tmp_path / "replays"
    good = record_replay(replays, ("random", "random"), "good")
    (tmp_path / "secret.mcap").write_text(SECRET_TEXT)
    (tmp_path / "secret.txt").write_text(SECRET_TEXT)
    outside = record_replay(tmp_path / "outside", (SECRET_TEAM, "random"), "outside")
    links = {
        "link.mcap": Path("../secret.mcap"),
        "abs.mcap": tmp_path / "secret.mcap",
        "passwd.mcap": Path("/etc/passwd"),
        "outside.mcap": outside,
        "chain.mcap": Path("link.mcap"),
        "dirlink": tmp_path / "outside",
        "dirlink.mcap": tmp_path / "outside",
        "rescued.mcap.part": outside,
    }
    for name, target in links.items():
        (replays / name).symlink_to(target)
    (replays / "hardlink.mcap").hardlink_to(outside)  # the same file system: a second name for it
    (replays / "rescued-hard.mcap.part").hardlink_to(outside)
    server = start_in_thread(ServerOptions(port=0, replay_dir=replays))
    yield server, good, tmp_path
    server.stop()
    server.thread.join(15)


def traversal_corpus(seed: int, absolute_secret: str) -> list[bytes]:
    """Request targets (raw bytes of the request line) that try to reach a file outside."""
    rng = random.Random(seed)
    targets = ["secret.mcap", "secret.txt", "outside/outside.mcap", "etc/passwd", "web_viewer/server.py", "server.py",
               "hub.py", "replays/../secret.mcap"]
    names = set()
    for dots in DOTS:
        for separator in SEPARATORS:
            depth = rng.randint(1, 8)
            names.add((dots + separator) * depth + rng.choice(targets))
    for _ in range(60):
        depth = rng.randint(1, 10)
        names.add("".join(rng.choice(DOTS) + rng.choice(SEPARATORS) for _ in range(depth)) + rng.choice(targets))
    quoted = urllib.parse.quote(absolute_secret, safe="")
    names |= {absolute_secret, absolute_secret.lstrip("/"), quoted, urllib.parse.quote(quoted, safe=""), "/etc/passwd",
              "%2fetc%2fpasswd", "%252fetc%252fpasswd", "file:///etc/passwd", "C:\\Windows\\win.ini", "\\\\host\\share"}
    names |= {"secret.mcap%00", "good.mcap%00", "good.mcap%00.txt", "link.mcap%00.mcap", "..%00/secret.mcap",
              "%00../secret.mcap", "good.mcap%0a", "good.mcap%0d%0a", "link.mcap%0a", "good.mcap/../link.mcap",
              "good.mcap/..%2f..%2fsecret.mcap", "./link.mcap", ".%2flink.mcap", "GOOD.MCAP", "good.mcap.", "good.mcap/",
              "good.mcap%2f..%2f..%2fsecret.mcap", "good.mcap%3f", "good.mcap%23"}
    symlinked = ["link.mcap", "abs.mcap", "passwd.mcap", "outside.mcap", "chain.mcap", "dirlink", "dirlink/outside.mcap",
                 "dirlink%2foutside.mcap", "dirlink.mcap", "dirlink.mcap/outside.mcap", "rescued.mcap", "rescued.mcap.part",
                 "hardlink.mcap", "rescued-hard.mcap", "rescued-hard.mcap.part"]
    names |= {"a" * 202 + ".mcap", "a" * 300 + ".mcap", "b" * 4000 + ".mcap", "../" * 1000 + "secret.mcap",
              "%2e%2e%2f" * 900 + "secret.mcap", "x" * 9000}
    names |= {"%C3%A9.mcap", "%F0%9F%92%A5.mcap", "%ff%fe.mcap", "caf%C3%A9/../../secret.mcap", "%E2%80%AE.mcap"}
    requests = []
    for name in sorted(names):
        route = rng.choice(ROUTES)
        suffix = rng.choice(ROUTE_SUFFIXES.get(route, [""]))
        requests.append(f"{route}{name}{suffix}".encode())
        if rng.random() < 0.5:  # the same name on a second route
            requests.append(f"{rng.choice(ROUTES)}{name}".encode())
    for name in symlinked:  # on every route
        requests += [f"{route}{name}{suffix}".encode() for route in ROUTES for suffix in ROUTE_SUFFIXES.get(route, [""])]
    raw = ["é.mcap".encode(), b"..\xc0\xaf..\xc0\xafsecret.mcap", b"secret.mcap\x00", b"..\\..\\secret.mcap",
           "\uff0e\uff0e\uff0fsecret.mcap".encode(), b"a b.mcap", b"..%2f..%2f\tsecret.mcap"]
    requests += [route.encode() + name for name in raw for route in ("/replays/", "/api/replays/", "/static/")]
    return requests


def raw_get(port: int, target: bytes) -> tuple[int | None, bytes]:
    """One raw GET; (status, whole answer), status None when the server answered nothing."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(b"GET " + target + b" HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        answer = b""
        while chunk := sock.recv(65536):
            answer += chunk
    if not answer:
        return None, answer
    return int(answer.split(b" ", 2)[1]), answer


def secret_stretches(*contents: bytes, width: int = 12) -> list[bytes]:
    """Every `width`-byte stretch of each secret (any one served would be a leak)."""
    return [content[k:k + width] for content in contents for k in range(0, max(1, len(content) - width + 1))]


def test_the_corpus_is_generated_reproducibly_and_is_big_enough():
    first = traversal_corpus(5, "/tmp/x/secret.mcap")
    assert first == traversal_corpus(5, "/tmp/x/secret.mcap")
    assert len(set(first)) >= 200


def test_no_path_reaches_a_file_outside_the_replay_and_static_folders(traversal_site):
    server, good, root = traversal_site
    corpus = traversal_corpus(2026, str(root / "secret.mcap"))
    server_source = (Path(arena_server.__file__)).read_bytes()
    outside = (root / "outside" / "outside.mcap").read_bytes()
    leaks = secret_stretches(SECRET_TEXT.encode()) + [SECRET_TEAM.encode(), b"root:x:0:0", b"def replay_path",
                                                       server_source[1000:1040]]
    # The files that may be served are served: the leak checks below are not vacuous.
    status, answer = raw_get(server.port, b"/replays/good.mcap")
    assert status == 200 and answer.endswith(good.read_bytes())
    assert raw_get(server.port, b"/api/replays/good.mcap")[0] == 200
    assert raw_get(server.port, b"/static/view.js")[0] == 200
    failures = []
    for target in corpus:
        status, answer = raw_get(server.port, target)
        not_http = any(byte < 0x21 or byte > 0x7E for byte in target)
        if not (status is not None and 400 <= status < 500 or status is None and not_http):
            failures.append((target[:120], status))
        if any(leak in answer for leak in leaks) or outside[:64] in answer:
            failures.append((target[:120], "leaked a secret"))
    assert failures == []
    # The listings do not follow links out either, over HTTP or the lobby's websocket.
    status, listing = raw_get(server.port, b"/api/replays")
    files = {entry["file"] for entry in json.loads(listing.split(b"\r\n\r\n", 1)[1])["replays"]}
    assert status == 200 and files == {"good.mcap"}
    assert not any(leak in listing for leak in leaks)

    async def lobby() -> str:
        async with connect(f"ws://127.0.0.1:{server.port}/ws/lobby") as ws:
            return await asyncio.wait_for(ws.recv(), 10)

    text = asyncio.run(lobby()).encode()
    assert [r["file"] for r in json.loads(text)["replays"]] == ["good.mcap"]
    assert not any(leak in text for leak in leaks)
    # The salvage at start left the linked *.mcap.part files alone: nothing was copied in.
    kept = sorted(p.name for p in (root / "replays").iterdir() if not p.is_symlink())
    assert kept == ["good.mcap", "hardlink.mcap", "rescued-hard.mcap.part"]
    assert (root / "outside" / "outside.mcap").read_bytes() == outside



def test_hostile_queries_on_the_replay_api_get_json_answers_never_a_server_error(traversal_site):
    server, _, _ = traversal_site
    rng = random.Random(77)
    values = ["", "0", "-1", "5", "999", "1000", "-999999999", "999999999", "9999999999", "1e3", "0x10", "1.5", "%00",
              "%ff", "NaN", "--1", "+5", "%20" + "7", "1;2", "[1]", "%2e%2e%2f", "a" * 3000]
    targets = [f"/api/replays/good.mcap/frames?from={rng.choice(values)}&to={rng.choice(values)}" for _ in range(80)]
    targets += [f"/api/replays/good.mcap/frames?from={rng.choice(values)}&from={rng.choice(values)}" for _ in range(10)]
    targets += ["/api/replays/good.mcap/frames?" + "&".join(f"k{k}=v" for k in range(500)),
                "/api/replays/good.mcap/frames?from", "/api/replays/good.mcap/frames?=&=&&", "/api/replays/good.mcap/nonesuch",
                "/api/replays/good.mcap/events?from=1", "/healthz?x=%00", "/api/matches?%ff=%fe", "/api/replays?" + "a" * 7000,
                "//[x/replays/good.mcap", "//[::1]/replays/good.mcap", "//host:99999/healthz", "*"]
    with fuzz_faults(server) as faults:
        for target in targets:
            status, answer = raw_get(server.port, target.encode())
            body = answer.split(b"\r\n\r\n", 1)[1] if status else b""
            assert status in (200, 400, 404, 414), (target[:100], status)
            if status in (200, 400) and b"application/json" in answer.split(b"\r\n\r\n", 1)[0]:
                json.loads(body)
    assert faults.records == []
