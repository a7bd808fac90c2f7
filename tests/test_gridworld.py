"""Tests of the two-robot doorway grid world (``sb3_nsr.envs.gridworld_v0``) and its source tasks."""

from __future__ import annotations

import os

# Before pygame is imported: the "human" render mode (which the env checkers try) then needs no display.
os.environ["SDL_VIDEODRIVER"] = "dummy"

import time
import warnings

import gymnasium as gym
import numpy as np
import pygame
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_nsr  # noqa: F401  (registers the ids)
from sb3_nsr.envs import gridworld_v0
from sb3_nsr.envs.gridworld_v0 import EAST, NORTH, SOUTH, STOP, WEST
from wrappers import SingleAgentEnv

MAPS = ("map1", "map2")
SOURCE_IDS = {
    ("map1", "robot_1"): "GridWorldMap1Robot1-v0",
    ("map1", "robot_2"): "GridWorldMap1Robot2-v0",
    ("map2", "robot_1"): "GridWorldMap2Robot1-v0",
    ("map2", "robot_2"): "GridWorldMap2Robot2-v0",
}
# map1: doorway (3, 5); robot_1 (1, 1) -> (5, 9), robot_2 (1, 9) -> (5, 1).
DOOR = (3, 5)


def placed(**positions):
    return {"positions": positions}


def step(env, robot_1=None, robot_2=None):
    actions = {name: a for name, a in (("robot_1", robot_1), ("robot_2", robot_2)) if a is not None}
    return env.step(actions)


# ------------------------------------------------------------------------------------------------ API


@pytest.mark.parametrize("map_name", MAPS)
@pytest.mark.parametrize("random_starts", [False, True])
def test_parallel_api(map_name, random_starts):
    parallel_api_test(gridworld_v0.parallel_env(map_name=map_name, random_starts=random_starts), num_cycles=1000)
    parallel_api_test(gridworld_v0.parallel_env(map_name=map_name, robots=("robot_2",)), num_cycles=1000)


@pytest.mark.parametrize("map_name", MAPS)
@pytest.mark.parametrize("random_starts", [False, True])
def test_parallel_seed(map_name, random_starts):
    parallel_seed_test(lambda: gridworld_v0.parallel_env(map_name=map_name, random_starts=random_starts))


def test_random_starts_seeded_and_varied():
    def starts(seed):
        env = gridworld_v0.parallel_env(map_name="map2", random_starts=True)
        env.reset(seed=seed)
        return [tuple(env.positions.values())] + [tuple((env.reset(), env.positions)[1].values()) for _ in range(20)]

    first = starts(3)
    assert first == starts(3)
    assert first != starts(4)
    assert len(set(first)) > 10
    env = gridworld_v0.parallel_env(map_name="map1", random_starts=True)
    env.reset(seed=0)
    for _ in range(300):
        env.reset()
        pos = env.positions
        assert pos["robot_1"] != pos["robot_2"]
        for robot, cell in pos.items():
            assert env.layout.is_floor(cell) and cell != env.layout.goals[robot]


def test_spaces_and_observations():
    env = gridworld_v0.parallel_env()
    obs, infos = env.reset(seed=0, options=placed(robot_1=(2, 3), robot_2=(4, 7)))
    h, w = 7, 11
    assert env.observation_space("robot_1") == gym.spaces.Box(0, 255, (4, h, w), np.uint8)
    assert env.local_observation_space("robot_1") == gym.spaces.Box(0, 255, (3, h, w), np.uint8)
    assert env.state_space == gym.spaces.Box(0, 255, (5, h, w), np.uint8)
    assert env.action_space("robot_2") == gym.spaces.Discrete(5)
    walls = env.layout.walls
    o1 = obs["robot_1"]
    assert o1.dtype == np.uint8 and set(np.unique(o1)) <= {0, 255}
    np.testing.assert_array_equal(o1[0] == 255, walls)
    assert np.argwhere(o1[1]).tolist() == [[2, 3]]
    assert np.argwhere(o1[2]).tolist() == [[5, 9]]
    assert np.argwhere(o1[3]).tolist() == [[4, 7]]
    o2 = obs["robot_2"]
    assert np.argwhere(o2[1]).tolist() == [[4, 7]]
    assert np.argwhere(o2[2]).tolist() == [[5, 1]]
    assert np.argwhere(o2[3]).tolist() == [[2, 3]]
    for robot in env.agents:
        np.testing.assert_array_equal(infos[robot]["local_obs"], obs[robot][:3])
        assert env.local_observation_space(robot).contains(infos[robot]["local_obs"])
        assert env.observation_space(robot).contains(obs[robot])
    state = env.state()
    assert env.state_space.contains(state)
    assert [np.argwhere(state[c]).tolist() for c in range(1, 5)] == [[[2, 3]], [[4, 7]], [[5, 9]], [[5, 1]]]
    # Alone, the "other robot" channel and the absent robot's state channels are empty.
    alone = gridworld_v0.parallel_env(robots=("robot_2",))
    obs, _ = alone.reset()
    assert not obs["robot_2"][3].any()
    assert not alone.state()[1].any() and not alone.state()[3].any()
    # Fresh arrays each step: a kept observation is not overwritten.
    kept = obs["robot_2"]
    alone.step({"robot_2": SOUTH})
    assert np.argwhere(kept[1]).tolist() == [[1, 9]]


# ------------------------------------------------------------------------------------------------ rewards


def test_reaching_goal_is_rewarded_once_and_absorbing():
    env = gridworld_v0.parallel_env()
    _, infos = env.reset(options=placed(robot_1=(5, 8), robot_2=(1, 9)))
    assert not infos["robot_1"]["finished"] and not infos["robot_2"]["finished"]
    _, rew, term, trunc, infos = step(env, EAST, SOUTH)
    assert rew == {"robot_1": 10.0, "robot_2": 0.0}
    assert env.positions["robot_1"] == (5, 9) and env.finished["robot_1"]
    assert infos["robot_1"]["finished"] and not infos["robot_2"]["finished"]
    assert not any(term.values()) and not any(trunc.values()) and env.agents == ["robot_1", "robot_2"]
    for action in (NORTH, WEST, STOP):
        _, rew, _, _, _ = step(env, action, STOP)
        assert rew == {"robot_1": 0.0, "robot_2": 0.0}
        assert env.positions["robot_1"] == (5, 9)
    # A finished robot's action may be left out.
    _, rew, _, _, _ = env.step({"robot_2": SOUTH})
    assert rew["robot_1"] == 0.0 and env.positions["robot_2"] == (3, 9)
    assert env.team_reward({"robot_1": 10.0, "robot_2": 0.0}) == 10.0


def test_doorway_collision():
    env = gridworld_v0.parallel_env()
    env.reset(options=placed(robot_1=(3, 4), robot_2=(3, 6)))
    _, rew, term, _, _ = step(env, EAST, WEST)
    assert rew == {"robot_1": -10.0, "robot_2": -10.0}
    assert env.positions == {"robot_1": (3, 4), "robot_2": (3, 6)}
    assert env.team_reward(rew) == -20.0 and not any(term.values())
    # A robot standing in the doorway is hit by the one entering it.
    env.reset(options=placed(robot_1=DOOR, robot_2=(3, 6)))
    _, rew, _, _, _ = step(env, STOP, WEST)
    assert rew == {"robot_1": -10.0, "robot_2": -10.0}
    assert env.positions == {"robot_1": DOOR, "robot_2": (3, 6)}


def test_swap_through_the_doorway_collision_and_following_is_not_a_collision():
    env = gridworld_v0.parallel_env()
    env.reset(options=placed(robot_1=(3, 4), robot_2=DOOR))
    _, rew, _, _, _ = step(env, EAST, WEST)
    assert rew == {"robot_1": -10.0, "robot_2": -10.0}
    assert env.positions == {"robot_1": (3, 4), "robot_2": DOOR}
    env.reset(options=placed(robot_1=DOOR, robot_2=(3, 6)))
    _, rew, _, _, _ = step(env, EAST, WEST)  # from the other side
    assert rew == {"robot_1": -10.0, "robot_2": -10.0}
    assert env.positions == {"robot_1": DOOR, "robot_2": (3, 6)}
    env.reset(options=placed(robot_1=(3, 4), robot_2=DOOR))
    _, rew, _, _, _ = step(env, EAST, EAST)
    assert rew == {"robot_1": 0.0, "robot_2": 0.0}
    assert env.positions == {"robot_1": DOOR, "robot_2": (3, 6)}


def test_bumping_into_a_finished_robot():
    env = gridworld_v0.parallel_env()
    env.reset(options=placed(robot_1=(5, 8), robot_2=(4, 8)))
    step(env, EAST, STOP)
    _, rew, _, _, _ = step(env, NORTH, EAST)
    _, rew, _, _, _ = step(env, NORTH, SOUTH)
    assert rew == {"robot_1": 0.0, "robot_2": 0.0}  # a bump outside the doorway costs nothing
    assert env.positions == {"robot_1": (5, 9), "robot_2": (4, 9)}


def test_bump_outside_the_doorway_blocks_without_penalty():
    env = gridworld_v0.parallel_env()
    env.reset(options=placed(robot_1=(2, 2), robot_2=(2, 4)))
    _, rew, _, _, _ = step(env, EAST, WEST)  # both into (2, 3)
    assert rew == {"robot_1": 0.0, "robot_2": 0.0}
    assert env.positions == {"robot_1": (2, 2), "robot_2": (2, 4)}
    _, rew, _, _, _ = step(env, EAST, STOP)  # (2, 3) is free now: robot 1 moves next to robot 2
    _, rew, _, _, _ = step(env, EAST, STOP)  # into the standing robot
    assert rew == {"robot_1": 0.0, "robot_2": 0.0}
    assert env.positions == {"robot_1": (2, 3), "robot_2": (2, 4)}
    _, rew, _, _, _ = step(env, EAST, WEST)  # a swap outside the doorway: they cannot pass, for free
    assert rew == {"robot_1": 0.0, "robot_2": 0.0}
    assert env.positions == {"robot_1": (2, 3), "robot_2": (2, 4)}


def test_moving_into_a_wall():
    env = gridworld_v0.parallel_env()
    env.reset(options=placed(robot_1=(1, 1), robot_2=(2, 5 - 1)))
    for action in (NORTH, WEST):
        _, rew, _, _, _ = step(env, action, EAST)
        assert rew == {"robot_1": 0.0, "robot_2": 0.0}
        assert env.positions == {"robot_1": (1, 1), "robot_2": (2, 4)}


def test_termination_when_both_reach_their_goals():
    env = gridworld_v0.parallel_env()
    env.reset(options=placed(robot_1=(5, 8), robot_2=(5, 2)))
    obs, rew, term, trunc, infos = step(env, EAST, WEST)
    assert rew == {"robot_1": 10.0, "robot_2": 10.0} and env.team_reward(rew) == 20.0
    assert term == {"robot_1": True, "robot_2": True} and trunc == {"robot_1": False, "robot_2": False}
    assert env.agents == [] and set(obs) == set(infos) == {"robot_1", "robot_2"}
    with pytest.raises(RuntimeError, match="reset"):
        step(env, STOP, STOP)


def test_step_limit_truncates():
    env = gridworld_v0.parallel_env(max_cycles=3)
    env.reset()
    for _ in range(2):
        _, _, term, trunc, _ = step(env, STOP, STOP)
        assert not any(term.values()) and not any(trunc.values())
    _, _, term, trunc, _ = step(env, STOP, STOP)
    assert term == {"robot_1": False, "robot_2": False} and trunc == {"robot_1": True, "robot_2": True}
    assert env.agents == []
    assert gridworld_v0.parallel_env().max_cycles == 50
    assert gridworld_v0.parallel_env("map2").max_cycles == 100


def test_max_steps_is_an_alias_of_max_cycles():
    env = gridworld_v0.parallel_env(max_steps=3)
    assert env.max_cycles == env.max_steps == 3
    assert gridworld_v0.parallel_env(max_cycles=3, max_steps=3).max_steps == 3
    with pytest.raises(ValueError, match="alias"):
        gridworld_v0.parallel_env(max_cycles=3, max_steps=4)


def test_invalid_actions():
    env = gridworld_v0.parallel_env()
    env.reset()
    with pytest.raises(ValueError, match="robot_1"):
        step(env, 5, STOP)
    with pytest.raises(ValueError, match="integer"):
        step(env, 1.5, STOP)


def test_optimal_team_return():
    """Robot 1 goes first through the doorway, robot 2 waits beside its approach: 20 with no collision."""
    env = gridworld_v0.parallel_env()
    env.reset()
    plan_1 = [SOUTH, SOUTH] + [EAST] * 8 + [SOUTH, SOUTH]
    plan_2 = [WEST, WEST, WEST, SOUTH, STOP, STOP, STOP, SOUTH] + [WEST] * 5 + [SOUTH, SOUTH]
    total = 0.0
    for t in range(len(plan_2)):
        _, rew, term, _, _ = env.step({"robot_1": plan_1[t] if t < len(plan_1) else STOP, "robot_2": plan_2[t]})
        total += env.team_reward(rew)
    assert total == 20.0 and all(term.values())


# ------------------------------------------------------------------------------------------------ reset options


def test_reset_positions_are_validated():
    env = gridworld_v0.parallel_env()
    env.reset(options=placed(robot_2=(2, 2)))
    assert env.positions == {"robot_1": (1, 1), "robot_2": (2, 2)}
    with pytest.raises(ValueError, match="not a floor cell"):
        env.reset(options=placed(robot_1=(0, 0)))
    with pytest.raises(ValueError, match="not a floor cell"):
        env.reset(options=placed(robot_1=(7, 1)))
    with pytest.raises(ValueError, match="one cell"):
        env.reset(options=placed(robot_1=(2, 2), robot_2=(2, 2)))
    with pytest.raises(ValueError, match="another robot"):
        env.reset(options=placed(robot_2=(1, 1)))
    with pytest.raises(ValueError, match="its goal"):
        env.reset(options=placed(robot_1=(5, 9)))
    with pytest.raises(KeyError, match="robot_3"):
        env.reset(options=placed(robot_3=(2, 2)))
    with pytest.raises(ValueError, match="pair of integers"):
        env.reset(options=placed(robot_1=(2.0, 2)))


# ------------------------------------------------------------------------------------------------ local view


@pytest.mark.parametrize("map_name", MAPS)
@pytest.mark.parametrize("robot", ["robot_1", "robot_2"])
def test_local_view_is_the_source_task_observation(map_name, robot):
    team = gridworld_v0.parallel_env(map_name=map_name)
    sources = [
        SingleAgentEnv(gridworld_v0.parallel_env(map_name=map_name, robots=(robot,))),
        gym.make(SOURCE_IDS[(map_name, robot)]),
    ]
    other = "robot_2" if robot == "robot_1" else "robot_1"
    floor = [tuple(c) for c in np.argwhere(~team.layout.walls)]
    rng = np.random.default_rng(0)
    checked_steps = 0
    for _ in range(40):
        mine, theirs = (floor[i] for i in rng.choice(len(floor), size=2, replace=False))
        if mine == team.layout.goals[robot] or theirs == team.layout.goals[other]:
            continue
        action, other_action = (int(a) for a in rng.integers(5, size=2))
        _, infos = team.reset(options=placed(**{robot: mine, other: theirs}))
        _, rew, _, _, infos_after = team.step({robot: action, other: other_action})
        for source in sources:
            obs, _ = source.reset(options=placed(**{robot: mine}))
            assert source.observation_space.contains(obs)
            np.testing.assert_array_equal(obs, infos[robot]["local_obs"])
            if abs(mine[0] - theirs[0]) + abs(mine[1] - theirs[1]) <= 2:
                continue  # the other robot may get in the way: the worlds differ here, by design
            obs, source_rew, _, _, _ = source.step(action)
            np.testing.assert_array_equal(obs, infos_after[robot]["local_obs"])
            assert source_rew == rew[robot]
            checked_steps += 1
    assert checked_steps > 20


# ------------------------------------------------------------------------------------------------ source tasks


@pytest.mark.parametrize("env_id", sorted(SOURCE_IDS.values()))
def test_source_task_env_checkers(env_id, check_small_image_env):
    for checker in (gym_check_env, sb3_check_env):
        env = gym.make(env_id).unwrapped
        check_small_image_env(checker, env)
    env = gym.make(env_id, random_starts=True).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env)
    assert not caught, [str(w.message) for w in caught]


# ------------------------------------------------------------------------------------------------ layouts

GOOD = """
    #######
    #1.#.2#
    #..D..#
    #b.#.a#
    #######
"""


def test_custom_layout_and_default_step_limit():
    env = gridworld_v0.parallel_env(layout=GOOD, render_mode="ansi")
    env.reset()
    assert env.layout.shape == (5, 7) and env.doorways == ((2, 3),)
    assert env.map_name is None
    # Longest BFS distance from a floor cell to a goal is 6 ((1, 1) -> (3, 5)).
    assert env.max_cycles == 24
    assert gridworld_v0.parallel_env(layout=GOOD, max_cycles=7).max_cycles == 7
    # Outside the layout counts as wall: no border needed.
    open_layout = "1..D..2\nb..#..a"
    env = gridworld_v0.parallel_env(layout=open_layout)
    env.reset()
    _, rew, _, _, _ = step(env, NORTH, EAST)
    assert env.positions == {"robot_1": (0, 0), "robot_2": (0, 6)} and rew == {"robot_1": 0.0, "robot_2": 0.0}
    # One robot needs only its own start and goal.
    gridworld_v0.parallel_env(layout="1.a", robots=("robot_1",)).reset()


@pytest.mark.parametrize(
    "layout, message",
    [
        ("#####\n#1.a#\n#2.b##\n#####", "ragged rows, row 2 has 6"),
        ("#####\n#1xa#\n#2.b#\n#####", "unknown character 'x' at row 1, column 2"),
        ("#####\n#..a#\n#2.b#\n#####", "missing start '1' of robot_1"),
        ("#####\n#1..#\n#2.b#\n#####", "missing goal 'a' of robot_1"),
        ("#####\n#1.a#\n#2.2#\n#b..#\n#####", "duplicated start '2' of robot_2"),
        ("#####\n#1#a#\n#2#b#\n#####", "no path from the start (1, 1) of robot_1"),
        ("", "empty"),
    ],
)
def test_invalid_layouts(layout, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        gridworld_v0.parallel_env(layout=layout)


def test_invalid_constructor_arguments():
    with pytest.raises(ValueError, match="map3"):
        gridworld_v0.parallel_env(map_name="map3")
    with pytest.raises(ValueError, match="robots"):
        gridworld_v0.parallel_env(robots=("robot_3",))
    with pytest.raises(ValueError, match="robots"):
        gridworld_v0.parallel_env(robots=())
    with pytest.raises(ValueError, match="render_mode"):
        gridworld_v0.parallel_env(render_mode="rgb")
    with pytest.raises(ValueError, match="max_cycles"):
        gridworld_v0.parallel_env(max_cycles=0)


# ------------------------------------------------------------------------------------------------ BFS


def test_bfs_distances():
    assert gridworld_v0.shortest_path_length("map1", (1, 1), (5, 9)) == 12
    assert gridworld_v0.shortest_path_length("map2", (1, 13), (7, 1)) == 18
    assert gridworld_v0.shortest_path_length(GOOD, (1, 1), (1, 5)) == 6
    env = gridworld_v0.parallel_env()
    assert gridworld_v0.shortest_path_length(env, (1, 1), (1, 1)) == 0
    with pytest.raises(ValueError, match="not a floor cell"):
        gridworld_v0.shortest_path_length(env, (0, 0), (1, 1))
    with pytest.raises(ValueError, match="no path"):
        gridworld_v0.shortest_path_length("1#a", (0, 0), (0, 2))
    dist = env.goal_distances("robot_1")
    assert dist[5, 9] == 0 and dist[1, 1] == 12 and dist[0, 0] == -1 and dist[DOOR] == 6
    assert env.distance("robot_2", (1, 9)) == 12 and env.distance("robot_2", (0, 0)) == -1
    np.testing.assert_array_equal(dist, gridworld_v0.bfs_distances("map1", (5, 9)))
    # Every floor cell but the goal has a neighbour one step closer: a greedy walk on dist is a shortest path.
    for row, col in np.argwhere(dist > 0):
        neighbours = [dist[row + dr, col + dc] for dr, dc in gridworld_v0.MOVES[:4]]
        assert dist[row, col] - 1 in neighbours


# ------------------------------------------------------------------------------------------------ render, speed


def test_render():
    env = gridworld_v0.parallel_env(render_mode="rgb_array")
    env.reset(options=placed(robot_1=(3, 4)))
    image = env.render()
    assert image.shape == (7 * 16, 11 * 16, 3) and image.dtype == np.uint8
    red, green = gridworld_v0._COLOURS["robot_1"], gridworld_v0._COLOURS["robot_2"]
    assert (image[3 * 16 + 8, 4 * 16 + 8] == red).all() and (image[1 * 16 + 8, 9 * 16 + 8] == green).all()
    env.step({"robot_1": EAST, "robot_2": STOP})
    assert (env.render()[3 * 16 + 8, 5 * 16 + 8] == red).all()

    env = gridworld_v0.parallel_env(render_mode="ansi")
    env.reset(options=placed(robot_1=DOOR))
    board = env.render()
    assert isinstance(board, str)
    rows = board.splitlines()
    assert len(rows) == 7 and rows[3][5] == "1" and rows[1][9] == "2" and rows[5][9] == "a" and rows[5][1] == "b"
    assert board.count("1") == 1 and board.count("2") == 1
    with pytest.warns(UserWarning, match="render mode"):
        assert gridworld_v0.parallel_env().render() is None


def test_human_render_shows_the_rgb_frame_scaled_up():
    human, rgb = (gridworld_v0.parallel_env(render_mode=mode) for mode in ("human", "rgb_array"))
    for env in (human, rgb):
        env.reset(options=placed(robot_1=(3, 4)))
        env.step({"robot_1": EAST, "robot_2": STOP})
    # The step drew the frame: a whole factor 4 brings map1's 176 x 112 pixels near the 800 pixel window.
    window = pygame.display.get_surface()
    assert window.get_size() == (4 * 11 * 16, 4 * 7 * 16)
    np.testing.assert_array_equal(pygame.surfarray.array3d(window).transpose(1, 0, 2)[::4, ::4], rgb.render())
    assert human.render() is None
    human.close()
    assert not pygame.display.get_init()


@pytest.mark.slow  # a steps/s figure measures the machine as much as the code: run by hand, beside BENCHMARKS.md
def test_bare_env_speed():
    env = gridworld_v0.parallel_env(map_name="map2", random_starts=True)
    env.reset(seed=0)
    actions = [{"robot_1": a, "robot_2": b} for a, b in np.random.default_rng(0).integers(5, size=(5000, 2)).tolist()]
    best = 0.0
    for _ in range(3):
        start = time.perf_counter()
        for joint_action in actions:
            env.step(joint_action)
            if not env.agents:
                env.reset()
        best = max(best, len(actions) / (time.perf_counter() - start))
    assert best >= 20_000, f"{best:.0f} steps/s"
