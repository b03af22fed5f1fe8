"""The PettingZoo adapter: PettingZoo's own API and seed tests, plus Arena's contract on top."""

from __future__ import annotations

import importlib
import sys
import warnings
from dataclasses import dataclass

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
gymnasium = pytest.importorskip("gymnasium")

with warnings.catch_warnings():  # pettingzoo.test imports a deprecated module of its own
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from ai.registry import register_team  # noqa: E402
from ai.team import MatchInfo, Team  # noqa: E402
from arena.games import Game, Outcome, TickRng, get_game, register  # noqa: E402
from arena.games.base import hash_ints, le_array  # noqa: E402
from arena.pettingzoo import parallel_env  # noqa: E402
from arena.seeding import derive_seed  # noqa: E402

# A small map where both squads start in range and one shot kills: deaths and the end come fast.
MELEE = {
    "width": 30,
    "height": 20,
    "unit_types": {"marine": {"max_hp": 6, "damage": 6, "range": 16.0, "cooldown": 2}},
    "squads": [
        {"count": 10, "unit": "marine", "spawn": [0, 0, 10, 20]},
        {"count": 10, "unit": "marine", "spawn": [20, 0, 10, 20]},
    ],
}


# -- a toy ball game, to check that the adapter knows nothing of RTS ----------------------------
@dataclass(frozen=True)
class ToyConfig:
    width: int = 6
    height: int = 4
    players: int = 3
    max_ticks: int = 40


@dataclass(frozen=True)
class ToyState:
    config: ToyConfig
    tick: int
    x: np.ndarray
    y: np.ndarray
    holder: int | None
    ball: tuple[int, int]
    score: tuple[int, int]


class ToyBall(Game):
    """Players walk (0 stay, 1-4 N E S W); walking onto the ball takes it; the carrier drops it
    with probability 0.2 a tick; carrying it onto the far edge scores.  Observations carry a
    ball holder that is None, a score pair, ball coordinates, strings and a per-unit 2-d array."""

    name, version, config_type = "toyball", 1, ToyConfig

    def action_names(self, config):
        return ("STAY", "N", "E", "S", "W")

    def scenarios(self):
        return {"tiny": {"name": "tiny", "description": "", "config": {}}}

    def num_units(self, config):
        return 2 * config.players

    def num_actions(self, config):
        return 5

    def unit_teams(self, config):
        return np.repeat([0, 1], config.players)

    def initial_state(self, config, seed):
        rng = TickRng(seed).for_setup()
        n = 2 * config.players
        x = np.where(np.arange(n) < config.players, 0, config.width - 1)
        y = rng.integers(0, config.height, n)
        return ToyState(config, 0, x, y, None, (config.width // 2, config.height // 2), (0, 0))

    def _step(self, s, joint, rng, events):
        c = s.config
        dx, dy = np.array([0, 0, 1, 0, -1])[joint], np.array([0, -1, 0, 1, 0])[joint]
        x, y = np.clip(s.x + dx, 0, c.width - 1), np.clip(s.y + dy, 0, c.height - 1)
        holder, ball, score = s.holder, s.ball, list(s.score)
        if holder is not None and rng.random() < 0.2:
            holder = None
        if holder is None:
            on = np.flatnonzero((x == ball[0]) & (y == ball[1]))
            holder = int(on[0]) if len(on) else None
        if holder is not None:
            ball = (int(x[holder]), int(y[holder]))
            team = int(holder >= c.players)
            if ball[0] == (c.width - 1 if team == 0 else 0):
                score[team] += 1
                events.append({"type": "goal", "team": team})
                holder, ball = None, (c.width // 2, c.height // 2)
        return ToyState(c, s.tick + 1, x, y, holder, ball, tuple(score))

    def legal_actions(self, state):
        mask = np.ones((2 * state.config.players, 5), dtype=bool)
        if self.is_terminal(state):
            mask[:, 1:] = False
        return mask

    def config(self, state):
        return state.config

    def tick(self, state):
        return state.tick

    def alive(self, state):
        return np.ones(2 * state.config.players, dtype=bool)

    def is_terminal(self, state):
        return state.tick >= state.config.max_ticks

    def outcome(self, state):
        if not self.is_terminal(state):
            return None
        a, b = state.score
        return Outcome(None if a == b else int(b > a), state.score, "max_ticks")

    def observe(self, state, team):
        c = state.config
        view = {
            "game": self.rules_id, "tick": state.tick, "team": team, "width": c.width, "height": c.height,
            "unit_team": self.unit_teams(c), "names": tuple("ABCabc"), "x": state.x, "y": state.y,
            "ball_x": state.ball[0], "ball_y": state.ball[1], "ball_holder": state.holder,
            "score": np.array(state.score), "velocity": np.zeros((2 * c.players, 2)), "done": self.is_terminal(state),
        }
        if team is not None:
            view["units"] = np.flatnonzero(self.unit_teams(c) == team)
            view["mask"] = self.legal_actions(state)[view["units"]]
        return view

    def render_text(self, state):
        return f"toy tick {state.tick} score {state.score}\n"

    def rewards(self, prev, state, events):
        r = np.zeros(2)
        for e in events:
            r[e["team"]] += 1
            r[1 - e["team"]] -= 1
        return r

    def local_rewards(self, prev, state, events):
        return self.rewards(prev, state, events)[self.unit_teams(state.config)]

    def statistics(self, events, stats):
        return stats or {}

    def state_to_data(self, state):
        return {}

    def state_from_data(self, config, data):
        raise NotImplementedError

    def _hash_parts(self, state):
        return [hash_ints(state.tick, -1 if state.holder is None else state.holder), le_array(state.x), le_array(state.y)]


@pytest.fixture(scope="module", autouse=True)
def _test_registrations():
    """The toy game and the test teams, registered for this module only (other modules'
    tests may list the registries)."""
    import ai.registry
    import arena.games

    get_game("rts")  # load the built-in games (and teams) before adding ours
    ai.registry.list_teams()
    games, teams = dict(arena.games._GAMES), dict(ai.registry._TEAMS)
    register(ToyBall())
    for name, cls in (("test_always_north", AlwaysNorth), ("test_dict_and_garbage", DictAndGarbage),
                      ("test_garbage", Garbage)):
        register_team(name, games=("rts",))(cls)
    yield
    arena.games._GAMES.clear()
    arena.games._GAMES.update(games)
    ai.registry._TEAMS.clear()
    ai.registry._TEAMS.update(teams)



def _soccer(size: str) -> str:
    """The soccer scenario `size` ("4v4", "8v8"), checked to exist."""
    assert size in get_game("soccer").scenarios()
    return size


CASES = [
    pytest.param(("rts", "10v10", None, None), id="rts-10v10"),
    pytest.param(("rts", "10v10", "random", None), id="rts-10v10-random"),
    pytest.param(("rts", "10v13", None, None), id="rts-10v13"),
    pytest.param(("rts", "10v13", "random", None), id="rts-10v13-random"),
    pytest.param(("rts", "10v10", None, MELEE), id="rts-melee"),
    pytest.param(("rts", "10v10", "random", MELEE), id="rts-melee-random"),
    pytest.param(("toyball", "tiny", None, None), id="toyball"),
    pytest.param(("soccer", "4v4", None, None), id="soccer-4v4"),
    pytest.param(("soccer", "4v4", "random", None), id="soccer-4v4-random"),
    pytest.param(("soccer", "8v8", None, None), id="soccer-8v8"),
    pytest.param(("soccer", "8v8", "random", None), id="soccer-8v8-random"),
]


def _make(case, **kwargs):
    game, scenario, opponent, overrides = case
    if game == "soccer":
        scenario = _soccer(scenario)
    return lambda: parallel_env(game, scenario, opponent, config_overrides=overrides, **kwargs)


@pytest.mark.parametrize("case", CASES)
def test_parallel_api(case):
    make = _make(case)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the api test only warns about missing or extra keys
        parallel_api_test(make(), num_cycles=100)


@pytest.mark.parametrize("case", CASES)
def test_parallel_seed(case):
    parallel_seed_test(_make(case), num_cycles=50)


@pytest.mark.parametrize("case", CASES)
def test_observations_states_and_masks_stay_in_their_spaces(case):
    env = _make(case)()
    game = env.game
    observations, infos = env.reset(seed=3)
    for _ in range(60):
        legal = game.legal_actions(env.game_state)
        assert env.state_space.contains(env.state())
        assert env.state().dtype == np.float32
        for agent, obs in observations.items():
            assert env.observation_space(agent).contains(obs), agent
            assert obs["observation"].dtype == np.float32
            unit = env._agent_unit[agent]
            np.testing.assert_array_equal(obs["action_mask"], legal[unit].astype(np.int8))
            np.testing.assert_array_equal(infos[agent]["action_mask"], obs["action_mask"])
        if not env.agents:
            break
        actions = {a: env.action_space(a).sample(mask=observations[a]["action_mask"]) for a in env.agents}
        observations, _, _, _, infos = env.step(actions)
    env.close()


def test_generic_flattening_on_a_non_rts_game():
    env = parallel_env("toyball")
    fields = {f.key: (f.kind, f.size) for f in env._team_flat.fields}
    assert fields == {
        "ball_holder": ("holder", 6), "ball_x": ("ratio", 1), "ball_y": ("ratio", 1), "done": ("bool", 1),
        "score": ("scaled", 2), "tick": ("tick", 1), "unit_team": ("team", 6), "velocity": ("scaled", 12),
        "x": ("ratio", 6), "y": ("ratio", 6),
    }
    assert list(fields) == sorted(fields)
    assert env.observation_space("team0_0")["observation"].shape == (6 + 1 + 1 + 1 + 2 + 1 + 6 + 12 + 6 + 6 + 6 + 1,)
    observations, _ = env.reset(seed=1)
    vector = observations["team1_2"]["observation"]
    assert vector[:6].sum() == 0  # nobody holds the ball
    assert vector[6] == pytest.approx(3 / 6) and vector[7] == pytest.approx(2 / 4)
    np.testing.assert_array_equal(vector[12:18], [0, 0, 0, 1, 1, 1])  # same team as the observer
    np.testing.assert_array_equal(vector[-7:], [0, 0, 0, 0, 0, 1, 1])  # is-me one-hot, own team
    np.testing.assert_array_equal(env.state()[12:18], [0, 0, 0, 1, 1, 1])  # spectator: the raw team
    # Walk team 0 to the ball: the holder one-hot lights up.
    for _ in range(env.config.max_ticks):
        s = env.game_state
        moves = [3 if s.y[u] < s.ball[1] else 1 if s.y[u] > s.ball[1] else 2 for u in range(3)]
        observations, *_ = env.step({f"team0_{u}": moves[u] for u in range(3)})
        if env.game_state.holder is not None:
            break
    holder = env.game_state.holder
    assert holder is not None
    assert observations["team0_0"]["observation"][:6].tolist() == [float(u == holder) for u in range(6)]


def test_agents_names_spaces_and_metadata():
    env = parallel_env("rts", "10v13")
    assert env.possible_agents == [f"team0_{k}" for k in range(10)] + [f"team1_{k}" for k in range(13)]
    assert env.metadata == {"name": "rts_v1", "render_modes": ["ansi"], "is_parallelizable": True}
    assert env.action_space("team1_12").n == get_game("rts").num_actions(env.config)
    space = env.observation_space("team0_0")
    assert space["action_mask"].shape == (9,) and space["action_mask"].dtype == np.int8
    assert space["observation"].dtype == np.float32
    assert env.observation_space("team0_0") is env.observation_space("team0_0")
    solo = parallel_env("rts", "10v13", opponent="random")
    assert solo.possible_agents == [f"team0_{k}" for k in range(10)]
    with pytest.raises(ValueError):
        parallel_env("rts", reward="sparse")
    with pytest.raises(ValueError):
        parallel_env("rts", render_mode="human")


# -- deaths and the end of the game -------------------------------------------------------------
def _walk_to_enemy(env) -> dict[str, int]:
    """Aggressive-like RTS moves: hold (and fire) when an enemy is in range, else step toward the nearest."""
    from arena.games.rts.rules import DX, DY

    view = env.game.observe(env.game_state, None)
    x, y, alive, team, range2 = view["x"], view["y"], view["alive"], view["unit_team"], view["range2"]
    step_of = {(DX[a], DY[a]): a for a in range(1, 9)}
    actions = {}
    for agent in env.agents:
        unit = env._agent_unit[agent]
        enemies = np.flatnonzero(alive & (team != team[unit]))
        d2 = (x[enemies] - x[unit]) ** 2 + (y[enemies] - y[unit]) ** 2
        nearest = enemies[int(np.argmin(d2))]
        if d2.min() <= range2[unit]:
            actions[agent] = 0
        else:
            actions[agent] = step_of[(int(np.sign(x[nearest] - x[unit])), int(np.sign(y[nearest] - y[unit])))]
    return actions


def test_agents_shrink_when_their_units_die():
    env = parallel_env("rts", "10v10")
    env.reset(seed=11)
    for _ in range(300):
        before = list(env.agents)
        _, rewards, terminations, truncations, _ = env.step(_walk_to_enemy(env))
        assert set(rewards) == set(terminations) == set(truncations) == set(before)
        alive = env.game.alive(env.game_state)
        dead = [a for a in before if not alive[env._agent_unit[a]]]
        if dead:
            break
    else:
        pytest.fail("no unit died in 300 ticks of walking at the enemy")
    assert not env.game.is_terminal(env.game_state)
    for agent in dead:
        assert terminations[agent] is True and truncations[agent] is False
        assert agent not in env.agents
    assert env.agents == [a for a in before if a not in dead]
    assert not any(terminations[a] for a in env.agents)
    # The dead stay out, and all agents end with the game.
    while env.agents:
        before = list(env.agents)
        _, _, terminations, truncations, infos = env.step(_walk_to_enemy(env))
        assert not set(before) & set(dead)
        dead += [a for a in before if terminations[a]]
    assert env.game.is_terminal(env.game_state)
    assert all(terminations.values()) and not any(truncations.values())
    assert all(info["outcome"] == env.game.outcome(env.game_state).to_data() for info in infos.values())
    assert env.step({}) == ({}, {}, {}, {}, {})


def test_max_ticks_override_ends_the_game_as_a_termination():
    env = parallel_env("rts", "10v10", max_ticks=5)
    assert env.config.max_ticks == 5
    env.reset(seed=0)
    for _ in range(5):
        assert len(env.agents) == 20
        _, _, terminations, truncations, _ = env.step({})
    assert env.agents == []
    assert all(terminations.values()) and set(terminations) == set(env.possible_agents)
    assert not any(truncations.values())
    assert env.game.outcome(env.game_state).reason == "max_ticks"


# -- the opponent -------------------------------------------------------------------------------
class AlwaysNorth(Team):
    """Test team: every unit moves north (action 1), answered as a list."""

    instances: list["AlwaysNorth"] = []

    def __init__(self):
        self.seeds: list[int] = []
        self.observed_teams: list[int] = []
        AlwaysNorth.instances.append(self)

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.seeds.append(seed)

    def act(self, observation):
        self.observed_teams.append(observation["team"])
        return [1] * len(observation["units"])


class DictAndGarbage(Team):
    """Test team: a dict moving its first unit east, with malformed entries for the others."""

    def act(self, observation):
        units = [int(u) for u in observation["units"]]
        answer = {units[0]: 3, units[1]: "fly", units[2]: None, 10**30: 1, "x": 2, units[3]: 2.5}
        answer[0] = 5  # a unit of team 0: not the opponent's to move
        return answer


def test_opponent_controls_team_one():
    env = parallel_env("rts", "10v10", opponent="test_always_north")
    team = AlwaysNorth.instances[-1]
    env.reset(seed=5)
    info = team.info
    assert info.team == 1 and info.game == "rts" and info.rules == "rts_v1" and info.scenario == "10v10"
    assert info.units == tuple(range(10, 20)) and info.num_actions == 9 and info.config == env.config
    assert team.seeds == [derive_seed(5, 2)]  # what the match loop gives team 1 of seed 5
    start = env.game_state
    for _ in range(3):
        env.step({a: 0 for a in env.agents})
    now = env.game_state
    np.testing.assert_array_equal(now.y[10:], np.maximum(start.y[10:] - 3, 0))
    np.testing.assert_array_equal(now.x[10:], start.x[10:])
    np.testing.assert_array_equal(now.y[:10], start.y[:10])  # team 0 held
    assert team.observed_teams == [1, 1, 1]
    # Actions given for non-agent units are ignored.
    before = env.game_state
    env.step({"team1_0": 5, "nobody": 3})
    assert env.game_state.y[10] == max(before.y[10] - 1, 0)


def test_malformed_opponent_actions_become_noops():
    env = parallel_env("rts", "10v10", opponent="test_dict_and_garbage")
    env.reset(seed=2)
    start = env.game_state
    env.step({})
    now = env.game_state
    assert now.x[10] == start.x[10] + 1  # its first unit went east
    np.testing.assert_array_equal(now.x[11:], start.x[11:])
    np.testing.assert_array_equal(now.y[11:], start.y[11:])
    np.testing.assert_array_equal(now.y[:10], start.y[:10])  # team 0 was not moved by it


class Garbage(Team):
    """Test team: replies that cannot be read as actions at all, and tries to write the state."""

    replies = ["north", None, [1, 2], np.ones((10, 1), dtype=np.int64), 7]

    def reset(self, info, seed):
        super().reset(info, seed)
        self.calls = 0

    def act(self, observation):
        with pytest.raises(ValueError):
            observation["x"][:] = 0  # read-only: a team cannot write into the engine's state
        self.calls += 1
        return self.replies[(self.calls - 1) % len(self.replies)]


def test_garbage_opponent_replies_are_noops():
    env = parallel_env("rts", "10v10", opponent="test_garbage")
    env.reset(seed=2)
    start = env.game_state
    for _ in Garbage.replies:
        env.step({})
    np.testing.assert_array_equal(env.game_state.x, start.x)
    np.testing.assert_array_equal(env.game_state.y, start.y)


# -- determinism and rewards --------------------------------------------------------------------
def _run(env, seed, steps=50):
    observations, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = [observations]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: int(rng.integers(env.num_actions)) for a in env.agents}
        observations, rewards, terminations, _, _ = env.step(actions)
        trace.append((observations, rewards, terminations))
    return trace


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("case", [c for c in CASES if c.id.startswith(("rts-melee", "soccer-4v4"))])
def test_same_seed_same_observations(case):
    make = _make(case)
    one, two, other = _run(make(), seed=9), _run(make(), seed=9), _run(make(), seed=10)
    assert len(one) > 10
    assert _same(one, two)
    assert not _same(one, other)


def test_reset_without_seed():
    env = parallel_env("rts", "10v10")
    first, _ = env.reset()
    assert env.match_seed is not None
    again, _ = parallel_env("rts", "10v10").reset(seed=env.match_seed)
    assert _same(first, again)
    # After a seeded reset, unseeded resets continue deterministically from that seed.
    other = parallel_env("rts", "10v10")
    env.reset(seed=4)
    other.reset(seed=4)
    assert _same(env.reset()[0], other.reset()[0])
    assert env.match_seed == other.match_seed != 4


@pytest.mark.parametrize("reward", ["team", "local"])
@pytest.mark.parametrize("game_name, opponent", [("rts", None), ("rts", "test_always_north"), ("soccer", None)])
def test_rewards_are_the_games(reward, game_name, opponent):
    if game_name == "soccer":
        env = parallel_env("soccer", _soccer("4v4"), reward=reward, max_ticks=150)
    else:
        env = parallel_env("rts", "10v10", opponent, reward=reward, config_overrides=MELEE)
    game = env.game
    env.reset(seed=21)
    rng = np.random.default_rng(0)
    while env.agents:
        prev = env.game_state
        before = list(env.agents)
        actions = {a: int(rng.integers(env.num_actions)) for a in before}
        _, rewards, _, _, _ = env.step(actions)
        state = env.game_state
        # Re-simulate the tick from the previous state to get its events.
        joint = np.zeros(env.num_units, dtype=np.int64)
        for agent, action in actions.items():
            joint[env._agent_unit[agent]] = action
        if opponent is not None:
            joint[game.team_units(env.config, 1)] = 1  # always north
        replay, events = game.step(prev, joint, TickRng(env.match_seed).for_tick(game.tick(prev)))
        assert game.state_hash(replay) == game.state_hash(state)
        team_rewards = game.rewards(prev, state, events)
        local = game.local_rewards(prev, state, events)
        for team in (0, 1):
            mine = [a for a in before if env._agent_team[a] == team]
            for agent in mine:
                expected = team_rewards[team] if reward == "team" else local[env._agent_unit[agent]]
                assert rewards[agent] == pytest.approx(float(expected))
            if reward == "team":
                assert sum(rewards[a] for a in mine) == pytest.approx(len(mine) * float(team_rewards[team]))
            else:
                units = [env._agent_unit[a] for a in mine]
                assert sum(rewards[a] for a in mine) == pytest.approx(float(local[units].sum()))
    assert game.is_terminal(env.game_state)


# -- rendering, closing, optional import --------------------------------------------------------
def test_render_ansi():
    env = parallel_env("rts", "10v10", render_mode="ansi")
    env.reset(seed=1)
    assert env.render() == env.game.render_text(env.game_state)
    env.close()
    quiet = parallel_env("rts", "10v10")
    quiet.reset(seed=1)
    with pytest.warns(UserWarning, match="render_mode"):
        assert quiet.render() is None


def test_import_without_pettingzoo_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pettingzoo", None)
    monkeypatch.delitem(sys.modules, "arena.pettingzoo")
    with pytest.raises(ImportError, match=r"pip install arena\[pettingzoo\]"):
        importlib.import_module("arena.pettingzoo")


# -- the RL options -----------------------------------------------------------------------------
OPTIONS = [
    pytest.param({"observation": "flat"}, id="flat"),
    pytest.param({"dead_agents": "zero"}, id="dead-zero"),
    pytest.param({"tick_limit": "truncation"}, id="truncation"),
    pytest.param({"observation": "flat", "dead_agents": "zero", "tick_limit": "truncation"}, id="rl"),
    pytest.param({"observation": "flat", "dead_agents": "zero", "tick_limit": "truncation", "outcome_info": False},
                 id="torchrl"),
]
OPTION_CASES = [c for c in CASES if c.id in ("rts-melee", "rts-10v10-random", "soccer-4v4", "toyball")]


@pytest.mark.parametrize("options", OPTIONS + [pytest.param({"targeted_holds": 3}, id="targeted-3"),
                                                pytest.param({"targeted_holds": 2, "observation": "flat",
                                                              "dead_agents": "zero"}, id="targeted-rl")])
@pytest.mark.parametrize("case", OPTION_CASES)
def test_parallel_api_with_every_option(case, options):
    if "targeted_holds" in options and case[0] != "rts":
        with pytest.raises(ValueError, match="targeted_holds is an RTS option"):
            _make(case, **options)()
        return
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(_make(case, **options)(), num_cycles=100)
    parallel_seed_test(_make(case, **options), num_cycles=30)


def _random_playout(env, seed, ticks):
    """Random legal actions from the masks; yields (observations, infos) after every reset/step."""
    rng = np.random.default_rng(seed)
    observations, infos = env.reset(seed=seed)
    yield observations, infos
    for _ in range(ticks):
        if not env.agents:
            observations, infos = env.reset()
        else:
            actions = {}
            for agent in env.agents:
                legal = np.flatnonzero(infos[agent]["action_mask"])
                actions[agent] = int(rng.choice(legal))
            observations, _, _, _, infos = env.step(actions)
        yield observations, infos


@pytest.mark.parametrize("case", CASES)
def test_every_observation_of_random_playouts_lies_inside_finite_bounds(case):
    env = _make(case, observation="flat", dead_agents="zero")()
    space = env.observation_space(env.possible_agents[0])
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    assert space.low.min() >= -1 and space.high.max() <= 1
    assert np.isfinite(env.state_space.low).all() and np.isfinite(env.state_space.high).all()
    seen = 0
    for observations, _ in _random_playout(env, seed=4, ticks=300):
        for agent, obs in observations.items():
            assert space.contains(obs), (agent, obs[(obs < space.low) | (obs > space.high)])
            seen += 1
        assert env.state_space.contains(env.state())
    assert seen > 300


def test_the_soccer_score_is_squashed_not_a_raw_goal_count():
    env = parallel_env("soccer", _soccer("4v4"), observation="flat")
    fields = {f.key: f.kind for f in env._team_flat.fields}
    assert fields["score"] == "scaled"
    env.reset(seed=0)
    features = env._team_flat.encode({**env.game.observe(env.game_state, 0), "score": np.array([3, 0])}, 0)
    at = sum(f.size for f in env._team_flat.fields[:[f.key for f in env._team_flat.fields].index("score")])
    assert features[at:at + 2].tolist() == pytest.approx([0.75, 0.0])


def test_flat_observations_keep_the_mask_apart():
    env = parallel_env("rts", "10v10", observation="flat", config_overrides=MELEE)
    observations, infos = env.reset(seed=1)
    agent = env.possible_agents[3]
    assert isinstance(env.observation_space(agent), gymnasium.spaces.Box)
    assert observations[agent].shape == env.observation_space(agent).shape
    legal = env.game.legal_actions(env.game_state)[env._agent_unit[agent]].astype(np.int8)
    np.testing.assert_array_equal(infos[agent]["action_mask"], legal)
    np.testing.assert_array_equal(env.action_mask(agent), legal)
    assert env.action_masks().shape == (len(env.possible_agents), env.num_actions)
    assert env.action_masks().dtype == bool
    dict_env = parallel_env("rts", "10v10", config_overrides=MELEE)
    dict_observations, _ = dict_env.reset(seed=1)
    np.testing.assert_array_equal(dict_observations[agent]["observation"], observations[agent])


def test_dead_agents_get_a_zero_observation_a_noop_mask_and_zero_reward_until_the_end():
    env = parallel_env("rts", "10v10", dead_agents="zero", config_overrides=MELEE)
    env.reset(seed=11)
    dead_seen: set[str] = set()
    while env.agents:
        assert env.agents == env.possible_agents  # nobody leaves before the end
        alive_before = env.game.alive(env.game_state).copy()
        observations, rewards, terminations, truncations, infos = env.step(_walk_to_enemy_or_hold(env))
        over = env.game.is_terminal(env.game_state)
        alive = env.game.alive(env.game_state)
        for agent in env.possible_agents:
            unit = env._agent_unit[agent]
            assert terminations[agent] is over and truncations[agent] is False
            if not alive[unit]:
                assert not observations[agent]["observation"].any()
                assert observations[agent]["action_mask"].tolist() == [1] + [0] * 8
                assert infos[agent]["action_mask"].tolist() == [1] + [0] * 8
                if not alive_before[unit]:
                    assert rewards[agent] == 0.0
                dead_seen.add(agent)
    assert dead_seen and env.agents == []


def _walk_to_enemy_or_hold(env) -> dict[str, int]:
    living = set(np.flatnonzero(env.game.alive(env.game_state)).tolist())
    moves = {a: 0 for a in env.agents}
    env_agents, env.agents = env.agents, [a for a in env.agents if env._agent_unit[a] in living]
    try:
        moves.update(_walk_to_enemy(env))
    finally:
        env.agents = env_agents
    return moves


def test_the_tick_limit_truncates_when_asked():
    env = parallel_env("soccer", _soccer("4v4"), max_ticks=25, tick_limit="truncation")
    env.reset(seed=0)
    for tick in range(25):
        _, _, terminations, truncations, infos = env.step({})
        assert not any(terminations.values())
        assert all(truncations.values()) is (tick == 24)
    assert env.agents == [] and infos["team0_0"]["outcome"]["reason"] == "max_ticks"
    # An end by the rules before the limit is still a termination.
    rts = parallel_env("rts", "10v10", tick_limit="truncation", dead_agents="zero", config_overrides=MELEE)
    rts.reset(seed=11)
    while rts.agents:
        _, _, terminations, truncations, _ = rts.step(_walk_to_enemy_or_hold(rts))
    assert rts.game.outcome(rts.game_state).reason == "elimination"
    assert all(terminations.values()) and not any(truncations.values())


def test_without_outcome_info_the_infos_keep_their_keys_to_the_end():
    env = parallel_env("soccer", _soccer("4v4"), max_ticks=5, outcome_info=False)
    _, infos = env.reset(seed=0)
    keys = {agent: set(info) for agent, info in infos.items()}
    while env.agents:
        _, _, _, _, infos = env.step({})
        assert {agent: set(info) for agent, info in infos.items()} == keys
    assert env.game.outcome(env.game_state).reason == "max_ticks"


def test_copies_seed_apart_and_deterministically():
    import copy
    import pickle

    env = parallel_env("rts", "10v10")
    env.seed(5)
    copies = [copy.deepcopy(env) for _ in range(4)] + [pickle.loads(pickle.dumps(env))]
    seeds = []
    for copied in copies + [env]:
        copied.reset()
        seeds.append(copied.match_seed)
    assert len(set(seeds)) == len(seeds)
    assert seeds[-1] == 5  # the original plays the seed it was given
    again = parallel_env("rts", "10v10")
    again.seed(5)
    replayed = [copy.deepcopy(again) for _ in range(4)] + [pickle.loads(pickle.dumps(again))]
    for copied in replayed:
        copied.reset()
    assert [copied.match_seed for copied in replayed] == seeds[:-1]  # the same copy order, the same seeds
    # Later unseeded resets of copies differ too, and an explicit seed plays exactly that match.
    a, b = copy.deepcopy(env), copy.deepcopy(env)
    assert a.reset() and b.reset() and a.match_seed != b.match_seed
    a.reset(seed=77)
    assert a.match_seed == 77


def test_targeted_holds_fire_at_the_kth_target_and_are_masked():
    from arena.games.rts import TARGETED_HOLD

    k = 3
    env = parallel_env("rts", "10v10", targeted_holds=k, config_overrides=MELEE)
    assert env.num_actions == 9 + k and env.action_space("team0_0").n == 9 + k
    observations, infos = env.reset(seed=2)
    game = env.game
    rng = np.random.default_rng(0)
    played = 0
    while env.agents:
        state = env.game_state
        view = game.observe(state, None)
        actions = {}
        expected = {}
        for agent in env.agents:
            unit = env._agent_unit[agent]
            enemies = np.flatnonzero(view["alive"] & (view["unit_team"] != view["unit_team"][unit]))
            d2 = (view["x"][enemies] - view["x"][unit]) ** 2 + (view["y"][enemies] - view["y"][unit]) ** 2
            in_range = [int(e) for d, _, e in sorted(zip(d2.tolist(), view["hp"][enemies].tolist(), enemies.tolist()))
                        if d <= view["range2"][unit]]
            mask = observations[agent]["action_mask"]
            assert mask[:9].all()
            assert mask[9:].tolist() == [int(j < len(in_range)) for j in range(k)], agent
            legal = np.flatnonzero(mask)
            actions[agent] = int(rng.choice(legal))
            if actions[agent] >= 9:
                expected[unit] = in_range[actions[agent] - 9]
        prev = state
        observations, _, _, _, infos = env.step(actions)
        # The step equals the rules' step with the encoded holds.
        joint = np.zeros(env.num_units, dtype=np.int64)
        for agent, action in actions.items():
            unit = env._agent_unit[agent]
            joint[unit] = TARGETED_HOLD + expected[unit] if unit in expected else action
        replay, events = game.step(prev, joint, TickRng(env.match_seed).for_tick(game.tick(prev)), strict=True)
        assert game.state_hash(replay) == game.state_hash(env.game_state)
        for event in events:
            if event["type"] == "shot" and event["unit"] in expected:
                assert event["target"] == expected[event["unit"]]
                played += 1
    assert played > 5


def test_a_masked_targeted_hold_is_a_noop_with_an_invalid_action_event():
    env = parallel_env("rts", "10v10", targeted_holds=2)  # the squads start far apart: no targets
    observations, _ = env.reset(seed=0)
    assert not observations["team0_0"]["action_mask"][9:].any()
    before = env.game_state
    env.step({"team0_0": 10, "team0_1": 99, "team0_2": -4})
    after = env.game_state
    np.testing.assert_array_equal(after.x, before.x)
    np.testing.assert_array_equal(after.y, before.y)


@pytest.mark.parametrize("bad", [
    {"observation": "image"}, {"dead_agents": "keep"}, {"tick_limit": "never"}, {"targeted_holds": -1},
    {"targeted_holds": True},
])
def test_bad_options_are_one_line_errors(bad):
    with pytest.raises(ValueError) as error:
        parallel_env("rts", "10v10", **bad)
    assert "\n" not in str(error.value) and next(iter(bad)) in str(error.value)
