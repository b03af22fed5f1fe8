"""Training runs whose worker process dies, for the experiment runner tests (pool and Ray)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ai.learners.experiment import TrainJob


@dataclass(frozen=True)
class CrashOnceJob(TrainJob):
    """A training run whose first worker dies (a segfault, the OOM killer) before it trains."""

    marker: str = ""

    def execute(self) -> dict[str, Any]:
        if not os.path.exists(self.marker):
            Path(self.marker).write_text("crashed once")
            os._exit(13)
        return super().execute()


@dataclass(frozen=True)
class AlwaysCrashJob(TrainJob):
    """A training run whose every worker dies."""

    def execute(self) -> dict[str, Any]:
        os._exit(13)
