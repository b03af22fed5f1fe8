"""A vector environment for RL over the batched engines: B matches, one team's units as agents.

    from arena.vector import make
    env = make("rts", "10v10", num_envs=1024, opponent="random", seed=0)
    obs, infos = env.reset()
    obs, rewards, terminations, truncations, infos = env.step(actions)   # actions: (B, units)

It follows Gymnasium's `VectorEnv` (spaces, ``reset``/``step``, ``metadata["autoreset_mode"]``
= SAME_STEP) with a leading lane axis and one row per unit of the controlled team:

* observations (B, units, D) float32, every entry in [-1, 1] (positions and offsets divided by
  the map's size, hp by max hp, cooldowns by the reload time, the tick by max_ticks, the goal
  difference clipped to +-5 and divided by 5);
* ``infos["action_mask"]`` (B, units, actions) bool, the engine's legal-action masks (the RTS's
  9 fixed actions);
* rewards (B, units) float32: the game's local rewards (``reward="local"``) or the team reward
  given to every unit (``reward="team"``);
* terminations and truncations (B, units) bool: a match that reaches its tick limit is
  truncated, any other end (elimination, a goal with ``end_on_goal``) terminates.

Mirrored observations (``mirror=True``): the controlled team sees the match as if it played from
team 0's side, so a policy learnt as team 0 plays team 1 unchanged.  Both games put team 0 in the
west and team 1 in the east, mirror images of each other, so for team 1 every x becomes
``width - 1 - x`` (offsets change sign), the other units' rows list its own team first and then
the opponents (team 0's order in the mirrored match), and every action with an east-west part
is swapped with its mirror image (RTS ``E``/``W``, ``NE``/``NW``, ``SE``/``SW``; soccer ``E``/``W``)
in both the mask and the actions it is given: a mirrored policy's ``E`` moves the unit west in
the engine.  `mirror_actions` is that map.  With ``team=0`` the option changes nothing.  Without
it, observations are in the field's own coordinates for either side.  The rules' tie-breaks go
by unit id, so a mirrored match is a mirror image of the match it views in every rule but these.

Dead units (RTS) are agents still: a zero observation, a NOOP-only mask, zero reward, and
terminated only when their match ends.  A lane that ends starts its next match (its next seed) in
the same step; its last observation is in ``infos["final_obs"]`` where ``infos["_final_obs"]``
is true, with the outcome in ``infos["winner"]`` (-1 a draw) and ``infos["reason"]``.

Opponents are built-in teams by spec string.  ``"random"`` (a uniformly random legal action per
unit, drawn for all lanes at once from one generator seeded by the env's seed: the same
distribution as the `random` team, not its draws), ``"noop"`` (every unit's no-op: an RTS hold
still fires) and the RTS ``"aggressive"`` (the same actions as that team, computed over the
batch) act over the whole batch.  Every other spec (soccer ``"aggressive"``, ``"scripted"``,
``"defensive"``, ``"unpredictable"``, a learner, ...) is one team object per lane, called lane by
lane with the single engine's observation, and plays exactly as it does in a match.
`BATCHED_OPPONENTS` lists the former.
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
    from gymnasium.vector import AutoresetMode, VectorEnv
except ImportError as exc:  # pragma: no cover - exercised where gymnasium is missing
    raise ImportError(f"arena.vector needs gymnasium ({exc}); install it with: pip install arena[pettingzoo]") from exc

from arena.games import NOOP, ConfigError, InvalidActionError, get_game, kit_of, list_games
from arena.games.batch import BatchGame, BatchStep
from arena.games.rts.batch import RtsBatch
from arena.games.rts.rules import DX as RTS_DX
from arena.games.rts.rules import DY as RTS_DY
from arena.games.soccer.batch import SoccerBatch
from arena.games.soccer.rules import DX as SOCCER_DX
from arena.games.soccer.rules import DY as SOCCER_DY
from arena.match.actions import MalformedReply, read_only_observation, sanitize_actions
from arena.seeding import derive_seed

BATCHED_OPPONENTS = {"rts": ("random", "noop", "aggressive"), "soccer": ("random", "noop")}
"""Per game, the opponent specs that act over the whole batch at once; any other spec plays lane
by lane.  The batched RTS `aggressive` answers exactly as the `aggressive` team does."""
REWARDS = ("local", "team")
_STEP_X = np.array(RTS_DX, dtype=np.int64)
_STEP_Y = np.array(RTS_DY, dtype=np.int64)


def make(game: str, scenario: str | None = None, num_envs: int = 1, **kwargs: Any) -> "ArenaVectorEnv":
    """An `ArenaVectorEnv` of `num_envs` lanes of one game and scenario."""
    return ArenaVectorEnv(game, scenario, num_envs, **kwargs)


class ArenaVectorEnv(VectorEnv):
    """`num_envs` matches of one scenario stepped as one batch; see the module docstring."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, game: str, scenario: str | None = None, num_envs: int = 1, *, opponent: str = "random",
                 team: int = 0, reward: str = "local", overrides: dict[str, Any] | None = None, seed: int = 0,
                 strict: bool = False, mirror: bool = False):
        # First, so that closing an env whose construction failed (gymnasium's __del__ does) works.
        self._lane_opponents: list[Any] = []
        single = get_game(game)
        batch_type = kit_of(single).batch_engine()
        if batch_type not in FEATURES:
            known = ", ".join(g.name for g in list_games() if kit_of(g).batch_engine() in FEATURES)
            raise ConfigError("game", f"no batched engine for {single.name!r} (known: {known})")
        if team not in (0, 1):
            raise ConfigError("team", f"must be 0 or 1, got {team!r}")
        if reward not in REWARDS:
            raise ConfigError("reward", f"must be one of {', '.join(REWARDS)}, got {reward!r}")
        self.game = single
        self.scenario = scenario or next(iter(single.scenarios()))
        self.config = single.make_config(scenario, overrides)
        self.team = team
        self.reward_mode = reward
        self.seed = int(seed)
        self.batch: BatchGame[Any, Any] = batch_type(self.config, num_envs, seed=self.seed, strict=strict)
        self.num_envs = self.batch.batch_size
        self.units = np.flatnonzero(self.batch.unit_team == team)
        self.opponent_units = np.flatnonzero(self.batch.unit_team != team)
        self.mirrored = bool(mirror) and team == 1
        """True when the controlled team's observations and actions are mirrored to team 0's side."""
        self.view_order = np.concatenate([self.units, self.opponent_units]) if self.mirrored else np.arange(
            self.batch.num_units)
        """The unit ids in the order the observation rows list every unit."""
        self._features = FEATURES[batch_type](self)
        self.mirror_actions = (self._features.mirror_actions(self.batch.num_actions) if self.mirrored
                               else np.arange(self.batch.num_actions))
        """Action ``a`` of the controlled team's policy is the engine's ``mirror_actions[a]``
        (the identity unless mirrored; a mirror map is its own inverse)."""
        self.observation_size = self._features.size
        """D: the length of one unit's observation row."""
        self.single_observation_space = spaces.Box(-1.0, 1.0, (len(self.units), self._features.size), np.float32)
        self.single_action_space = spaces.MultiDiscrete(np.full(len(self.units), self.batch.num_actions))
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.opponent_spec = opponent
        self._opponent_rng = np.random.default_rng(derive_seed(self.seed, 2))
        if opponent not in BATCHED_OPPONENTS[single.name]:
            from ai.registry import make_team

            self._lane_opponents = [make_team(opponent, single.name) for _ in range(self.num_envs)]
        self._started = False

    # -- gymnasium ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every lane anew: lane b plays seed ``seed + b`` (default: the env's seed) and
        then ``seed + b + B``, ... as it auto-resets."""
        if seed is not None:
            self.seed = int(seed)
            self._opponent_rng = np.random.default_rng(derive_seed(self.seed, 2))
        self.batch.reset(self.seed)
        for lane in range(self.num_envs):
            self._reset_opponent(lane)
        self._started = True
        return self._features.observe(), self._infos()

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every lane with `actions` (B, units) for the controlled team's units."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        b, n = self.num_envs, self.batch.num_units
        own = np.asarray(actions)
        if own.shape != (b, len(self.units)):
            raise InvalidActionError(f"actions must have shape {(b, len(self.units))} (lanes, units), got {own.shape}")
        if own.dtype.kind not in "iubf":
            raise InvalidActionError(f"actions must be integers, got dtype {own.dtype}")
        joint = np.zeros((b, n), dtype=own.dtype if own.dtype.kind == "f" else np.int64)
        joint[:, self.units] = self._to_engine(own) if self.mirrored else own
        joint[:, self.opponent_units] = self._opponent_actions()
        alive_before = self._features.alive()
        result = self.batch.step(joint)
        if self.reward_mode == "local":
            rewards = result.local_rewards[:, self.units]
        else:
            rewards = np.repeat(result.rewards[:, self.team, None], len(self.units), axis=1)
        rewards = np.where(alive_before, rewards, 0.0).astype(np.float32)
        ended = result.ended
        truncated = ended & (result.reason == self.batch.REASONS.index("max_ticks"))
        terminations = np.repeat((ended & ~truncated)[:, None], len(self.units), axis=1)
        truncations = np.repeat(truncated[:, None], len(self.units), axis=1)
        self._tell_opponents(result)
        obs = self._features.observe()
        infos = self._infos(result)
        if ended.any():
            lanes = np.flatnonzero(ended)
            final = np.zeros_like(obs)
            final[lanes] = obs[lanes]
            infos["final_obs"], infos["_final_obs"] = final, ended.copy()
            self.batch.restart(lanes)
            for lane in lanes.tolist():
                self._reset_opponent(lane)
            obs[lanes] = self._features.observe(lanes)
            infos["action_mask"][lanes] = self._own_masks()[lanes]
            infos["seed"] = self.batch.seeds.copy()
        return obs, rewards, terminations, truncations, infos

    def observations(self) -> np.ndarray:
        """The observations (B, units, D) of the lanes as they stand now."""
        observations: np.ndarray = self._features.observe()
        return observations

    def close_extras(self, **kwargs: Any) -> None:
        for team in self._lane_opponents:
            team.close()

    def _own_masks(self) -> np.ndarray:
        """The controlled units' legal-action masks (B, units, actions), mirrored if the env is."""
        masks = self.batch.legal_actions()[:, self.units]
        return masks[:, :, self.mirror_actions] if self.mirrored else masks

    def _to_engine(self, own: np.ndarray) -> np.ndarray:
        """A mirrored policy's actions as the engine's; values that are no action (out of range,
        NaN, fractional) pass unchanged, for the engine to flag as it does any bad action."""
        as_index = np.nan_to_num(own, nan=-1.0, posinf=-1.0, neginf=-1.0).astype(np.int64) if own.dtype.kind == "f" else own.astype(np.int64)
        known = (as_index >= 0) & (as_index < len(self.mirror_actions)) & (as_index == own)
        return np.where(known, self.mirror_actions[np.where(known, as_index, 0)], own)

    def _infos(self, result: BatchStep | None = None) -> dict[str, Any]:
        infos: dict[str, Any] = {
            "action_mask": self._own_masks(),
            "seed": self.batch.seeds.copy(),
            "tick": self.batch.tick.copy(),
        }
        if result is not None:
            infos["invalid"] = result.invalid[:, self.units]
            infos["winner"] = result.winner
            infos["reason"] = result.reason
        return infos

    # -- opponents -------------------------------------------------------------------------------
    def _opponent_actions(self) -> np.ndarray:
        b, units = self.num_envs, self.opponent_units
        if self.opponent_spec == "noop":
            return np.full((b, len(units)), NOOP, dtype=np.int64)
        if self.opponent_spec == "aggressive" and isinstance(self.batch, RtsBatch):
            return rts_aggressive(self.batch, 1 - self.team)
        mask = self.batch.legal_actions()[:, units]
        if self.opponent_spec == "random":
            # The argmax of iid uniforms over the legal entries is uniform over them.
            return np.argmax(self._opponent_rng.random(mask.shape) * mask, axis=2)
        side = 1 - self.team
        actions = np.zeros((b, len(units)), dtype=np.int64)
        playing = ~self.batch.done
        for lane in np.flatnonzero(playing).tolist():
            view = self.game.observe(self.batch.lane_state(lane), side)
            try:
                actions[lane] = sanitize_actions(self._lane_opponents[lane].act(read_only_observation(view)),
                                                 tuple(units.tolist()), side, [])
            except MalformedReply:
                actions[lane] = NOOP
        return actions

    def _reset_opponent(self, lane: int) -> None:
        if not self._lane_opponents:
            return
        from ai.team import MatchInfo

        side = 1 - self.team
        info = MatchInfo(game=self.game.name, rules=self.game.rules_id, scenario=self.scenario, config=self.config,
                         team=side, units=tuple(self.opponent_units.tolist()), num_actions=self.batch.num_actions,
                         action_names=self.game.action_names(self.config), opponent="arena.vector")
        # The seed the match loop gives this side of a match with this seed.
        self._lane_opponents[lane].reset(info, derive_seed(int(self.batch.seeds[lane]), 1 + side))

    def _tell_opponents(self, result: BatchStep) -> None:
        """Rewards to learning lane opponents, and every lane opponent the end of its match."""
        side = 1 - self.team
        for lane, team in enumerate(self._lane_opponents):
            if team.learns:
                team.reward(float(result.rewards[lane, side]), result.local_rewards[lane, self.opponent_units],
                            bool(result.ended[lane]))
            if result.ended[lane]:
                winner = int(result.winner[lane])
                team.end({"game": self.game.name, "rules": self.game.rules_id, "scenario": self.scenario,
                          "teams": ["arena.vector", self.opponent_spec] if side else [self.opponent_spec, "arena.vector"],
                          "seed": int(self.batch.seeds[lane]), "winner": None if winner < 0 else winner,
                          "score": result.score[lane].tolist(), "ticks": int(self.batch.tick[lane]),
                          "end_reason": self.batch.REASONS[int(result.reason[lane])]})


def rts_aggressive(batch: RtsBatch, side: int) -> np.ndarray:
    """The RTS `aggressive` team's actions (lanes, its units) for every lane at once: each living
    marine steps to the free neighbouring cell nearest its nearest enemy (staying first on ties),
    or holds once that enemy is in range (`ai.rts.aggressive`, `ai.rts.tactics.step_toward`)."""
    far = np.iinfo(np.int64).max
    own = np.flatnonzero(batch.unit_team == side)
    foes = np.flatnonzero(batch.unit_team != side)
    x, y, alive = batch.x, batch.y, batch.hp > 0
    mx, my = x[:, own], y[:, own]
    fx, fy = x[:, foes], y[:, foes]
    d2 = (mx[:, :, None] - fx[:, None, :]) ** 2 + (my[:, :, None] - fy[:, None, :]) ** 2
    d2 = np.where(alive[:, None, foes], d2, far)
    near = d2.argmin(axis=2)[:, :, None]
    tx = np.take_along_axis(fx[:, None, :], near, axis=2)
    ty = np.take_along_axis(fy[:, None, :], near, axis=2)
    cx = mx[:, :, None] + _STEP_X
    cy = my[:, :, None] + _STEP_Y
    geometry = batch.geometry[batch.scenario]
    width, height = geometry[:, 0, None, None], geometry[:, 1, None, None]
    ok = (cx >= 0) & (cx < width) & (cy >= 0) & (cy < height)
    taken = ((cx[..., None] == x[:, None, None, :]) & (cy[..., None] == y[:, None, None, :])
             & alive[:, None, None, :]).any(axis=3)
    ok &= ~taken
    ok[:, :, 0] = True
    actions = np.where(ok, (cx - tx) ** 2 + (cy - ty) ** 2, far).argmin(axis=2)
    range2 = batch.range2[batch.scenario][:, own]
    actions[np.take_along_axis(d2, near, axis=2)[:, :, 0] <= range2] = NOOP
    no_foe = np.logical_not(alive[:, foes].any(axis=1, keepdims=True))
    actions[~alive[:, own] | no_foe] = NOOP
    return actions


def _mirror_map(dx: tuple[int, ...], dy: tuple[int, ...], num_actions: int) -> np.ndarray:
    """The action map of an east-west mirror: each move (dx, dy) to the move (-dx, dy); every
    action without a move (past the `dx` table) to itself."""
    moves = {(x, y): a for a, (x, y) in enumerate(zip(dx, dy))}
    return np.array([moves[(-dx[a], dy[a])] if a < len(dx) else a for a in range(num_actions)], dtype=np.int64)


class _RtsFeatures:
    """Per controlled unit: its x, y, hp, cooldown, alive; every unit's offset (dx, dy), hp and
    alive flag; the tick.  All in [-1, 1]; a dead unit's row is zeros."""

    def __init__(self, env: ArenaVectorEnv):
        batch = env.batch
        assert isinstance(batch, RtsBatch)
        self.batch, self.units, self.order, self.mirrored = batch, env.units, env.view_order, env.mirrored
        statics = [env.game.initial_state(config, 0).static for config in batch.configs]
        self.max_hp = np.stack([s.max_hp for s in statics]).astype(np.float32)
        self.reload = np.stack([s.reload for s in statics]).astype(np.float32)
        self.size = 5 + 4 * batch.num_units + 1

    @staticmethod
    def mirror_actions(num_actions: int) -> np.ndarray:
        return _mirror_map(RTS_DX, RTS_DY, num_actions)

    def alive(self) -> np.ndarray:
        return self.batch.hp[:, self.units] > 0

    def observe(self, lanes: np.ndarray | None = None) -> np.ndarray:
        b = self.batch
        rows = np.arange(b.batch_size) if lanes is None else lanes
        scenario = b.scenario[rows]
        geometry = b.geometry[scenario].astype(np.float32)
        width, height, max_ticks = geometry[:, 0, None], geometry[:, 1, None], geometry[:, 2]
        x, y, hp = b.x[rows].astype(np.float32), b.y[rows].astype(np.float32), b.hp[rows].astype(np.float32)
        if self.mirrored:
            x = width - 1 - x
        hp_frac = hp / self.max_hp[scenario]
        alive = (hp > 0).astype(np.float32)
        own, order = self.units, self.order
        own_x, own_y = x[:, own], y[:, own]
        mine = np.stack([own_x / np.maximum(width - 1, 1), own_y / np.maximum(height - 1, 1), hp_frac[:, own],
                         b.cooldown[rows][:, own] / self.reload[scenario][:, own], alive[:, own]], axis=2)
        dx = (x[:, None, order] - own_x[:, :, None]) / width[:, :, None]
        dy = (y[:, None, order] - own_y[:, :, None]) / height[:, :, None]
        others = np.stack([dx, dy, np.broadcast_to(hp_frac[:, None, order], dx.shape),
                           np.broadcast_to(alive[:, None, order], dx.shape)], axis=3).reshape(len(rows), len(own), -1)
        tick = np.broadcast_to((b.tick[rows] / max_ticks)[:, None, None], (len(rows), len(own), 1))
        obs = np.concatenate([mine, others, tick], axis=2).astype(np.float32)
        obs *= alive[:, own, None]
        return np.clip(obs, -1.0, 1.0, out=obs)


class _SoccerFeatures:
    """Per controlled player: its x, y and whether it has the ball; every player's offset
    (dx, dy) and ball flag; whether its team has the ball, the tick, the goal difference, and the
    goal mouth's first and last rows.  All in [-1, 1]."""

    def __init__(self, env: ArenaVectorEnv):
        batch = env.batch
        assert isinstance(batch, SoccerBatch)
        self.batch, self.units, self.team = batch, env.units, env.team
        self.order, self.mirrored = env.view_order, env.mirrored
        self.size = 3 + 3 * batch.num_units + 5

    @staticmethod
    def mirror_actions(num_actions: int) -> np.ndarray:
        return _mirror_map(SOCCER_DX, SOCCER_DY, num_actions)

    def alive(self) -> np.ndarray:
        return np.ones((self.batch.batch_size, len(self.units)), dtype=bool)

    def observe(self, lanes: np.ndarray | None = None) -> np.ndarray:
        b = self.batch
        rows = np.arange(b.batch_size) if lanes is None else lanes
        params = b.params[b.scenario[rows]].astype(np.float32)
        width, height, first, last, max_ticks = (params[:, k] for k in (0, 1, 2, 3, 5))
        x, y = b.x[rows].astype(np.float32), b.y[rows].astype(np.float32)
        if self.mirrored:
            x = width[:, None] - 1 - x
        ball = (np.arange(b.num_units)[None, :] == b.ball_holder[rows, None]).astype(np.float32)
        own, order = self.units, self.order
        own_x, own_y = x[:, own], y[:, own]
        mine = np.stack([own_x / np.maximum(width - 1, 1)[:, None], own_y / np.maximum(height - 1, 1)[:, None],
                         ball[:, own]], axis=2)
        dx = (x[:, None, order] - own_x[:, :, None]) / width[:, None, None]
        dy = (y[:, None, order] - own_y[:, :, None]) / height[:, None, None]
        others = np.stack([dx, dy, np.broadcast_to(ball[:, None, order], dx.shape)], axis=3).reshape(len(rows), len(own), -1)
        goals = b.goals[rows]
        difference = np.clip(goals[:, self.team] - goals[:, 1 - self.team], -5, 5) / 5.0
        ours = (b.unit_team[b.ball_holder[rows]] == self.team).astype(np.float32)
        shared = np.stack([ours, b.tick[rows] / max_ticks, difference, first / np.maximum(height - 1, 1),
                           last / np.maximum(height - 1, 1)], axis=1)
        shared = np.broadcast_to(shared[:, None, :], (len(rows), len(own), 5))
        obs = np.concatenate([mine, others, shared], axis=2).astype(np.float32)
        return np.clip(obs, -1.0, 1.0, out=obs)


FEATURES: dict[type[BatchGame[Any, Any]], Any] = {RtsBatch: _RtsFeatures, SoccerBatch: _SoccerFeatures}
"""The observation features of each batched engine (found through the game's kit)."""
