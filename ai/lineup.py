"""A match's two teams from their spec strings: what the layers above the match loop resolve
before they hand `arena.match.Match` its `Team` objects."""

from __future__ import annotations

from collections.abc import Sequence

from ai.registry import make_team
from ai.team import Team
from arena.games import get_game


def make_teams(game: str, specs: Sequence[str]) -> list[Team]:
    """One team per spec for `game` (a family such as ``"rts"`` or an exact rules id); if a spec
    is bad, the teams already made are closed and its `ArenaError` is raised."""
    family = get_game(game).name
    teams: list[Team] = []
    try:
        for spec in specs:
            teams.append(make_team(spec, family))
    except BaseException:
        for team in teams:
            team.close()
        raise
    return teams
