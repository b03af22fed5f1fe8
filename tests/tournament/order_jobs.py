"""A job that only says when it started, for the runner-order tests (picklable by name)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class StampJob:
    id: str
    out_dir: str
    cost: float | None = None
    watch: bool = False

    def execute(self) -> dict[str, Any]:
        return {"id": self.id, "failed": None, "attempts": 1, "at": time.monotonic()}

    def failure(self, reason: str, attempts: int, blame: int | None = None) -> dict[str, Any]:
        return {"id": self.id, "failed": reason, "attempts": attempts}
