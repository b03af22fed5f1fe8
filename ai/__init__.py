"""Teams: the Team interface, the registry of spec strings, and every controller."""

from ai.registry import list_teams, make_team, register_team
from ai.spec import SpecError, TeamSpec, parse_spec
from ai.team import Actions, MatchInfo, Team

__all__ = ["Actions", "MatchInfo", "SpecError", "Team", "TeamSpec", "list_teams", "make_team", "parse_spec", "register_team"]
