"""Decision time of the learners, and their training throughput.

Decision time: CGRL (constraints active) answering greedy `act` calls on the states of real
matches against `aggressive` (RTS 10 v 10: squads that fight; soccer 4 v 4), median and p99 in ms.
Training throughput: ticks per second of `arena train`'s inner loop (learning on, exploration
on) for the same settings.  The distributed learners (`distcgrl`, `distrel`, untrained: every
constraint switched on, ties going to "on") answer the same RTS 10 v 10 matches: their decision
times, the messages their agents exchange per tick, and their training throughput.  `--json` prints one JSON object.

Everything runs on the main thread, which asks for real-time scheduling as live matches' loops do
(`arena.match.realtime`; `realtime` in the output says whether it was granted), so that the
figures measure the learners rather than the machine's other jobs: at load average 7 on this
2-core machine the RTS p99 was 21.5 ms as a normal process and 2.1 ms under SCHED_FIFO.
`--no-realtime` measures as a normal process.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ai.learners.distributed import DistributedLearner, make_learner  # noqa: E402
from ai.learners.linear import LinearLearner  # noqa: E402
from ai.learners.train import TrainSetup, _match  # noqa: E402
from arena.match import Match, MatchSetup, TimeBudget  # noqa: E402
from arena.match.realtime import request_realtime  # noqa: E402

CASES = {"rts_10v10": ("rts", "10v10"), "soccer_4v4": ("soccer", "4v4")}


class Timed(LinearLearner):
    """CGRL whose `act` calls are timed, with every constraint switched on."""

    def __init__(self) -> None:
        super().__init__("cgrl", seed=0)
        self.times: list[float] = []

    def _choose_switches(self, decision):
        return {c.cc: True for c in decision.constraints}, {c.cc: 0.0 for c in decision.constraints}

    def act(self, observation):
        start = time.perf_counter()
        joint = super().act(observation)
        self.times.append(time.perf_counter() - start)
        return joint


class TimedDistributed(DistributedLearner):
    """A distributed learner whose `act` calls are timed."""

    def __init__(self, kind: str) -> None:
        super().__init__(kind, seed=0)
        self.times: list[float] = []

    def act(self, observation):
        start = time.perf_counter()
        joint = super().act(observation)
        self.times.append(time.perf_counter() - start)
        return joint


def decision_times(game: str, scenario: str, matches: int, learner: LinearLearner | None = None) -> list[float]:
    learner = learner or Timed()
    for seed in range(matches):
        setup = MatchSetup(game=game, teams=("cgrl", "aggressive"), scenario=scenario, seed=seed,
                           budget=TimeBudget(enforce=False))
        from ai.registry import make_team

        Match(setup, teams=[learner, make_team("aggressive", game)]).run()
    return learner.times[5:]


def train_ticks_per_second(game: str, scenario: str, seconds: float, kind: str = "cgrl") -> tuple[float, float]:
    """Training ticks per second, and the messages between agents per training tick."""
    setup = TrainSetup(game, scenario, kind, "aggressive", episodes=10**6, seed=1, out=Path("/nonexistent"))
    learner = make_learner(kind, seed=1)
    ticks, start, episode = 0, time.perf_counter(), 0
    while time.perf_counter() - start < seconds:
        learner.training, learner.episode = True, episode
        ticks += _match(setup, learner, episode)["ticks"]
        episode += 1
    return ticks / (time.perf_counter() - start), learner.messages / max(1, ticks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--matches", type=int, default=3, help="matches whose decisions are timed (default 3)")
    parser.add_argument("--seconds", type=float, default=20.0, help="training time per case (default 20)")
    parser.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=True,
                        help="ask for real-time scheduling (default on)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    figures: dict = {"realtime": args.realtime and request_realtime()}
    for key, (game, scenario) in CASES.items():
        times = np.array(decision_times(game, scenario, args.matches)) * 1000
        figures[f"{key}_median_ms"] = round(float(statistics.median(times)), 3)
        figures[f"{key}_p99_ms"] = round(float(np.percentile(times, 99)), 3)
        figures[f"{key}_decisions"] = int(len(times))
        figures[f"{key}_train_ticks_per_s"] = round(train_ticks_per_second(game, scenario, args.seconds)[0], 1)
    for kind in ("distcgrl", "distrel"):
        learner = TimedDistributed(kind)
        times = np.array(decision_times("rts", "10v10", args.matches, learner)) * 1000
        figures[f"rts_10v10_{kind}_median_ms"] = round(float(statistics.median(times)), 3)
        figures[f"rts_10v10_{kind}_p99_ms"] = round(float(np.percentile(times, 99)), 3)
        figures[f"rts_10v10_{kind}_decisions"] = int(len(times))
        figures[f"rts_10v10_{kind}_messages_per_tick"] = round(learner.network.total / max(1, learner.decisions), 1)
        ticks_per_s, messages = train_ticks_per_second("rts", "10v10", args.seconds, kind)
        figures[f"rts_10v10_{kind}_train_ticks_per_s"] = round(ticks_per_s, 1)
        figures[f"rts_10v10_{kind}_train_messages_per_tick"] = round(messages, 1)
    figures["targets"] = {"rts_10v10_median_ms": 2.0, "rts_10v10_p99_ms": 10.0}
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key:30s} {value}")


if __name__ == "__main__":
    main()
