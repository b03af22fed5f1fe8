"""The parameters of the grid soccer (`soccer_v1`).  Scenarios override them; nothing hard-codes them."""

from __future__ import annotations

from dataclasses import dataclass

from arena.games.base import ConfigError
from arena.games.config import freeze_fields, param

MAX_PLAYERS = 26
"""Players per team are drawn as letters A..Z (team 0) and a..z (team 1)."""


@dataclass(frozen=True)
class SoccerConfig:
    """Every rule parameter of the grid soccer.  The defaults are the 4 v 4 scenario."""

    width: int = param(12, "field width in cells (x grows east); team 0 attacks the east goal", min=2, max=256)
    height: int = param(8, "field height in cells (y grows south)", min=1, max=256)
    players: int = param(4, "players per team", min=1, max=MAX_PLAYERS)
    goal_width: int = param(4, "rows of each goal mouth, centred on the west and east edges", min=1, max=256)
    shoot_range: int = param(
        4, "a shot from d <= shoot_range columns off the goal line scores with p = 1 - (d-1)/shoot_range",
        min=1, max=256,
    )
    tackle_p: float = param(0.5, "probability that a tackle on the carrier wins the ball", min=0.0, max=1.0)
    max_ticks: int = param(400, "the game ends after this many ticks", min=1, max=1_000_000)
    end_on_goal: bool = param(False, "end the game at the first goal (training scenarios)")
    kickoff_jitter: int = param(
        1, "at a kick-off each player stands up to this many cells (per axis) off its formation cell, "
        "drawn from the seed, inside its own half", min=0, max=256,
    )
    formation: tuple[tuple[int, int], ...] = param(
        (), "team 0's kick-off cells [x, y], one per player in id order (team 1 is mirrored, x -> width-1-x); "
        "empty: the automatic formation (a keeper and up to three lines)",
    )

    def __post_init__(self) -> None:
        freeze_fields(self)

    @property
    def half_width(self) -> int:
        """Columns of each team's own half: x < half_width for team 0, x >= width - half_width for team 1."""
        return self.width // 2

    @property
    def goal_rows(self) -> tuple[int, int]:
        """The first and last row of the goal mouths."""
        first = (self.height - self.goal_width) // 2
        return first, first + self.goal_width - 1

    def validate(self) -> None:
        """Checks across fields: the goal fits the edge, the teams fit their halves, the formation is sound."""
        if self.goal_width > self.height:
            raise ConfigError("goal_width", f"a goal of {self.goal_width} rows does not fit a field {self.height} rows high")
        cells = self.half_width * self.height
        if self.players > cells:
            raise ConfigError(
                "players", f"{self.players} players do not fit in the {cells} cells of a half of the {self.width} x {self.height} field"
            )
        if self.formation:
            if len(self.formation) != self.players:
                raise ConfigError("formation", f"expected {self.players} cells (one per player), got {len(self.formation)}")
            seen: set[tuple[int, int]] = set()
            for i, (x, y) in enumerate(self.formation):
                if not (0 <= x < self.half_width and 0 <= y < self.height):
                    raise ConfigError(
                        f"formation[{i}]", f"cell {[x, y]} is outside team 0's half (x in 0..{self.half_width - 1}, y in 0..{self.height - 1})"
                    )
                if (x, y) in seen:
                    raise ConfigError(f"formation[{i}]", f"cell {[x, y]} is used twice")
                seen.add((x, y))


def auto_formation(config: SoccerConfig) -> list[tuple[int, int]]:
    """Team 0's automatic kick-off cells: a keeper on its goal line, then up to three lines.

    Deterministic in (width, height, players).  A cell that a line cannot hold (a small field)
    falls back to the nearest free cell of the half (squared distance, then x, then y).
    """
    half, height, n = config.half_width, config.height, config.players
    wanted: list[tuple[int, int]] = [(0, (height - 1) // 2)]
    outfield = n - 1
    lines = 0 if outfield == 0 else 1 if outfield == 1 else 2 if outfield <= 5 else 3
    front = max(0, half - 2)
    back = min(2, front)
    for k in range(lines):
        size = outfield // lines + (1 if k < outfield % lines else 0)
        x = front if lines == 1 else back + (front - back) * k // (lines - 1)
        wanted += [(x, _line_row(j, size, height)) for j in range(size)]
    cells: list[tuple[int, int]] = []
    taken: set[tuple[int, int]] = set()
    free = [(x, y) for x in range(half) for y in range(height)]
    for wx, wy in wanted[:n]:
        if (wx, wy) in taken or not (0 <= wx < half and 0 <= wy < height):
            wx, wy = min(
                (c for c in free if c not in taken), key=lambda c: ((c[0] - wx) ** 2 + (c[1] - wy) ** 2, c[0], c[1])
            )
        cells.append((wx, wy))
        taken.add((wx, wy))
    return cells


def _line_row(j: int, size: int, height: int) -> int:
    """The row of the j-th of `size` players spread evenly over `height` rows, rounded toward the centre."""
    num, den = (2 * j + 1) * height - size, 2 * size  # the row is num / den
    low = num // den
    if num % den and 2 * num < (height - 1) * den:
        return low + 1
    return low
