"""Replays: every match written to one MCAP file, readable, seekable, verifiable, crash-safe.

    writer = ReplayWriter("runs/replays")          # a match sink
    new_match(setup, [writer]).run()               # arena.matches; -> result["replay"], the file
    with replays.open(path) as replay:             # header, result, ticks, frames(), state_at()
        state = replay.state_at(9000)
    replays.verify(path)                           # re-simulate and compare every state hash
    replays.check(path)                            # every CRC of the file (what the server serves)
    replays.salvage("x.mcap.part")                 # a killed writer's partial file -> x.mcap
    replays.salvage_dir("runs/replays")            # every *.mcap.part there (server start)

The file layout is described in `replays.schema`.  Every error about a file (missing, cut off,
damaged, hostile, not a replay) is a `ReplayError`: a truncated or bit-flipped file gives the
frames before the damage or that error, never a hang or a `MemoryError` (see `replays.reader`).
"""

from replays.reader import Replay, ReplayError, check, open
from replays.salvage import salvage, salvage_dir
from replays.schema import READABLE_FORMATS, REPLAY_FORMAT
from replays.verify import VerifyReport, verify
from replays.writer import ReplayWriter

__all__ = ["READABLE_FORMATS", "REPLAY_FORMAT", "Replay", "ReplayError", "ReplayWriter", "VerifyReport", "check",
           "open", "salvage", "salvage_dir", "verify"]
