"""Hostile websocket clients against a live server: a reproducible corpus of malformed frames.

Starts `arena serve` in this process (`start_in_thread`, on loopback) with three live matches at
5 ticks/s: an RTS match a spectator watches all along, and an RTS and a soccer match with a human
seat each, whose seats the fuzzer plays.  Then it sends a corpus generated from `--seed`
(random bytes, invalid and truncated UTF-8, binary frames where text is expected, JSON nested up
to 100,000 deep, frames over the 4 KiB / 16 KiB inbound caps, valid JSON of the wrong types,
unknown commands, forged and stale seat tokens and unknown match ids, floods, websocket protocol
violations) to /ws/lobby, /ws/watch/<id> and /ws/play/<id>, from raw sockets so that nothing
tidies the frames up.  Many frames share a connection; a connection the server closes is
replaced by a new one.

Each frame has an expected answer: an error message, nothing, or a close code documented in
docs/live-protocol.md.  The report lists every connection whose answers differ, what the server
logged at WARNING or above (and what reached the event loop's exception handler or a thread's
excepthook), and the matches' tick lateness while the fuzz ran, as the server records it.
`tests/fault/test_ws_fuzz.py` runs 10,000 frames and asserts; this script runs as many as asked
and prints figures:

    python bench/fuzz.py --frames 200000 --json
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import logging
import random
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from websockets.utils import apply_mask  # noqa: E402

from web_viewer import server as arena_server  # noqa: E402
from web_viewer import session as arena_session  # noqa: E402
from web_viewer.lobby import LiveMatch, quote_spec  # noqa: E402

TEXT, BINARY, CONTINUATION, CLOSE, PING, PONG = 0x1, 0x2, 0x0, 0x8, 0x9, 0xA
RATE = 5.0
"""Ticks per second of the fuzzed matches: one period is 200 ms."""
MAX_DEPTH = arena_session.MAX_MESSAGE_DEPTH
PROTOCOL_CLOSE = {1002, 1007, 1009}


# -- frames ------------------------------------------------------------------------------------------
def frame(opcode: int, payload: bytes, rng: random.Random, *, fin: bool = True, rsv: int = 0, masked: bool = True,
          claimed_length: int | None = None) -> bytes:
    """One websocket frame as a client sends it (masked unless told otherwise)."""
    length = len(payload) if claimed_length is None else claimed_length
    head = bytes([(0x80 if fin else 0) | rsv << 4 | opcode])
    mask_bit = 0x80 if masked else 0
    if length < 126:
        head += bytes([mask_bit | length])
    elif length < 1 << 16:
        head += bytes([mask_bit | 126]) + length.to_bytes(2, "big")
    else:
        head += bytes([mask_bit | 127]) + length.to_bytes(8, "big")
    if not masked:
        return head + payload
    key = rng.randbytes(4)
    return head + key + apply_mask(payload, key)


def close_payload(code: int, reason: bytes = b"") -> bytes:
    return code.to_bytes(2, "big") + reason


# -- the corpus --------------------------------------------------------------------------------------
@dataclass
class Probe:
    """One client message (one or more frames) and the answer the protocol gives it."""

    kind: str
    wire: bytes
    frames: int = 1
    answer: str = "error"
    """'error' (an error message), 'none' (no reply), or 'close' (the connection closes)."""
    close: int | None = None
    protocol: bool = False
    """Closed by the websocket layer itself, before the handler sees earlier messages: replies to
    those may be cut short."""
    counted: bool = True
    """A data message, which the flood guard counts (control frames are not)."""


@dataclass
class Batch:
    """The probes of one connection, in order; the endpoint's path is filled in when it runs."""

    index: int
    endpoint: str
    """'lobby', 'watch', 'play-rts', 'play-soccer', or 'handshake' (a path of its own)."""
    probes: list[Probe] = field(default_factory=list)
    path: str | None = None
    expect: set[int] = field(default_factory=set)
    """Handshake batches: the close codes or HTTP statuses allowed ('open' is 0)."""

    @property
    def frames(self) -> int:
        return sum(p.frames for p in self.probes)


CAPS = {"lobby": arena_session.SPECTATOR_MAX_BYTES, "watch": arena_session.SPECTATOR_MAX_BYTES,
        "play-rts": arena_session.PLAYER_MAX_BYTES, "play-soccer": arena_session.PLAYER_MAX_BYTES}
FLOODS = {"lobby": arena_session.SPECTATOR_MESSAGES, "watch": arena_session.SPECTATOR_MESSAGES,
          "play-rts": arena_session.PLAYER_MESSAGES, "play-soccer": arena_session.PLAYER_MESSAGES}
WIRE_MAX = arena_session.PLAYER_MAX_BYTES
"""The largest message the websocket layer takes at all (its max_size)."""


class Corpus:
    """Generates the batches from a seed; the same seed and size give the same frames."""

    def __init__(self, seed: int, marker: str = "/nonexistent/arena-fuzz-marker"):
        self.rng = random.Random(seed)
        self.marker = marker
        """A file the dangerous team specs would create if the server ran them."""

    # -- building blocks ---------------------------------------------------------------------------
    def text(self, kind: str, value: Any, answer: str = "error", *, raw: str | None = None) -> Probe:
        body = raw if raw is not None else json.dumps(value)
        return Probe(kind, frame(TEXT, body.encode(), self.rng), answer=answer)

    def junk_value(self, depth: int = 0) -> Any:
        rng = self.rng
        choice = rng.randrange(9 if depth < 3 else 6)
        if choice == 0:
            return rng.randint(-10**12, 10**12)
        if choice == 1:
            return rng.choice([0.5, -1e300, 1e-300, float("nan"), float("inf"), -0.0])
        if choice == 2:
            return self.unicode_string(rng.randint(0, 20))
        if choice == 3:
            return rng.choice([True, False, None])
        if choice == 4:
            return rng.choice(["", "ping", "\ud800", "\x00", "../../etc/passwd", "<script>"])
        if choice == 5:
            return rng.randint(-2**70, 2**70)
        if choice == 6:
            return [self.junk_value(depth + 1) for _ in range(rng.randint(0, 4))]
        return {self.unicode_string(rng.randint(0, 8)): self.junk_value(depth + 1) for _ in range(rng.randint(0, 4))}

    def unicode_string(self, length: int) -> str:
        rng = self.rng
        planes = [(0x20, 0x7E), (0xA0, 0x2FF), (0x400, 0x4FF), (0x4E00, 0x9FFF), (0x1F300, 0x1FAFF),
                  (0xE000, 0xF8FF), (0x10000, 0x10FFFF), (0x0, 0x1F), (0x300, 0x36F)]
        out = []
        for _ in range(length):
            low, high = rng.choice(planes)
            out.append(chr(rng.randint(low, high)))
        return "".join(out)

    def nested(self, low: int, high: int, room: int) -> str:
        """JSON nested between `low` and `high` deep, in at most `room` bytes."""
        opener, closer = self.rng.choice([("[", "]"), ('{"a":', "}")])
        depth = self.rng.randint(low, max(low, min(high, (room - 1) // (len(opener) + 1))))
        return opener * depth + "1" + closer * depth

    # -- probes every endpoint answers the same way ------------------------------------------------
    def common(self, cap: int) -> Probe:
        rng = self.rng
        choice = rng.randrange(16)
        if choice == 0:
            junk = "".join(chr(rng.randint(0x20, 0x7E)) for _ in range(rng.randint(0, 300)))
            return self.text("junk_text", None, raw=junk if not junk.lstrip().startswith("{") else "x" + junk)
        if choice == 1:
            return self.text("unicode_text", None, raw="\u2603" + self.unicode_string(rng.randint(0, 200)))
        if choice == 2:
            value = rng.choice([[], [1, 2], 5, -0.5, "type", None, True, {}, {"kind": "ping"}, {"type": 5},
                                {"type": None}, {"type": ["ping"]}, {"type": {"ping": 1}}, {"TYPE": "ping"},
                                [{"type": "ping"}], "{\"type\": \"ping\"}"])
            return self.text("wrong_types", value)
        if choice == 3:
            return self.text("unknown_command", {"type": self.unicode_string(rng.randint(0, 40)) or "x",
                                                 "args": self.junk_value()})
        if choice == 4:
            return self.text("deep_json", None, raw=self.nested(MAX_DEPTH + 1, 5000, cap))
        if choice == 5:
            raw = '{"type": "ping", "x": ' + self.nested(MAX_DEPTH, 3000, cap - 30) + "}"
            return self.text("deep_field", None, raw=raw)
        if choice == 6:
            raw = '{"type": "ping", "x": ' + self.nested(1, MAX_DEPTH - 2, cap - 30) + "}"
            return self.text("shallow_field", None, "none", raw=raw)
        if choice == 7:
            prefix = '{"type": "ping", "pad": "'
            size = rng.choice([cap, cap - 1, rng.randint(cap // 2, cap)])
            return self.text("big_within_cap", None, "none", raw=prefix + "x" * (size - len(prefix) - 2) + '"}')
        if choice == 8:
            digits = rng.randint(4301, min(cap - 40, 12000)) if cap > 4400 else rng.randint(100, 4000)
            answer = "error" if digits > 4300 else "none"  # Python refuses ints over 4,300 digits
            return self.text("long_int", None, answer, raw='{"type": "ping", "n": ' + "9" * digits + "}")
        if choice == 9:
            literal = rng.choice(["NaN", "Infinity", "-Infinity", "1e999", "-1e999", "1e-999"])
            return self.text("odd_number", None, "none", raw='{"type": "ping", "n": ' + literal + "}")
        if choice == 10:
            return self.text("lone_surrogate", None, raw='{"type": "\\ud800\\udfff\\udc00"}')
        if choice == 11:
            return self.fragmented(json.dumps({"type": "ping", "pad": self.unicode_string(rng.randint(0, 60))}), "none")
        if choice == 12:
            return self.fragmented("not json " + self.unicode_string(rng.randint(0, 60)), "error")
        if choice == 13:
            payload = rng.randbytes(rng.randint(0, 125))
            return Probe("control_ping", frame(PING, payload, rng), answer="none", counted=False)
        if choice == 14:
            return self.text("ping", {"type": "ping"}, "none")
        return self.text("ping_extra", {"type": "ping", "extra": self.junk_value()}, "none")

    def fragmented(self, text: str, answer: str) -> Probe:
        rng = self.rng
        data = text.encode()
        cuts = sorted(rng.sample(range(len(data) + 1), k=min(len(data) + 1, rng.randint(1, 4))))
        pieces = [data[a:b] for a, b in zip([0] + cuts, cuts + [len(data)])]
        wire, frames = b"", 0
        for k, piece in enumerate(pieces):
            wire += frame(TEXT if k == 0 else CONTINUATION, piece, rng, fin=k == len(pieces) - 1)
            frames += 1
            if rng.random() < 0.3 and k < len(pieces) - 1:
                wire += frame(PING, b"between fragments", rng)  # control frames may interleave
                frames += 1
        return Probe("fragmented", wire, frames=frames, answer=answer)

    # -- probes that end a connection --------------------------------------------------------------
    def closing(self, endpoint: str) -> Probe:
        rng, cap = self.rng, CAPS[endpoint]
        choice = rng.randrange(12)
        if choice == 0:
            return Probe("binary_random", frame(BINARY, rng.randbytes(rng.randint(0, 3000)), rng), answer="close",
                         close=1003)
        if choice == 1:
            body = json.dumps({"type": "ping"}).encode()
            return Probe("binary_json", frame(BINARY, body, rng), answer="close", close=1003)
        if choice == 2 and cap < WIRE_MAX:
            size = rng.choice([cap + 1, rng.randint(cap + 1, WIRE_MAX)])
            prefix = '{"type": "ping", "pad": "'
            body = (prefix + "y" * (size - len(prefix) - 2) + '"}').encode()
            return Probe("over_cap", frame(TEXT, body, rng), answer="close", close=1009)
        if choice in (2, 3):
            size = rng.choice([WIRE_MAX + 1, rng.randint(WIRE_MAX + 1, 200_000)])
            return Probe("over_max", frame(TEXT, b"z" * size, rng), answer="close", close=1009, protocol=True)
        if choice == 4:
            return Probe("deep_100k", frame(TEXT, ("[" * 100_000 + "]" * 100_000).encode(), rng), answer="close",
                         close=1009, protocol=True)
        if choice == 5:
            claimed = rng.choice([WIRE_MAX + 1, 1 << 31, (1 << 63) - 1])
            return Probe("length_lie", frame(TEXT, b"{}", rng, claimed_length=claimed), answer="close", close=1009,
                         protocol=True)
        if choice == 6:
            return self.invalid_utf8()
        if choice == 7:
            return self.protocol_violation()
        if choice == 8:
            code = rng.choice([1000, 1001, 3000, 4000, rng.randint(3000, 4999)])
            reason = self.unicode_string(rng.randint(0, 20)).encode()[:100]
            return Probe("client_close", frame(CLOSE, close_payload(code, reason), rng), answer="close", close=code,
                         protocol=True, counted=False)
        if choice == 9:
            code = rng.choice([0, 999, 1004, 1005, 1006, 1015, 2999, 5000, 65535])
            return Probe("bad_close_code", frame(CLOSE, close_payload(code), rng), answer="close", close=1002,
                         protocol=True, counted=False)
        if choice == 10:
            return Probe("close_bad_reason", frame(CLOSE, close_payload(1000, b"\xff\xfe"), rng), answer="close",
                         close=1007, protocol=True, counted=False)
        return Probe("close_one_byte", frame(CLOSE, b"\x03", rng), answer="close", close=1002, protocol=True,
                     counted=False)

    def invalid_utf8(self) -> Probe:
        rng = self.rng
        bad = rng.choice([b"\xff", b"\xc0\xaf", b"\xed\xa0\x80", b"\xf4\x90\x80\x80", b"\xe2\x82", b"\x80",
                          b"\xf8\x88\x80\x80\x80", "é".encode()[:1]])
        head = json.dumps({"type": "ping", "x": self.unicode_string(rng.randint(0, 30))}).encode()
        where = rng.randrange(3)
        body = head[:-2] + bad + head[-2:] if where == 0 else (head + bad if where == 1 else rng.randbytes(40) + bad)
        if rng.random() < 0.3:  # split across fragments, the bad sequence in the last one
            wire = frame(TEXT, body[:5], rng, fin=False) + frame(CONTINUATION, body[5:], rng)
            return Probe("invalid_utf8", wire, frames=2, answer="close", close=1007, protocol=True)
        return Probe("invalid_utf8", frame(TEXT, body, rng), answer="close", close=1007, protocol=True)

    def protocol_violation(self) -> Probe:
        rng = self.rng
        ping = json.dumps({"type": "ping"}).encode()
        choice = rng.randrange(8)
        if choice == 0:
            wire, kind = frame(TEXT, ping, rng, masked=False), "unmasked"
        elif choice == 1:
            wire, kind = frame(TEXT, ping, rng, rsv=rng.randint(1, 7)), "reserved_bits"
        elif choice == 2:
            wire, kind = frame(rng.choice([3, 4, 5, 6, 7, 11, 12, 13, 14, 15]), ping, rng), "reserved_opcode"
        elif choice == 3:
            wire, kind = frame(PING, rng.randbytes(rng.randint(126, 1000)), rng), "control_too_long"
        elif choice == 4:
            wire, kind = frame(PING, b"x", rng, fin=False), "fragmented_control"
        elif choice == 5:
            wire, kind = frame(CONTINUATION, ping, rng), "orphan_continuation"
        elif choice == 6:
            wire = frame(TEXT, ping[:3], rng, fin=False) + frame(TEXT, ping, rng)
            kind = "text_inside_fragments"
        else:
            wire, kind = frame(BINARY, b"ab", rng, fin=False) + frame(TEXT, ping, rng), "text_inside_binary"
        return Probe(kind, wire, frames=1 + ("inside" in kind), answer="close", close=1002, protocol=True)

    def flood(self, endpoint: str) -> list[Probe]:
        """One message more than the flood guard allows in its window."""
        probes = [self.text("flood", {"type": "ping"}, "none") for _ in range(FLOODS[endpoint])]
        last = self.text("flood", {"type": "ping"}, "close")
        last.close = 1008
        return probes + [last]

    # -- endpoint-specific probes ------------------------------------------------------------------
    def lobby(self) -> Probe:
        rng = self.rng
        if rng.random() < 0.5:
            return self.common(CAPS["lobby"])
        if rng.random() < 0.5:
            return self.text("start_match_bad", self.bad_start_match())
        return self.text("play_bad", self.bad_play())

    def dangerous_spec(self) -> str:
        rng = self.rng
        quoted = quote_spec(f"touch {self.marker}")
        return rng.choice([
            f"process(cmd={quoted})",
            f"human(assist={quote_spec('process(cmd=' + quoted + ')')})",
            "human",
            "cgrl(path=/etc/passwd)",
            "cgrl(path=../../../../etc/hostname)",
            "cgrl:../../../../etc/passwd",
            "cgrl(name=../linear)",
            "process(cmd=/bin/true)",
        ])

    def bad_team(self) -> Any:
        rng = self.rng
        return rng.choice([self.dangerous_spec(), "nonesuch", "", "scripted(", "scripted(seed=)", "random(x=1)",
                           "9lives", "random" * 40, 5, None, ["random"], {"name": "random"}])

    def bad_start_match(self) -> dict[str, Any]:
        rng = self.rng
        game = rng.choice(["rts", "soccer"])
        message: dict[str, Any] = {"type": "start_match", "game": game, "scenario": None,
                                   "teams": ["random", "random"], "ticks_per_second": 10}
        mutation = rng.randrange(6)
        if mutation == 0:
            teams = ["random", "random"]
            teams[rng.randrange(2)] = self.bad_team()
            message["teams"] = rng.choice([teams, "random", ["random"], ["random"] * 3, None, {"0": "random"}])
        elif mutation == 1:
            message["game"] = rng.choice(["chess", "", "RTS", "../rts", 5, None, ["rts"], self.unicode_string(5)])
        elif mutation == 2:
            message["ticks_per_second"] = rng.choice([True, "10", 0, -1, 0.01, 201, 1e308, float("nan"), None, [10]])
        elif mutation == 3:
            message["max_ticks"] = rng.choice([True, 0, -5, 1_000_001, 1.5, "10", [1]])
        elif mutation == 4:
            message["scenario"] = rng.choice([5, [], {}, "10v10.toml", "../../etc/passwd", "99v99", "4V4"])
        else:
            message["teams"] = [self.dangerous_spec(), "random"]
        return message

    def bad_play(self) -> dict[str, Any]:
        rng = self.rng
        message: dict[str, Any] = {"type": "play", "game": "soccer", "opponent": "random"}
        mutation = rng.randrange(7)
        if mutation == 0:
            message["game"] = rng.choice(["chess", "", 5, None, ["soccer"]])
        elif mutation == 1:
            message["opponent"] = self.bad_team()
        elif mutation == 2:
            message["side"] = rng.choice([2, -1, "0", 0.5, None, [0]])
        elif mutation == 3:
            message["name"] = rng.choice(["a b", "x" * 33, "ünïcode", "../x", 5, "<b>"])
        elif mutation == 4:
            message["assist"] = rng.choice([self.dangerous_spec(), "nonesuch", 5])
        elif mutation == 5:
            message["ticks_per_second"] = rng.choice([True, "5", -1, 0.01, 500, float("inf")])
        else:
            message["scenario"] = rng.choice(["99v99", 5, "4v4.toml"])
        return message

    def watch(self) -> Probe:
        rng = self.rng
        if rng.random() < 0.7:
            return self.common(CAPS["watch"])
        command = rng.choice([self.rts_command(valid=True), self.soccer_command(valid=True)[0],
                              {"type": "pause", "paused": True}, {"type": "start_match"}])
        return self.text("spectator_command", command)

    def rts_command(self, valid: bool) -> dict[str, Any]:
        rng = self.rng
        units = [rng.randint(-2**31 + 1, 2**31 - 1) if rng.random() < 0.2 else rng.randrange(25)
                 for _ in range(rng.randint(1, 64))]
        order = rng.choice(["move", "attack", "hold", "stop"])
        command: dict[str, Any] = {"type": "order", "units": units, "order": order}
        if order == "move":
            command["x"], command["y"] = (rng.choice([rng.randrange(200), rng.randint(-2**31 + 1, 2**31 - 1)])
                                          for _ in range(2))
        if order == "attack":
            command["target"] = rng.choice([rng.randrange(25), -1, 2**31 - 1])
        if rng.random() < 0.2:
            command["extra"] = self.junk_value()
        if valid:
            return command
        mutation = rng.randrange(8)
        if mutation == 0:
            command["units"] = rng.choice([[], list(range(65)), "0", 5, None, {"0": 1}])
        elif mutation == 1:
            command["units"] = units[:-1] + [rng.choice([True, 1.5, "3", None, 2**31, -(2**31), [1]])]
        elif mutation == 2:
            command["order"] = rng.choice(["warp", "", None, 5, "MOVE", ["move"]])
        elif mutation == 3:
            command.update(order="move", x=rng.choice([1.5, "3", True, 2**31, None, float("nan")]), y=1)
        elif mutation == 4:
            command.update(order="move")
            command.pop("x", None)
            command["y"] = 3
        elif mutation == 5:
            command.update(order="attack", target=rng.choice(["1", True, 0.5, None, [1]]))
        elif mutation == 6:
            command = {"type": rng.choice(["input", "kick", "switch", "orders", ""]), "direction": "N"}
        else:
            command = {"type": "presence", "connected": rng.choice([1, "yes", None, 0])}
        return command

    def soccer_command(self, valid: bool) -> tuple[dict[str, Any], bool]:
        rng = self.rng
        if valid:
            return rng.choice([
                {"type": "input", "direction": rng.choice(["N", "E", "S", "W", None])},
                {"type": "input"},
                {"type": "kick", "action": "shoot"},
                {"type": "kick", "action": "pass", "to": rng.choice([rng.randrange(16), -5, 2**31 - 1])},
                {"type": "switch", "unit": rng.choice([rng.randrange(16), None, -1])},
                {"type": "presence", "connected": rng.choice([True, False])},
            ]), True
        return rng.choice([
            {"type": "input", "direction": rng.choice(["NE", "n", "", 5, ["N"]])},
            {"type": "kick", "action": rng.choice(["lob", None, 5])},
            {"type": "kick", "action": "pass", "to": rng.choice(["1", True, 1.5, None])},
            {"type": "switch", "unit": rng.choice(["1", True, 2.5, [1]])},
            {"type": "order", "units": [1], "order": "hold"},
            {"type": "presence", "connected": "yes"},
            {"type": self.unicode_string(rng.randint(1, 10))},
        ]), False

    def play(self, game: str) -> list[Probe]:
        rng, endpoint = self.rng, f"play-{game}"
        roll = rng.random()
        if roll < 0.4:
            return [self.common(CAPS[endpoint])]
        if roll < 0.45:
            return [self.text("pause", {"type": "pause", "paused": self.junk_value()}, "none")]
        valid = rng.random() < 0.5
        if game == "rts":
            command = self.rts_command(valid)
        else:
            command, valid = self.soccer_command(valid)
        if rng.random() < 0.05:  # a well-formed command with a deep extra field
            raw = json.dumps(command)[:-1] + ', "deep": ' + self.nested(MAX_DEPTH, 990, 8000) + "}"
            return [self.text("deep_command", None, raw=raw)]
        return [self.text("command_valid" if valid else "command_invalid", command, "none" if valid else "error")]

    # -- handshakes --------------------------------------------------------------------------------
    def handshake(self, index: int) -> Batch:
        """A connection whose path alone is wrong: an unknown match or endpoint, a bad token."""
        rng = self.rng
        choice = rng.randrange(6)
        if choice == 0:
            match_id = rng.choice([
                "m999", "demo", "", "M1", "m1%20", "%2e%2e%2fm1", "..%2fm1", "m1%00", "x" * 41, "x" * 2000,
                "z" + "".join(rng.choice("abcdefghijklmnopqrstuvwxyz0123456789_-") for _ in range(rng.randint(0, 39))),
                "%F0%9F%92%A5", "m1/../m2", "%ff%fe",
            ])
            return Batch(index, "handshake", path=f"/ws/watch/{match_id}", expect={4404})
        if choice == 1:
            path = rng.choice(["/ws/", "/ws/nonesuch", "/ws/lobby/x", "/ws/watch", "/ws/play", "/ws/LOBBY",
                               "/ws/lobby%00", "/ws//lobby", "/ws/" + "a" * 3000])
            return Batch(index, "handshake", path=path, expect={4404})
        if choice == 2:
            token = rng.choice(["", "forged", "A" * 32, "x" * 6000, "%00", "%F0%9F%92%A5", "'%20OR%201=1%20--",
                                base64.urlsafe_b64encode(rng.randbytes(24)).decode().rstrip("=")])
            return Batch(index, "handshake", path="/ws/play/{play-rts}?token=" + token, expect={4403})
        if choice == 3:
            return Batch(index, "handshake", path=rng.choice(["/ws/play/{play-rts}", "/ws/play/{play-rts}?token",
                                                              "/ws/play/{play-rts}?tok={token-rts}"]), expect={4403})
        if choice == 4:
            path = rng.choice(["/ws/play/{play-rts}?token={token-soccer}", "/ws/play/{play-soccer}?token={token-rts}",
                               "/ws/play/{stale}?token={token-stale}", "/ws/play/{play-rts}?token={token-stale}",
                               "/ws/play/m999?token={token-rts}", "/ws/play/{watch}?token={token-rts}"])
            return Batch(index, "handshake", path=path, expect={4403})
        return Batch(index, "handshake", path="/ws/play/{play-rts}?token={token-rts}%00", expect={4403})

    # -- the batches -------------------------------------------------------------------------------
    def batches(self, frames: int) -> Iterator[Batch]:
        """Batches until at least `frames` frames have been generated."""
        rng = self.rng
        sent = index = 0
        endpoints = ["lobby", "watch", "play-rts", "play-soccer"]
        while sent < frames:
            index += 1
            roll = rng.random()
            if roll < 0.06:
                yield self.handshake(index)
                continue
            endpoint = rng.choices(endpoints, weights=[3, 3, 2, 2])[0]
            batch = Batch(index, endpoint)
            if roll < 0.09:
                batch.probes = self.flood(endpoint)
            elif roll < 0.10:
                batch.probes = [Probe("random_wire", rng.randbytes(rng.randint(1, 64)), answer="any")]
            else:
                room = FLOODS[endpoint] - 3  # leaves room for an unpause and the sentinel
                size = rng.randint(1, room if rng.random() < 0.3 else min(room, 40))
                while len(batch.probes) < size:
                    if endpoint == "lobby":
                        batch.probes.append(self.lobby())
                    elif endpoint == "watch":
                        batch.probes.append(self.watch())
                    else:
                        batch.probes.extend(self.play(endpoint.removeprefix("play-")))
                batch.probes = batch.probes[:size]
                if endpoint.startswith("play-") and any(p.kind == "pause" for p in batch.probes):
                    batch.probes.append(self.text("pause", {"type": "pause", "paused": False}, "none"))
                if rng.random() < 0.4:
                    batch.probes.append(self.closing(endpoint))
            sent += batch.frames
            yield batch


# -- running ---------------------------------------------------------------------------------------
@dataclass
class Outcome:
    """What the server answered one batch's connection."""

    batch: Batch
    http_status: int | None = None
    close: int | None = None
    """The code of the server's close frame; 0 when the connection stayed open; None when it
    ended with no close frame."""
    errors: int = 0
    sentinel: bool = False
    bad_messages: list[str] = field(default_factory=list)
    problem: str | None = None


async def read_frame(reader: asyncio.StreamReader) -> tuple[int, bytes]:
    """One frame from the server (servers do not mask)."""
    head = await reader.readexactly(2)
    opcode, length = head[0] & 0x0F, head[1] & 0x7F
    if length == 126:
        length = int.from_bytes(await reader.readexactly(2), "big")
    elif length == 127:
        length = int.from_bytes(await reader.readexactly(8), "big")
    return opcode, await reader.readexactly(length)


def handshake_request(path: str, port: int, rng: random.Random) -> bytes:
    key = base64.b64encode(rng.randbytes(16)).decode()
    return (f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode()


async def run_batch(port: int, batch: Batch, path: str, rng: random.Random, timeout_s: float = 20.0) -> Outcome:
    """Connect, send the batch (and a sentinel that must be answered last), read the answers."""
    outcome = Outcome(batch)
    closes = batch.probes and batch.probes[-1].answer in ("close", "any")
    tag = f"sentinel-{batch.index}"
    wire = b"".join(p.wire for p in batch.probes)
    if batch.endpoint != "handshake" and not closes:
        wire += frame(TEXT, json.dumps({"type": tag}).encode(), rng)
    reader, writer = await asyncio.open_connection("127.0.0.1", port, limit=1 << 20)
    sender = None
    try:
        writer.write(handshake_request(path, port, rng))
        head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), timeout_s)
        status = int(head.split(b" ", 2)[1])
        if status != 101:
            outcome.http_status = status
            return outcome

        async def send() -> None:
            try:
                writer.write(wire)
                await writer.drain()
            except (ConnectionError, OSError):
                pass  # the server closed first; its close frame says why

        sender = asyncio.create_task(send())
        deadline = time.monotonic() + (0.5 if batch.probes and batch.probes[-1].answer == "any" else timeout_s)
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                outcome.close = 0
                return outcome
            try:
                opcode, payload = await asyncio.wait_for(read_frame(reader), remaining)
            except TimeoutError:
                continue
            if opcode == TEXT:
                try:
                    message = json.loads(payload)
                    kind = message["type"]
                    if not isinstance(kind, str):
                        raise TypeError(kind)
                except (ValueError, KeyError, TypeError):
                    outcome.bad_messages.append(payload[:200].decode("utf-8", "replace"))
                    continue
                if kind == "error":
                    if repr(tag) in message.get("message", "") and not outcome.sentinel:
                        outcome.sentinel = True
                        writer.write(frame(CLOSE, close_payload(1000), rng))
                    else:
                        outcome.errors += 1
                elif kind in ("match_started", "seat") and batch.endpoint == "lobby":
                    outcome.bad_messages.append(payload[:200].decode("utf-8", "replace"))
            elif opcode == CLOSE:
                outcome.close = int.from_bytes(payload[:2], "big") if len(payload) >= 2 else 1005
                try:
                    writer.write(frame(CLOSE, payload[:2], rng))
                except (ConnectionError, OSError):
                    pass
                return outcome
            elif opcode == PING:
                writer.write(frame(PONG, payload, rng))
            elif opcode not in (PONG, BINARY):
                outcome.bad_messages.append(f"opcode {opcode}")
    except (asyncio.IncompleteReadError, ConnectionError, OSError):
        outcome.close = None
        return outcome
    finally:
        if sender is not None:
            sender.cancel()
        writer.transport.abort()


def judge(outcome: Outcome) -> str | None:
    """What is wrong with a connection's answers, or None."""
    batch = outcome.batch
    if outcome.bad_messages:
        return f"messages that are not JSON objects with a type, or unexpected: {outcome.bad_messages[:3]}"
    if batch.endpoint == "handshake":
        got = outcome.http_status if outcome.http_status is not None else outcome.close
        return None if got in batch.expect else f"expected {sorted(batch.expect)}, got {got} (HTTP {outcome.http_status})"
    if outcome.http_status is not None:
        return f"the handshake was refused with HTTP {outcome.http_status}"
    last = batch.probes[-1]
    counted = [p for p in batch.probes if p.counted]
    if last.answer == "any":
        return None if outcome.close in ({0, 1000} | PROTOCOL_CLOSE | {1003, 1008}) else f"closed with {outcome.close}"
    expected_errors = sum(p.answer == "error" for p in batch.probes)
    if last.answer == "close":
        if outcome.close != last.close:
            return f"the last frame ({last.kind}) should close with {last.close}, got {outcome.close}"
        if last.protocol:
            return None if outcome.errors <= expected_errors else f"{outcome.errors} errors, at most {expected_errors}"
    elif not outcome.sentinel or outcome.close != 1000:
        return f"the sentinel was not answered (close {outcome.close}, {outcome.errors} errors so far)"
    if len(counted) + (last.answer != "close") > FLOODS[batch.endpoint] and last.close != 1008:
        return "the batch is over the flood limit: a corpus bug"
    if outcome.errors != expected_errors:
        kinds = Counter(p.kind for p in batch.probes if p.answer == "error")
        return f"{outcome.errors} error replies, expected {expected_errors} ({dict(kinds)})"
    return None


class ServerFaults:
    """Collects what the server reports as failures: log records at WARNING and above, the event
    loop's exception handler, and threads' uncaught exceptions."""

    def __init__(self, server: arena_server.ArenaServer):
        self.server = server
        self.records: list[str] = []
        self._handler = logging.Handler(logging.WARNING)
        self._handler.emit = self._record
        self._hook = threading.excepthook

    def _record(self, record: logging.LogRecord) -> None:
        line = f"{record.name}: {record.getMessage()}"
        if record.exc_info and record.exc_info[1] is not None:
            import traceback

            where = traceback.extract_tb(record.exc_info[2])[-1]
            line += f": {record.exc_info[1]!r} at {Path(where.filename).name}:{where.lineno}"
        self.records.append(line)

    def __enter__(self) -> "ServerFaults":
        logging.getLogger().addHandler(self._handler)

        def loop_handler(loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
            self.records.append(f"event loop: {context.get('message')} {context.get('exception')!r}")

        installed = threading.Event()
        self.server._loop.call_soon_threadsafe(lambda: (self.server._loop.set_exception_handler(loop_handler),
                                                        installed.set()))
        installed.wait(5)

        def thread_hook(args: Any) -> None:
            self.records.append(f"thread {args.thread.name if args.thread else '?'}: {args.exc_type.__name__}: "
                                f"{args.exc_value}")
            self._hook(args)

        threading.excepthook = thread_hook
        return self

    def __exit__(self, *exc: Any) -> None:
        logging.getLogger().removeHandler(self._handler)
        threading.excepthook = self._hook


_CANARY = """
import select, sys, time
worst = 0.0
while not select.select([sys.stdin], [], [], 0)[0]:
    start = time.perf_counter()
    time.sleep(0.01)
    worst = max(worst, time.perf_counter() - start - 0.01)
print(round(worst * 1000, 1))
"""


class SchedulingCanary:
    """A bare process sleeping 10 ms at a time beside the server: its worst oversleep is how long
    the machine itself (other jobs, a VM's stolen CPU) held processes up during the run, which no
    server can do better than."""

    def __enter__(self) -> "SchedulingCanary":
        import subprocess

        self.process = subprocess.Popen([sys.executable, "-c", _CANARY], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        text=True)
        self.worst_ms: float | None = None
        return self

    def __exit__(self, *exc: Any) -> None:
        out, _ = self.process.communicate("stop\n", timeout=10)
        self.worst_ms = float(out)


@dataclass
class Targets:
    """The live matches the fuzz aims at, and the seat tokens."""

    watch: LiveMatch
    seats: dict[str, tuple[LiveMatch, str]]
    stale: tuple[LiveMatch, str]

    def path(self, batch: Batch) -> str:
        names = {"watch": self.watch.id, "stale": self.stale[0].id, "token-stale": self.stale[1]}
        for game, (live, token) in self.seats.items():
            names[f"play-{game}"], names[f"token-{game}"] = live.id, token
        if batch.path is not None:
            path = batch.path
            for name, value in names.items():
                path = path.replace("{" + name + "}", value)
            return path
        if batch.endpoint == "lobby":
            return "/ws/lobby"
        if batch.endpoint == "watch":
            return f"/ws/watch/{self.watch.id}"
        game = batch.endpoint.removeprefix("play-")
        return f"/ws/play/{names[batch.endpoint]}?token={names['token-' + game]}"


def start_targets(server: arena_server.ArenaServer, seed: int) -> Targets:
    """The watched RTS match, an RTS and a soccer match with human seats, and a finished one
    whose token is stale; returns once they all run (or, for the stale one, have ended)."""
    ticks = 1_000_000
    watch = server.start_match("rts", "10v10", ("random", "random"), RATE, seed=seed, overrides={"max_ticks": ticks})
    rts, _, rts_token = server.start_human_match("rts", "10v10", "random", ticks_per_second=RATE, seed=seed,
                                                 overrides={"max_ticks": ticks})
    soccer, _, soccer_token = server.start_human_match("soccer", "4v4", "random", ticks_per_second=RATE, seed=seed,
                                                       overrides={"max_ticks": ticks})
    stale, _, stale_token = server.start_human_match("soccer", "4v4", "random", ticks_per_second=50, seed=seed,
                                                     overrides={"max_ticks": 3})
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (all(m.tick >= 2 for m in (watch, rts, soccer)) and stale.done.is_set()):
        time.sleep(0.05)
    if not stale.done.is_set():
        raise RuntimeError("the fuzz's matches did not start within 60 s")
    return Targets(watch, {"rts": (rts, rts_token), "soccer": (soccer, soccer_token)}, (stale, stale_token))


async def spectate(port: int, match_id: str, stop: asyncio.Event, gaps: list[float], faults: dict[str, list[int]]) -> None:
    """A well-behaved spectator: records the gaps between the frames it receives, and the teams'
    fault counts from the match's stats messages."""
    from websockets.asyncio.client import connect

    async with connect(f"ws://127.0.0.1:{port}/ws/watch/{match_id}", compression=None, max_size=None) as ws:
        last = None
        while not stop.is_set():
            try:
                text = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            if text.startswith('{"type":"frame"'):
                now = time.monotonic()
                if last is not None:
                    gaps.append(now - last)
                last = now
            elif text.startswith('{"type":"stats"'):
                faults[match_id] = [team["faults"] for team in json.loads(text)["teams"]]


async def run_corpus(port: int, batches: Iterator[Batch], targets: Targets, seed: int,
                     concurrency: int) -> list[Outcome]:
    rng = random.Random(seed + 1)  # masks and handshake keys
    outcomes: list[Outcome] = []

    async def worker() -> None:
        for batch in batches:  # a generator shared by the workers: each takes the next batch
            outcome = await run_batch(port, batch, targets.path(batch), rng)
            outcome.problem = judge(outcome)
            outcomes.append(outcome)

    await asyncio.gather(*(worker() for _ in range(concurrency)))
    return outcomes


def fuzz(server: arena_server.ArenaServer, frames: int, seed: int, concurrency: int = 8,
         marker: str = "/nonexistent/arena-fuzz-marker") -> dict[str, Any]:
    """Run the corpus against a running server; returns the figures and every mismatch."""
    targets = start_targets(server, seed)
    matches = [targets.watch] + [live for live, _ in targets.seats.values()]
    before = {m.id: len(m.lateness_ms) for m in matches}
    corpus = Corpus(seed, marker)
    generated: list[Batch] = []

    def recorded(source: Iterator[Batch]) -> Iterator[Batch]:
        for batch in source:
            generated.append(batch)
            yield batch

    gaps: list[float] = []
    faults_by_match: dict[str, list[int]] = {}

    async def main() -> tuple[list[Outcome], float]:
        stop = asyncio.Event()
        spectators = [asyncio.create_task(spectate(server.port, m.id, stop, gaps if m is targets.watch else [],
                                                   faults_by_match)) for m in matches]
        await asyncio.sleep(0.5)
        started = time.monotonic()
        outcomes = await run_corpus(server.port, recorded(corpus.batches(frames)), targets, seed, concurrency)
        elapsed = time.monotonic() - started
        await asyncio.sleep(1.5)  # the matches report their lateness and stats once a second
        stop.set()
        await asyncio.gather(*spectators)
        return outcomes, elapsed

    with ServerFaults(server) as faults, SchedulingCanary() as canary:
        outcomes, elapsed = asyncio.run(main())
        for live, _ in targets.seats.values():
            live.process.send({"type": "pause", "paused": False})
    # Every connection the fuzz opened is gone from the server soon after (no leaked slots).
    deadline = time.monotonic() + arena_server.CLOSING_TIMEOUT_S + 2
    while server._connections and time.monotonic() < deadline:
        time.sleep(0.05)
    lateness = {m.id: list(m.lateness_ms)[before[m.id]:] for m in matches}
    watched = lateness[targets.watch.id]
    all_samples = sorted(x for samples in lateness.values() for x in samples)
    sent = sum(b.frames for b in generated)
    closes = Counter("client's code echoed" if o.batch.probes and o.batch.probes[-1].kind == "client_close"
                     else f"HTTP {o.http_status}" if o.http_status else str(o.close) for o in outcomes)
    kinds = Counter(p.kind for b in generated for p in b.probes)
    return {
        "seed": seed,
        "frames": sent,
        "connections": len(outcomes),
        "seconds": round(elapsed, 2),
        "frames_per_s": round(sent / elapsed),
        "by_endpoint": dict(Counter(b.endpoint for b in generated)),
        "kinds": dict(sorted(kinds.items())),
        "closes": dict(sorted(closes.items())),
        "error_replies": sum(o.errors for o in outcomes),
        "mismatches": [f"batch {o.batch.index} ({o.batch.endpoint}, {[p.kind for p in o.batch.probes][-4:]}): "
                       f"{o.problem}" for o in outcomes if o.problem],
        "server_faults": faults.records,
        "period_ms": 1000 / RATE,
        "lateness_samples": len(all_samples),
        "watched_lateness_ms_max": round(max(watched, default=0.0), 1),
        "lateness_ms_max": round(all_samples[-1] if all_samples else 0.0, 1),
        "lateness_ms_p99": round(all_samples[int(len(all_samples) * 0.99)] if all_samples else 0.0, 1),
        "canary_oversleep_ms_max": canary.worst_ms,
        "spectator_frame_gap_ms_max": round(1000 * max(gaps, default=0.0), 1),
        "spectator_frames": len(gaps) + 1,
        "connections_left": sum(server._connections.values()),
        "team_faults": faults_by_match,
        "matches_ended": {m.id: {k: m.result.get(k) for k in ("end_reason", "forfeit", "faults") if k in m.result} for m in matches if m.result is not None},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=200_000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--concurrency", type=int, default=8)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        server = arena_server.start_in_thread(arena_server.ServerOptions(port=0, replay_dir=Path(folder) / "replays"))
        try:
            report = fuzz(server, args.frames, args.seed, args.concurrency, marker=str(Path(folder) / "marker"))
            report["marker_created"] = (Path(folder) / "marker").exists()
        finally:
            server.stop()
            server.thread.join(15)
    if args.json:
        print(json.dumps(report))
        return 0
    for key, value in report.items():
        if key in ("mismatches", "server_faults"):
            print(f"{key}: {len(value)}")
            for line in value[:20]:
                print(f"  {line}")
        else:
            print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
