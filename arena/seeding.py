"""Seeds derived from one root seed, so that a match (or tournament) is a function of its seed."""

from __future__ import annotations

import numpy as np


def derive_seed(seed: int, *path: int) -> int:
    """A 63-bit seed for the stream named by `path` under `seed` (e.g. team 1 of a match)."""
    words = np.random.SeedSequence([int(seed) & (2**64 - 1), *[int(p) for p in path]]).generate_state(2, np.uint32)
    return int((int(words[0]) << 31) ^ int(words[1])) & (2**63 - 1)
