"""Playing matches: the match loop, team time budgets, and the sink interface."""

from arena.match.loop import FRAME_FORMAT, LoopHealth, Match, MatchSetup, Sink, TakesCommands, TickRecord
from arena.match.runner import TimeBudget

__all__ = ["FRAME_FORMAT", "LoopHealth", "Match", "MatchSetup", "Sink", "TakesCommands", "TickRecord", "TimeBudget"]
