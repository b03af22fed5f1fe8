"""Ratings with uncertainty: OpenSkill's Plackett-Luce model (the `openskill` package).

Ratings are recomputed from the results every time, in schedule order (the record's ``index``),
never updated in place as matches finish: standings are then a pure function of the set of
results, identical whether the matches ran on one core, on a pool in any order, or were
interrupted and resumed.

The side handicap.  In an asymmetric scenario (rts 10v13) side 1 is stronger whoever plays it,
and even a symmetric one may favour a side (the kick-off).  With ``side_handicap`` (the
default) each side is modelled as a pseudo-player that plays every match on its team, so a match
is "team A + side 0" against "team B + side 1": Plackett-Luce adds the members' means, so the
side's rating is an additive handicap learnt from all matches, and a team's own rating is what
is left once the side is accounted for.  Because every pairing plays each seed from both sides,
the side ratings absorb the imbalance and the team ratings compare across the sides; the side
ratings are reported next to the standings (their difference is the scenario's handicap).  We
chose this over rating each team twice (once per side) because it gives one rating per team for
one leaderboard, and uses every match to estimate the handicap instead of halving the data per
rating.  Without the handicap, teams are rated alone.

Scale: OpenSkill's defaults, mu 25 and sigma 25/3 for a new team; `rating` is mu, `uncertainty`
is sigma, and `conservative` = mu - 3 sigma (OpenSkill's "ordinal") orders the leaderboard.
Failed matches without a result are left out; a match whose worker died while one team's code
was running counts as that team's loss (see `runners.failed_record`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

LIBRARY = "openskill"
MODEL = "PlackettLuce"


@dataclass(frozen=True)
class Rating:
    mu: float
    sigma: float

    @property
    def conservative(self) -> float:
        return self.mu - 3 * self.sigma


def _model() -> Any:
    from openskill.models import PlackettLuce

    return PlackettLuce()


def in_schedule_order(records: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return sorted(records, key=lambda r: (int(r.get("index", 0)), str(r["id"])))


def rate(names: Sequence[str], records: Iterable[Mapping[str, Any]], side_handicap: bool = True
         ) -> tuple[dict[str, Rating], list[Rating] | None]:
    """Team ratings (and the two side ratings, with `side_handicap`) after `records`."""
    model = _model()
    players = {name: model.rating(name=name) for name in names}
    sides = [model.rating(name="side 0"), model.rating(name="side 1")] if side_handicap else None
    for record in in_schedule_order(records):
        if record.get("failed") and record.get("winner") is None:
            continue  # no result (a crash that no team was to blame for)
        a, b = record["teams"]
        if a not in players or b not in players or a == b:
            continue
        winner = record.get("winner")
        if winner is None:
            ranks = [1, 1]
        elif winner == a:
            ranks = [1, 2]
        elif winner == b:
            ranks = [2, 1]
        else:
            continue
        if sides is not None:
            teams = [[players[a], sides[0]], [players[b], sides[1]]]
            [[players[a], sides[0]], [players[b], sides[1]]] = model.rate(teams, ranks=ranks)
        else:
            [[players[a]], [players[b]]] = model.rate([[players[a]], [players[b]]], ranks=ranks)
    ratings = {name: Rating(float(p.mu), float(p.sigma)) for name, p in players.items()}
    side_ratings = [Rating(float(s.mu), float(s.sigma)) for s in sides] if sides is not None else None
    return ratings, side_ratings
