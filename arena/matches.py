"""Matches named by spec strings: the teams resolved here, one layer above the match loop.

`arena.match.Match` plays the `Team` objects it is given; the command line, the server, tests
and benchmarks that name their teams by spec strings (``"scripted"``, ``"process(cmd=...)"``)
build their matches here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ai.lineup import make_teams
from arena.match import Match, MatchSetup, Sink


def new_match(setup: MatchSetup, sinks: Sequence[Sink] = ()) -> Match:
    """A match of the teams `setup.teams` names (closed again if the match cannot be built)."""
    teams = make_teams(setup.game, setup.teams)
    try:
        return Match(setup, sinks, teams)
    except BaseException:
        for team in teams:
            team.close()
        raise


def play_match(game: str, teams: Sequence[str], *, scenario: str | None = None, seed: int = 0,
               sinks: Sequence[Sink] = (), **options: Any) -> dict[str, Any]:
    """Play one match of two teams named by spec strings and return its result: the short form of
    `new_match(MatchSetup(...)).run()`."""
    setup = MatchSetup(game=game, teams=(teams[0], teams[1]), scenario=scenario, seed=seed, **options)
    return new_match(setup, sinks).run()
