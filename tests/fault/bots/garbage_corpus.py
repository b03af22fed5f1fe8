"""A reproducible corpus of garbage replies, each labelled with what Arena must make of it.

`item(seed, index)` is a function of its arguments only (its own `random.Random`), so a bot
process and the test that checks it build the same corpus without passing it around.  The first
items are the named cases of the reliability design (`SPECIAL`); the rest are generated.  Every line is
for team 0 of an RTS 10 v 10 match: own units 0-9, the opponent's 10-19.

An item's label is what the reply path must give when the line is read whole (`decode_reply`
then `sanitize_actions`); `Item.through_pipe(cap)` adds the size cap of the pipe.
Standard library only: the bot imports this module too.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass

UNITS = tuple(range(10))
OTHER_UNITS = tuple(range(10, 20))
SIZE = 10_000
"""Items in the full corpus."""
NOT_JSON = "reply is not JSON"
NO_ACTIONS = "reply has no \"actions\""
MALFORMED = "malformed reply"


@dataclass(frozen=True)
class Item:
    line: bytes
    """The reply, without its newline."""
    kind: str
    """"ok" (the reply is played) or "fault" (the team plays its no-op and the reply is a fault)."""
    reason: str = ""
    """For a fault: a fragment of its reason."""
    actions: tuple[int, ...] = ()
    """For "ok": the action played by each of UNITS."""
    invalid: int = 0
    """For "ok": how many entries are refused (invalid_action events of the team)."""
    label: str = ""

    def through_pipe(self, max_reply: int = 64 << 10) -> tuple[str, str]:
        """(kind, reason fragment) when the line comes through a bot's pipe with this size cap."""
        if len(self.line) > max_reply:
            return "fault", f"reply longer than {max_reply >> 10} KiB"
        return self.kind, self.reason


def _ok(label: str, line: str | bytes, actions, invalid: int) -> Item:
    data = line.encode() if isinstance(line, str) else line
    return Item(data, "ok", "", tuple(actions), invalid, label)


def _fault(label: str, line: str | bytes, reason: str) -> Item:
    data = line.encode() if isinstance(line, str) else line
    return Item(data, "fault", reason, (), 0, label)


# -- entries: (JSON text, the action it is read as, or None when refused) ----------------------
def _entry(rng: random.Random) -> tuple[str, int | None]:
    kind = rng.randrange(16)
    if kind < 5:
        value = rng.randint(0, 8)
        return str(value), value
    if kind == 5:
        value = rng.randint(-(2**31) + 1, 2**31 - 1)
        return str(value), value
    if kind == 6:
        value = rng.randint(0, 30)
        return rng.choice([f"{value}.0", f"{value}e0", f"{value * 10}e-1"]), value
    if kind == 7:
        return rng.choice(["1.5", "-0.25", "3.000001", "1e-7"]), None
    if kind == 8:
        return rng.choice(["NaN", "Infinity", "-Infinity", "1e400", "-1e999"]), None
    if kind == 9:
        return json.dumps(str(rng.randint(0, 8))), None
    if kind == 10:
        return rng.choice(["true", "false", "null"]), None
    if kind == 11:
        return rng.choice(["[]", "[1]", "{}", "{\"a\": 1}", "[[0]]"]), None
    if kind == 12:
        digits = rng.randint(21, 5000)
        return rng.choice(["", "-"]) + str(rng.randint(1, 9)) + "".join(rng.choices("0123456789", k=digits - 1)), None
    if kind == 13:
        value = rng.randint(2**31, 10**20 - 1)
        return str(rng.choice([value, -value])), None
    if kind == 14:
        return json.dumps(rng.choice(["", "HOLD", "\u00b2", "\u0663", "\ud800"])), None
    value = rng.choice([2**31 - 1, -(2**31) + 1])
    return str(value), value


def _entry_or_valid(rng: random.Random, bad_share: float) -> tuple[str, int | None]:
    if rng.random() >= bad_share:
        value = rng.randint(0, 8)
        return str(value), value
    return _entry(rng)


def _wrap(rng: random.Random, actions_text: str, bare: bool = True) -> str:
    """The actions as a whole reply: bare (lists only) or in an object, with or without extras."""
    shape = rng.randrange(4) if bare else rng.randrange(1, 4)
    if shape == 0:
        return actions_text
    if shape == 1:
        return f"{{\"actions\": {actions_text}}}"
    if shape == 2:
        return f"{{\"tick\": {rng.randint(-5, 10**6)}, \"actions\": {actions_text}, \"note\": \"hi\"}}"
    return f"  {{\"actions\":{actions_text}}}\r"


def _list_reply(rng: random.Random, bad_share: float) -> Item:
    entries = [_entry_or_valid(rng, bad_share) for _ in UNITS]
    actions = [0 if value is None else value for _, value in entries]
    invalid = sum(value is None for _, value in entries)
    return _ok("list", _wrap(rng, "[" + ",".join(text for text, _ in entries) + "]"), actions, invalid)


_JUNK_KEYS = ["abc", "-1", "\u00b2", "\u0663", "3.0", " 3", "", "9999999999", "1" * 5000, "\ud800", "0x3", "+3"]


def _map_reply(rng: random.Random, bad_share: float) -> Item:
    own = rng.sample(UNITS, rng.randint(0, len(UNITS)))
    room = len(UNITS) - len(own)
    junk = rng.sample(_JUNK_KEYS + [str(u) for u in OTHER_UNITS], rng.randint(0, room))
    actions = [0] * len(UNITS)
    invalid = 0
    pairs = []
    for unit in own:
        text, value = _entry_or_valid(rng, bad_share)
        pairs.append((str(unit), text))
        if value is None:
            invalid += 1
        else:
            actions[UNITS.index(unit)] = value
    for key in junk:
        pairs.append((key, _entry_or_valid(rng, bad_share)[0]))
        invalid += 1
    rng.shuffle(pairs)
    body = "{" + ",".join(f"{json.dumps(key)}: {text}" for key, text in pairs) + "}"
    return _ok("map", _wrap(rng, body, bare=False), actions, invalid)


def _valid_doc(rng: random.Random) -> str:
    return (_list_reply if rng.random() < 0.5 else _map_reply)(rng, 0.3).line.decode()


def _truncated(rng: random.Random) -> Item:
    doc = _valid_doc(rng).strip()
    if not doc.startswith(("[", "{")):
        doc = "[" + doc + "]"
    return _fault("truncated", doc[: rng.randint(1, len(doc) - 1)], NOT_JSON)


def _junk_text(rng: random.Random) -> Item:
    alphabet = "".join(chr(c) for c in range(32, 127))
    text = rng.choice("x#}]:,'/<@") + "".join(rng.choices(alphabet, k=rng.randint(0, 200)))
    return _fault("junk", text, NOT_JSON)


def _bad_utf8(rng: random.Random) -> Item:
    # Each of these bytes is invalid where it stands (no lead byte, or never valid in UTF-8).
    bad = bytes([rng.choice([0xFF, 0xFE, 0xC0, 0x80])]) + bytes(rng.randrange(256) for _ in range(rng.randint(0, 3)))
    bad = bad.replace(b"\n", b"").replace(b"\"", b"").replace(b"\\", b"")
    return _fault("utf8", b"{\"actions\": [0,0,0,0,0,0,0,0,0,0], \"x\": \"" + bad + b"\"}", NOT_JSON)


def _deep(rng: random.Random) -> Item:
    depth = rng.randint(1000, 32_000)
    opener, closer = rng.choice([("[", "]"), ("{\"a\":", "}")])
    inner = opener * depth + "0" + closer * depth
    return _fault("deep", rng.choice([inner, f"{{\"actions\": {inner}}}"]), NOT_JSON)


_WRONG_TYPES = [
    ("null", MALFORMED), ("true", MALFORMED), ("12", MALFORMED), ("\"hello\"", MALFORMED),
    ("1e999", MALFORMED), ("-0.5", MALFORMED), ("{\"actions\": 7}", MALFORMED),
    ("{\"actions\": \"abc\"}", MALFORMED), ("{\"actions\": null}", MALFORMED),
    ("{\"actions\": true}", MALFORMED), ("{\"no\": 1}", NO_ACTIONS), ("{}", NO_ACTIONS),
    ("{\"type\": \"ready\"}", NO_ACTIONS), ("{\"Actions\": [0]}", NO_ACTIONS),
]


def _wrong_type(rng: random.Random) -> Item:
    text, reason = rng.choice(_WRONG_TYPES)
    return _fault("type", text, reason)


def _wrong_length(rng: random.Random) -> Item:
    count = rng.choice([n for n in range(0, 31) if n != len(UNITS)])
    return _fault("length", _wrap(rng, "[" + ",".join("0" for _ in range(count)) + "]"), MALFORMED)


def _too_many_entries(rng: random.Random) -> Item:
    keys = rng.sample([str(u) for u in UNITS + OTHER_UNITS], rng.randint(len(UNITS) + 1, 20))
    return _fault("map_size", _wrap(rng, "{" + ",".join(f"\"{k}\": 0" for k in keys) + "}", bare=False), MALFORMED)


def _oversized(rng: random.Random) -> Item:
    size = rng.randint((64 << 10) + 1, 300_000)
    if rng.random() < 0.5:
        head = "{\"actions\": [0,0,0,0,0,0,0,0,0,0], \"pad\": \""
        return _ok("oversized", head + "p" * (size - len(head) - 2) + "\"}", [0] * len(UNITS), 0)
    return _fault("oversized", "x" * size, NOT_JSON)


_GENERATED = [(_list_reply, 24), (_map_reply, 18), (_truncated, 10), (_junk_text, 8), (_bad_utf8, 5), (_deep, 5),
              (_wrong_type, 10), (_wrong_length, 6), (_too_many_entries, 4), (_oversized, 5), (None, 5)]


def _padded_to(size: int) -> str:
    head = "{\"actions\": [1,2,3,4,5,6,7,8,0,1], \"pad\": \""
    return head + "p" * (size - len(head) - 2) + "\"}"


def _special() -> list[Item]:
    zeros = [0] * len(UNITS)
    five_thousand = "7" + "3" * 4999
    return [
        _ok("plain list", "[0,1,2,3,4,5,6,7,8,0]", [0, 1, 2, 3, 4, 5, 6, 7, 8, 0], 0),
        _ok("plain map", "{\"actions\": {\"3\": 1, \"7\": 5}}", [0, 0, 0, 1, 0, 0, 0, 5, 0, 0], 0),
        _fault("not JSON", "this is not json", NOT_JSON),
        _fault("truncated", "{\"actions\": [0, 1, 2", NOT_JSON),
        _fault("invalid UTF-8", b"{\"actions\": [0,0,0,0,0,0,0,0,0,0], \"x\": \"\xff\xfe\"}", NOT_JSON),
        _fault("wrong type", "\"hello\"", MALFORMED),
        _fault("wrong type", "{\"actions\": 5}", MALFORMED),
        _fault("no actions", "{\"action\": [0,0,0,0,0,0,0,0,0,0]}", NO_ACTIONS),
        _ok("unknown units", "{\"actions\": {\"10\": 1, \"-1\": 1, \"abc\": 1, \"\u00b2\": 1, \"\u0663\": 1, \"2\": 4}}",
            [0, 0, 4, 0, 0, 0, 0, 0, 0, 0], 5),
        _ok("NaN and Infinity", "[NaN, Infinity, -Infinity, 1e400, 0, 0, 0, 0, 0, 3]", [0] * 9 + [3], 4),
        _ok("5,000 digits", f"[{five_thousand}, -{five_thousand}, 0, 0, 0, 0, 0, 0, 0, 1]", [0] * 9 + [1], 2),
        _ok("5,000 digits in a map", f"{{\"actions\": {{\"1\": {five_thousand}, \"{five_thousand}\": 1}}}}", zeros, 2),
        _fault("5,000 digits, whole reply", five_thousand, MALFORMED),
        _fault("nested 100,000 deep", "[" * 100_000 + "]" * 100_000, NOT_JSON),
        _fault("nested 100,000 deep objects", "{\"a\":" * 100_000 + "0" + "}" * 100_000, NOT_JSON),
        _fault("nested 30,000 deep (under 64 KiB)", "[" * 30_000 + "]" * 30_000, NOT_JSON),
        _ok("nested 500 deep entry", "[" + "[" * 500 + "]" * 500 + ",0,0,0,0,0,0,0,0,2]", [0] * 9 + [2], 1),
        _fault("a 50 MB line", b"{\"actions\": \"" + b"x" * 50_000_000 + b"\"}", MALFORMED),
        _ok("exactly 64 KiB", _padded_to(64 << 10), [1, 2, 3, 4, 5, 6, 7, 8, 0, 1], 0),
        _ok("64 KiB + 1", _padded_to((64 << 10) + 1), [1, 2, 3, 4, 5, 6, 7, 8, 0, 1], 0),
        _ok("128 KiB - 1 (a reply that ends inside a second read)", _padded_to((128 << 10) - 1),
            [1, 2, 3, 4, 5, 6, 7, 8, 0, 1], 0),
        _ok("int boundaries", f"[{2**31 - 1}, {-(2**31) + 1}, {2**31}, {-(2**31)}, 0, 0, 0, 0, 0, 0]",
            [2**31 - 1, -(2**31) + 1, 0, 0, 0, 0, 0, 0, 0, 0], 2),
        _ok("integral floats", "[1.0, -0.0, 1e1, 2E0, 0, 0, 0, 0, 0, 0]", [1, 0, 10, 2, 0, 0, 0, 0, 0, 0], 0),
        _ok("bools and null", "[true, false, null, 0, 0, 0, 0, 0, 0, 0]", zeros, 3),
        _ok("duplicate keys", "{\"actions\": {\"4\": 1, \"4\": 2}}", [0, 0, 0, 0, 2, 0, 0, 0, 0, 0], 0),
        _ok("empty map", "{\"actions\": {}}", zeros, 0),
        _ok("byte order mark", b"\xef\xbb\xbf[0,0,0,0,0,0,0,0,0,7]", [0] * 9 + [7], 0),
        _ok("lone surrogate key", "{\"actions\": {\"\\ud800\": 1}}", zeros, 1),
        _fault("NUL byte", b"[0,0,0,0,0\x00,0,0,0,0,0]", NOT_JSON),
        _fault("single quotes", "{'actions': [0,0,0,0,0,0,0,0,0,0]}", NOT_JSON),
        _fault("trailing comma", "[0,0,0,0,0,0,0,0,0,0,]", NOT_JSON),
        _fault("comment", "[0,0,0,0,0,0,0,0,0,0] // done", NOT_JSON),
        _fault("two values", "[0,0,0,0,0,0,0,0,0,0] [1]", NOT_JSON),
        _fault("empty list", "[]", MALFORMED),
        _fault("eleven entries in a map", "{\"actions\": {" + ",".join(f"\"{u}\": 0" for u in range(11)) + "}}", MALFORMED),
        _fault("60,000-digit integer", "1" * 60_000, MALFORMED),
    ]


SPECIAL = _special()


def item(seed: int, index: int) -> Item:
    """Item `index` of the corpus of `seed`."""
    if index < len(SPECIAL):
        return SPECIAL[index]
    rng = random.Random(seed * 1_000_003 + index)
    makers, weights = zip(*_GENERATED)
    maker = rng.choices(makers, weights)[0]
    if maker is None:
        return _list_reply(rng, 1.0)  # every entry drawn from the odd kinds
    return maker(rng) if maker not in (_list_reply, _map_reply) else maker(rng, rng.choice([0.0, 0.2, 0.5]))


def corpus(seed: int, count: int = SIZE, start: int = 0):
    """Items `start` to `start + count - 1` of the corpus of `seed`, one at a time."""
    for index in range(start, start + count):
        yield item(seed, index)
