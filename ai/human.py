"""`human`: a team played by a person, through commands pushed by a browser or a pygame window.

Commands follow each genre's conventions (documented in docs/live-protocol.md, "Playing"); the
game's kit names its style (`GameKit.controls`) and checks each command:

- orders (the RTS): orders to selected marines: ``move`` to a cell (the team turns it into one step per tick,
  around whoever stands in the way), ``attack`` a unit (walk into range, then fire at it), ``hold``
  (stand and fire at will) and ``stop`` (forget the order).  Marines without an order hold.
- avatar (soccer): the person plays one player (the own player nearest the ball, or the one chosen with
  ``switch``): a held ``direction``, and one-shot ``shoot`` and ``pass`` kicks.  The other players
  are run by the `assist` team.

`act` never waits: it drains the queue, applies the newest commands and answers at once.  When
the person is gone (``presence`` false) for longer than `reconnect_s`, the `assist` team takes
the whole team over; coming back within that time gives control back.
"""

from __future__ import annotations

import queue
import time
from typing import Any

import numpy as np

from ai.registry import make_team, register_team
from ai.team import MatchInfo, Team
from arena.games import get_kit

DIRECTIONS = {"N": 1, "E": 2, "S": 3, "W": 4}
"""An avatar's held direction -> its move action (soccer's NORTH .. WEST)."""


def validate_command(game: str, command: Any) -> str | None:
    """Why a player's command is malformed, or None when it is well formed (the game's kit
    knows its commands; ``presence`` is every game's)."""
    if not isinstance(command, dict) or not isinstance(command.get("type"), str):
        return "a command is an object with a \"type\""
    if command["type"] == "presence":
        return None if isinstance(command.get("connected"), bool) else "presence needs connected: true or false"
    kit = get_kit(game)
    if kit.controls is None:
        return f"no human controls for {game}"
    return kit.validate_command(command)


@register_team("human", games=("rts", "soccer"))
class HumanTeam(Team):
    """A person's team: commands from a browser or a pygame window, the rest by an assist team."""

    def __init__(self, name: str = "human", assist: str = "scripted", reconnect_s: float = 30.0):
        self.name = name
        self.assist_spec = assist
        self.reconnect_s = float(reconnect_s)
        self.commands: queue.SimpleQueue = queue.SimpleQueue()
        self.assist: Team | None = None
        self._gone_since: float | None = None

    def push(self, command: dict[str, Any]) -> None:
        """Queue a command (any thread); malformed ones are dropped when applied."""
        self.commands.put(command)

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.game = info.game
        self.controls = get_kit(info.game).controls
        self.own = set(info.units)
        self.assist = make_team(self.assist_spec, info.game)
        self.assist.reset(info, seed)
        self.orders: dict[int, dict[str, Any]] = {}
        self.direction: int | None = None
        self.kick: dict[str, Any] | None = None
        self.controlled: int | None = None

    @property
    def in_control(self) -> bool:
        """False once the person has been gone longer than `reconnect_s`."""
        return self._gone_since is None or time.monotonic() - self._gone_since <= self.reconnect_s

    def _drain(self) -> None:
        while True:
            try:
                command = self.commands.get_nowait()
            except queue.Empty:
                return
            if validate_command(self.game, command) is not None:
                continue
            kind = command["type"]
            if kind == "presence":
                self._gone_since = None if command["connected"] else (self._gone_since or time.monotonic())
            elif kind == "order":
                for unit in command["units"]:
                    if unit in self.own:
                        if command["order"] == "stop":
                            self.orders.pop(unit, None)
                        else:
                            self.orders[unit] = command
            elif kind == "input":
                self.direction = DIRECTIONS.get(command.get("direction"))  # absent or null: stand still
            elif kind == "kick":
                self.kick = command
            elif kind == "switch":
                unit = command.get("unit")  # absent or null: the own player nearest the ball
                self.controlled = unit if unit in self.own else None

    def act(self, observation: dict[str, Any]) -> np.ndarray:
        self._drain()
        if self.controls == "orders" and self.in_control:
            return self._orders(observation)
        assisted = np.asarray(self.assist.act(observation), dtype=np.int64)
        if not self.in_control:
            return assisted
        return self._avatar(observation, assisted)

    def _orders(self, obs: dict[str, Any]) -> np.ndarray:
        from ai.rts.tactics import TARGETED_HOLD, View, step_toward

        view = View.of(obs)
        actions = np.zeros(len(view.units), dtype=np.int64)
        if not len(view.me):
            return actions
        grid = view.occupied()
        position = {int(u): k for k, u in enumerate(view.units)}
        living = {int(u): k for k, u in enumerate(view.me)}
        targets_x, targets_y, movers = [], [], []
        for unit, order in list(self.orders.items()):
            if unit not in living:
                self.orders.pop(unit)
                continue
            k = living[unit]
            if order["order"] == "move":
                if (int(view.mx[k]), int(view.my[k])) == (order["x"], order["y"]):
                    self.orders.pop(unit)
                    continue
                movers.append(k)
                targets_x.append(order["x"])
                targets_y.append(order["y"])
            elif order["order"] == "attack":
                target = order["target"]
                alive = 0 <= target < len(obs["alive"]) and obs["alive"][target] and obs["unit_team"][target] != obs["team"]
                if not alive:
                    self.orders.pop(unit)
                    continue
                dx, dy = obs["x"][target] - view.mx[k], obs["y"][target] - view.my[k]
                if dx * dx + dy * dy <= obs["range2"][unit]:
                    actions[position[unit]] = TARGETED_HOLD + target
                else:
                    movers.append(k)
                    targets_x.append(int(obs["x"][target]))
                    targets_y.append(int(obs["y"][target]))
        if movers:
            chosen = np.array(movers)
            tx = np.zeros(len(view.me))
            ty = np.zeros(len(view.me))
            tx[chosen], ty[chosen] = targets_x, targets_y
            steps = step_toward(view, tx, ty, grid)
            for k in movers:
                actions[position[int(view.me[k])]] = steps[k]
        return actions

    def _avatar(self, obs: dict[str, Any], assisted: np.ndarray) -> np.ndarray:
        units = [int(u) for u in obs["units"]]
        holder = int(obs["ball_holder"])
        if self.controlled in units:
            me = self.controlled
        else:
            hx, hy = obs["x"][holder], obs["y"][holder]
            me = min(units, key=lambda u: (abs(obs["x"][u] - hx) + abs(obs["y"][u] - hy), u))
        k = units.index(me)
        action = self.direction or 0
        kick, self.kick = self.kick, None  # a kick counts on the tick it arrives, if we hold the ball
        if kick is not None and me == holder:
            if kick["action"] == "shoot":
                action = 5
            elif kick["to"] in units and kick["to"] != me:
                mates = [u for u in units if u != me]
                action = 6 + mates.index(kick["to"])
        actions = assisted.copy()
        actions[k] = action if obs["mask"][k, action] else 0
        return actions

    def end(self, result: dict[str, Any]) -> None:
        if self.assist is not None:
            self.assist.end(result)

    def close(self) -> None:
        if self.assist is not None:
            self.assist.close()
