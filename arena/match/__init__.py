"""Playing matches: the match loop, team time budgets, and the sink interface."""

from arena.match.loop import FRAME_FORMAT, Match, MatchSetup, Sink, TickRecord, play_match
from arena.match.runner import TimeBudget

__all__ = ["FRAME_FORMAT", "Match", "MatchSetup", "Sink", "TickRecord", "TimeBudget", "play_match"]
