"""Tests of the Pac-Man task (``sb3_nsr.envs.pacman_v0``): ghosts learn to catch Pac-Man."""

from __future__ import annotations

import os

# Before pygame is imported: the "human" render mode (which the env checkers try) then needs no display.
os.environ["SDL_VIDEODRIVER"] = "dummy"

import gymnasium as gym
import numpy as np
import pygame
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_nsr  # noqa: F401  (registers the ids)
from sb3_nsr.envs import pacman_player, pacman_v0
from sb3_nsr.envs.opponents import GreedyQPolicy
from sb3_nsr.envs.pacman_v0 import EAST, NORTH, SOUTH, STOP, WEST
from wrappers import SingleAgentEnv

# maze1 (13 x 19): Pac-Man starts at (9, 9), ghost_0 at (7, 1), ghost_1 at (7, 17).
H, W = 13, 19


def fixed(action: int):
    """A Pac-Man policy that always plays ``action`` (a deterministic Pac-Man for hand-built situations)."""

    def policy(observation: np.ndarray, rng: np.random.Generator) -> int:
        return action

    return policy


def det_env(action: int = STOP, **kwargs) -> pacman_v0.PacManEnv:
    return pacman_v0.parallel_env(pacman_policy=fixed(action), pacman_speed=1.0, **kwargs)


def where(channel: np.ndarray) -> list[list[int]]:
    return np.argwhere(channel).tolist()


# ------------------------------------------------------------------------------------------------ API


@pytest.mark.parametrize("num_ghosts", [1, 2])
@pytest.mark.parametrize("maze", ["maze1", "maze2"])
def test_parallel_api(num_ghosts, maze):
    # The shipped DQN Pac-Man plays maze1 only; maze2 uses the scripted one.
    pacman_policy = "dqn" if maze == "maze1" else "scripted"
    parallel_api_test(pacman_v0.parallel_env(maze=maze, num_ghosts=num_ghosts, pacman_policy=pacman_policy), num_cycles=1000)
    # Long episodes with a Pac-Man that rarely gets caught, so the 1000 cycles are really run.
    long = pacman_v0.parallel_env(maze=maze, num_ghosts=num_ghosts, max_cycles=1000, pacman_policy="random")
    parallel_api_test(long, num_cycles=1000)


@pytest.mark.parametrize("num_ghosts", [1, 2])
@pytest.mark.parametrize("pacman_policy", ["scripted", "random"])
def test_parallel_seed(num_ghosts, pacman_policy):
    parallel_seed_test(lambda: pacman_v0.parallel_env(num_ghosts=num_ghosts, pacman_policy=pacman_policy))


def test_seeded_episodes_repeat_and_differ():
    def trajectory(seed):
        env = pacman_v0.parallel_env()
        env.reset(seed=seed)
        rng = np.random.default_rng(0)
        cells = []
        for _ in range(300):
            if not env.agents:
                env.reset()
            env.step({a: int(rng.integers(5)) for a in env.agents})
            cells.append((env._pac, *env._ghosts))
        return cells

    assert trajectory(1) == trajectory(1)
    assert trajectory(1) != trajectory(2)


def test_spaces_and_observations():
    env = pacman_v0.parallel_env()
    assert env.possible_agents == ["ghost_0", "ghost_1"]
    obs, infos = env.reset(seed=0)
    assert env.observation_space("ghost_0") == gym.spaces.Box(0, 255, (5, H, W), np.uint8)
    assert env.local_observation_space("ghost_1") == gym.spaces.Box(0, 255, (4, H, W), np.uint8)
    assert env.state_space == gym.spaces.Box(0, 255, (5, H, W), np.uint8)
    assert env.pacman_observation_space == gym.spaces.Box(0, 255, (4, H, W), np.uint8)
    assert env.action_space("ghost_0") == gym.spaces.Discrete(5)
    walls = np.array([[ch == "#" for ch in line] for line in pacman_v0.MAZES["maze1"].split("\n")])
    o0, o1 = obs["ghost_0"], obs["ghost_1"]
    assert set(np.unique(o0)) == {0, 255}
    np.testing.assert_array_equal(o0[0] == 255, walls)
    pellets = o0[1] == 255
    assert not (pellets & walls).any() and pellets.sum() == 121 and not pellets[9, 9]
    assert where(o0[2]) == [[9, 9]]
    assert where(o0[3]) == [[7, 1]] and where(o0[4]) == [[7, 17]]
    assert where(o1[3]) == [[7, 17]] and where(o1[4]) == [[7, 1]]
    for ghost in env.agents:
        assert env.observation_space(ghost).contains(obs[ghost])
        assert env.local_observation_space(ghost).contains(infos[ghost]["local_obs"])
        np.testing.assert_array_equal(infos[ghost]["local_obs"], obs[ghost][:4])
    state = env.state()
    assert env.state_space.contains(state)
    np.testing.assert_array_equal(state[:3], o0[:3])
    assert where(state[3]) == [[7, 1]] and where(state[4]) == [[7, 17]]
    pac = env.pacman_observation()
    assert env.pacman_observation_space.contains(pac)
    np.testing.assert_array_equal(pac[:3], o0[:3])
    assert where(pac[3]) == [[7, 1], [7, 17]]
    # Alone, the other-ghosts channel is empty.
    alone = pacman_v0.parallel_env(num_ghosts=1)
    obs, _ = alone.reset(seed=0)
    assert alone.possible_agents == ["ghost_0"] and not obs["ghost_0"][4].any()
    assert alone.state_space.shape == (4, H, W)
    # Fresh arrays each step: kept observations are not overwritten.
    kept, kept_local = obs["ghost_0"], _["ghost_0"]["local_obs"]
    alone.step({"ghost_0": EAST})
    assert where(kept[3]) == [[7, 1]] and where(kept_local[3]) == [[7, 1]]


def test_ghost_starts_option():
    env = pacman_v0.parallel_env(num_ghosts=1, ghost_starts=(1,))
    obs, _ = env.reset(seed=0)
    assert where(obs["ghost_0"][3]) == [[7, 17]]
    with pytest.raises(ValueError, match="ghost_starts"):
        pacman_v0.parallel_env(num_ghosts=2, ghost_starts=(0, 2))
    # More ghosts than 'G' cells wrap around.
    env = pacman_v0.parallel_env(num_ghosts=3)
    env.reset(seed=0)
    assert [env.maze.cells[g] for g in env._ghosts] == [(7, 1), (7, 17), (7, 1)]


@pytest.mark.parametrize("num_ghosts", [1, 2])
def test_parallel_seed_with_random_starts(num_ghosts):
    parallel_seed_test(lambda: pacman_v0.parallel_env(num_ghosts=num_ghosts, pacman_policy="scripted", random_starts=True))


def test_random_starts_cover_the_floor_but_pacman_s_cell():
    env = pacman_v0.parallel_env(num_ghosts=2, random_starts=True)
    starts = []
    for seed in range(2000):
        obs, _ = env.reset(seed=seed)
        starts += [env.maze.cells[g] for g in env._ghosts]
        assert where(obs["ghost_0"][3]) == [list(env.maze.cells[env._ghosts[0]])]
    n_floor = len(env.maze.cells)
    assert (9, 9) not in starts
    assert len(set(starts)) == n_floor - 1  # 4,000 draws over 123 cells miss one with odds of about 1e-12
    env.reset(seed=3)
    first = list(env._ghosts)
    env.reset(seed=3)
    assert env._ghosts == first
    env.reset(seed=3, options={"ghosts": [(7, 1), (1, 1)]})
    assert [env.maze.cells[g] for g in env._ghosts] == [(7, 1), (1, 1)]


def test_random_starts_option_for_one_episode():
    env = pacman_v0.parallel_env(num_ghosts=1)
    drawn = set()
    for seed in range(20):
        env.reset(seed=seed, options={"random_starts": True})
        drawn.add(env._ghosts[0])
        env.reset(seed=seed)
        assert env.maze.cells[env._ghosts[0]] == (7, 1)
    assert len(drawn) > 10


# ------------------------------------------------------------------------------------------------ rewards


def test_step_penalty_and_ghosts_overlap():
    env = det_env()
    env.reset(seed=0, options={"ghosts": [(7, 1), (7, 2)]})
    _, rew, term, trunc, _ = env.step({"ghost_0": EAST, "ghost_1": STOP})
    assert rew == {"ghost_0": -1.0, "ghost_1": -1.0}
    assert env.team_reward(rew) == -1.0
    assert not any(term.values()) and not any(trunc.values())
    assert env._ghosts[0] == env._ghosts[1]  # ghosts share a cell freely
    # Moving into a wall: stay.
    before = list(env._ghosts)
    env.step({"ghost_0": NORTH, "ghost_1": SOUTH})
    assert env._ghosts == before


@pytest.mark.parametrize(
    "pacman, ghost, ghost_action, pacman_action",
    [
        ((9, 9), (9, 8), EAST, STOP),  # the ghost lands on Pac-Man
        ((9, 9), (9, 8), STOP, WEST),  # Pac-Man walks into the ghost
        ((9, 9), (9, 8), EAST, WEST),  # they swap cells
        ((9, 9), (9, 10), WEST, EAST),  # they swap cells, from the other side
        ((7, 9), (6, 9), SOUTH, NORTH),  # they swap cells, vertically
        ((7, 9), (6, 9), SOUTH, SOUTH),  # Pac-Man flees into a wall, the ghost lands on it
    ],
)
@pytest.mark.parametrize("capturer", [0, 1])
def test_capture_rewards_every_ghost_and_terminates(pacman, ghost, ghost_action, pacman_action, capturer):
    env = det_env(pacman_action)
    far = (1, 1)
    ghosts = [ghost, far] if capturer == 0 else [far, ghost]
    env.reset(seed=0, options={"pacman": pacman, "ghosts": ghosts})
    actions = {f"ghost_{capturer}": ghost_action, f"ghost_{1 - capturer}": STOP}
    obs, rew, term, trunc, infos = env.step(actions)
    assert rew == {"ghost_0": 10.0, "ghost_1": 10.0}
    assert env.team_reward(rew) == 10.0
    assert term == {"ghost_0": True, "ghost_1": True}
    assert trunc == {"ghost_0": False, "ghost_1": False}
    assert env.agents == []
    assert set(obs) == set(infos) == {"ghost_0", "ghost_1"}
    with pytest.raises(RuntimeError):
        env.step(actions)


def test_following_is_not_a_capture():
    env = det_env(EAST)
    env.reset(seed=0, options={"ghosts": [(9, 7), (1, 1)]})
    _, rew, term, _, _ = env.step({"ghost_0": EAST, "ghost_1": STOP})
    assert rew["ghost_0"] == -1.0 and not term["ghost_0"]
    assert env.maze.cells[env._pac] == (9, 10) and env.maze.cells[env._ghosts[0]] == (9, 8)


def test_step_limit_truncates_not_terminates():
    env = det_env(max_cycles=3)
    env.reset(seed=0)
    for _ in range(2):
        _, rew, term, trunc, _ = env.step({"ghost_0": STOP, "ghost_1": STOP})
        assert not any(trunc.values()) and env.agents
    _, rew, term, trunc, _ = env.step({"ghost_0": STOP, "ghost_1": STOP})
    assert rew == {"ghost_0": -1.0, "ghost_1": -1.0}
    assert trunc == {"ghost_0": True, "ghost_1": True}
    assert term == {"ghost_0": False, "ghost_1": False}
    assert env.agents == []
    # A capture on the last step is a termination.
    env.reset(seed=0, options={"ghosts": [(7, 1), (9, 7)]})
    env.step({"ghost_0": STOP, "ghost_1": STOP})
    _, rew, term, trunc, _ = env.step({"ghost_0": STOP, "ghost_1": EAST})
    assert rew["ghost_0"] == -1.0 and not term["ghost_0"] and not trunc["ghost_0"]
    _, rew, term, trunc, _ = env.step({"ghost_0": STOP, "ghost_1": EAST})
    assert rew["ghost_0"] == 10.0 and term["ghost_0"] and not trunc["ghost_0"]


def test_max_steps_is_an_alias_of_max_cycles():
    env = pacman_v0.parallel_env(max_steps=3)
    assert env.max_cycles == env.max_steps == 3
    assert pacman_v0.parallel_env().max_steps == 100
    assert player(max_steps=3).world.max_cycles == 3
    assert pacman_v0.parallel_env(max_cycles=3, max_steps=3).max_cycles == 3
    with pytest.raises(ValueError, match="alias"):
        pacman_v0.parallel_env(max_cycles=3, max_steps=4)
    with pytest.raises(ValueError, match="alias"):
        player(max_cycles=3, max_steps=4)


def test_pellets_are_eaten_and_respawn():
    env = det_env(EAST)
    obs, _ = env.reset(seed=0)
    assert obs["ghost_0"][1, 9, 10] == 255
    obs, rew, _, _, _ = env.step({"ghost_0": STOP, "ghost_1": STOP})
    assert rew["ghost_0"] == -1.0  # eating is no business of the ghosts' rewards
    assert obs["ghost_0"][1, 9, 10] == 0 and obs["ghost_1"][1, 9, 10] == 0
    assert where(obs["ghost_0"][2]) == [[9, 10]]
    assert obs["ghost_0"][1].sum() // 255 == 120
    # Custom pellet set: eating the last pellet brings every pellet back except under Pac-Man.
    obs, _ = env.reset(seed=0, options={"pellets": [(9, 10), (9, 11)]})
    assert where(obs["ghost_0"][1]) == [[9, 10], [9, 11]]
    obs, _, _, _, _ = env.step({"ghost_0": STOP, "ghost_1": STOP})
    assert where(obs["ghost_0"][1]) == [[9, 11]]
    obs, _, _, _, _ = env.step({"ghost_0": STOP, "ghost_1": STOP})
    assert obs["ghost_0"][1].sum() // 255 == 120 and obs["ghost_0"][1, 9, 11] == 0
    # A boolean mask works too.
    mask = np.zeros((H, W), dtype=bool)
    mask[1, 1:4] = True
    obs, _ = env.reset(seed=0, options={"pellets": mask})
    assert where(obs["ghost_0"][1]) == [[1, 1], [1, 2], [1, 3]]


def test_bad_actions_and_options():
    env = pacman_v0.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="ghost_1"):
        env.step({"ghost_0": STOP})
    with pytest.raises(ValueError, match="ghost_0"):
        env.step({"ghost_0": 5, "ghost_1": STOP})
    with pytest.raises(ValueError, match="floor"):
        env.reset(options={"pacman": (0, 0)})
    with pytest.raises(ValueError, match="2"):
        env.reset(options={"ghosts": [(1, 1)]})
    with pytest.raises(ValueError):
        pacman_v0.parallel_env(pacman_policy="clever")
    with pytest.raises(ValueError):
        pacman_v0.parallel_env(maze="maze9")


# ------------------------------------------------------------------------------------------------ local view


def random_situation(env, rng):
    cells = env.maze.cells
    pick = rng.choice(len(cells), size=3, replace=False)
    pellets = [cells[i] for i in np.flatnonzero(rng.random(len(cells)) < 0.5)]
    return cells[pick[0]], [cells[pick[1]], cells[pick[2]]], pellets


@pytest.mark.parametrize("pacman_action", [STOP, EAST, NORTH])
def test_local_view_equals_source_observation(pacman_action):
    team = det_env(pacman_action)
    source = SingleAgentEnv(det_env(pacman_action, num_ghosts=1))
    assert source.observation_space == team.local_observation_space("ghost_0")
    assert source.observation_space == team.local_observation_space("ghost_1")
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(40):
        pac, ghosts, pellets = random_situation(team, rng)
        _, infos = team.reset(seed=1, options={"pacman": pac, "ghosts": ghosts, "pellets": pellets})
        actions = {ghost: int(rng.integers(5)) for ghost in team.possible_agents}
        _, rew, _, _, infos_after = team.step(actions)
        for i, ghost in enumerate(team.possible_agents):
            obs, _ = source.reset(seed=1, options={"pacman": pac, "ghosts": [ghosts[i]], "pellets": pellets})
            assert source.observation_space.contains(obs)
            np.testing.assert_array_equal(obs, infos[ghost]["local_obs"])
            obs, source_rew, source_term, _, _ = source.step(actions[ghost])
            np.testing.assert_array_equal(obs, infos_after[ghost]["local_obs"])
            if source_term:  # this ghost's own capture: the team gets it too
                assert rew[ghost] == source_rew == 10.0
            checked += 1
    assert checked == 80


def test_local_view_along_an_episode_with_the_default_env():
    """In the default env, each ghost's local view is its observation minus the other-ghosts channel."""
    env = pacman_v0.parallel_env()
    obs, infos = env.reset(seed=3)
    rng = np.random.default_rng(3)
    while env.agents:
        for ghost in env.agents:
            np.testing.assert_array_equal(infos[ghost]["local_obs"], obs[ghost][:4])
        obs, _, _, _, infos = env.step({a: int(rng.integers(5)) for a in env.agents})


# ------------------------------------------------------------------------------------------------ Pac-Man


def test_scripted_pacman_eats_pellets_when_no_ghost_is_near():
    env = pacman_v0.parallel_env(pacman_policy="scripted", pacman_epsilon=0.0, pacman_speed=1.0)
    for seed in range(5):
        obs, _ = env.reset(seed=seed, options={"ghosts": [(1, 1), (1, 17)]})
        counts = [obs["ghost_0"][1].sum() // 255]
        for _ in range(10):
            obs, _, _, _, _ = env.step({"ghost_0": STOP, "ghost_1": STOP})
            counts.append(obs["ghost_0"][1].sum() // 255)
        # It walks shortest paths to the nearest pellet: from (9, 9) one pellet a step for a while.
        assert counts[-1] <= counts[0] - 8, counts


@pytest.mark.parametrize("pacman, ghost", [((9, 9), (9, 8)), ((9, 9), (9, 10)), ((7, 9), (6, 9)), ((3, 5), (3, 4))])
def test_scripted_pacman_moves_away_from_an_adjacent_ghost(pacman, ghost):
    env = pacman_v0.parallel_env(num_ghosts=1, pacman_policy="scripted", pacman_epsilon=0.0, pacman_speed=1.0)
    dist, index = env.maze.dist, env.maze.index
    for seed in range(10):
        env.reset(seed=seed, options={"pacman": pacman, "ghosts": [ghost]})
        before = dist[index[pacman], index[ghost]]
        env.step({"ghost_0": STOP})
        assert dist[env._pac, index[ghost]] > before


def test_pacman_speed_and_random_policy():
    env = pacman_v0.parallel_env(pacman_policy="random", pacman_speed=0.0)
    env.reset(seed=0)
    for _ in range(20):
        env.step({"ghost_0": STOP, "ghost_1": STOP})
        assert env.maze.cells[env._pac] == (9, 9)
    env = pacman_v0.parallel_env(pacman_policy="random", pacman_speed=1.0, max_cycles=1000)
    env.reset(seed=0)
    seen = set()
    for _ in range(200):
        env.step({"ghost_0": STOP, "ghost_1": STOP})
        seen.add(env._pac)
    assert len(seen) > 5


def test_callable_pacman_policy_gets_its_observation():
    calls = []

    def policy(observation, rng):
        calls.append(observation)
        assert isinstance(rng, np.random.Generator)
        return WEST

    env = pacman_v0.parallel_env(pacman_policy=policy, pacman_speed=1.0)
    env.reset(seed=0)
    env.step({"ghost_0": STOP, "ghost_1": STOP})
    assert len(calls) == 1 and env.pacman_observation_space.contains(calls[0])
    assert where(calls[0][2]) == [[9, 9]] and where(calls[0][3]) == [[7, 1], [7, 17]]
    assert env.maze.cells[env._pac] == (9, 8)
    env = pacman_v0.parallel_env(pacman_policy=lambda obs, rng: 7, pacman_speed=1.0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="pacman_policy"):
        env.step({"ghost_0": STOP, "ghost_1": STOP})


def test_one_chasing_ghost_catches_pacman_often():
    """The source task is learnable: a ghost chasing along shortest paths catches the default Pac-Man."""
    env = pacman_v0.parallel_env(num_ghosts=1)
    dist, nxt = env.maze.dist, env.maze.next_cell
    captures = 0
    for seed in range(20):
        env.reset(seed=seed)
        while env.agents:
            action = int(np.argmin(dist[nxt[env._ghosts[0]], env._pac]))
            _, _, term, _, _ = env.step({"ghost_0": action})
        captures += term["ghost_0"]
    assert captures >= 15


# ------------------------------------------------------------------------------------------------ source task


@pytest.mark.parametrize("render_mode", [None, "rgb_array", "ansi"])
def test_source_task_env_checkers(render_mode, check_small_image_env):
    # gym.make gives the env a spec, which Gymnasium's checker needs to try the other render modes.
    for checker in (gym_check_env, sb3_check_env):
        env = gym.make("PacManSingleGhost-v0", render_mode=render_mode).unwrapped
        assert isinstance(env, SingleAgentEnv)
        check_small_image_env(checker, env)
    env = SingleAgentEnv(pacman_v0.parallel_env(num_ghosts=1, render_mode=render_mode))
    check_small_image_env(sb3_check_env, env)


def test_team_id_builds():
    env = gym.make("PacMan-v0")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert reward == -1.0 or reward == 10.0


# ------------------------------------------------------------------------------------------------ layouts and rendering

GOOD = """
#########
#G..#..P#
#.#...#.#
#...#..G#
#########
"""


def test_shipped_pacman_is_the_default_and_refuses_other_mazes():
    assert isinstance(pacman_v0.parallel_env().pacman_policy, GreedyQPolicy)
    with pytest.raises(ValueError, match=r"pacman_policy='dqn': the policy at .* other observations than this task's \(4, 11, 15\)"):
        pacman_v0.parallel_env(maze="maze2")


def test_custom_layout():
    env = pacman_v0.parallel_env(layout=GOOD, pacman_policy="scripted", render_mode="ansi")
    obs, _ = env.reset(seed=0)
    assert env.observation_space("ghost_0").shape == (5, 5, 9)
    assert where(obs["ghost_0"][2]) == [[1, 7]] and where(obs["ghost_1"][3]) == [[3, 7]]
    assert obs["ghost_0"][1].sum() // 255 == GOOD.count(".")
    parallel_api_test(env, num_cycles=200)
    # Indented layouts are dedented.
    indented = pacman_v0.parallel_env(layout="\n".join("    " + line for line in GOOD.split("\n")), pacman_policy="scripted")
    np.testing.assert_array_equal(indented.reset(seed=0)[0]["ghost_0"], obs["ghost_0"])


@pytest.mark.parametrize(
    "layout, message",
    [
        ("#####\n#P.G#\n####\n", "same width"),
        ("#####\n#P.X#\n#####\n", "unknown character"),
        ("#####\n#..G#\n#####\n", "Pac-Man start"),
        ("#####\n#PP.G#\n######\n", "same width"),
        ("######\n#PP.G#\n######\n", "exactly one"),
        ("#####\n#P..#\n#####\n", "ghost start"),
        ("#####\n#P#G#\n#####\n", "connected"),
        ("", "empty"),
    ],
)
def test_bad_layouts(layout, message):
    with pytest.raises(ValueError, match=message):
        pacman_v0.parallel_env(layout=layout)


def test_render_modes():
    env = pacman_v0.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    cs = env.CELL_PIXELS
    assert img.shape == (H * cs, W * cs, 3) and img.dtype == np.uint8
    assert tuple(img[9 * cs + cs // 2, 9 * cs + cs // 2]) == (255, 255, 0)  # Pac-Man
    assert tuple(img[0, 0]) == (33, 33, 222)  # a wall
    env = pacman_v0.parallel_env(render_mode="ansi")
    env.reset(seed=0, options={"ghosts": [(9, 8), (9, 8)]})
    text = env.render()
    lines = text.splitlines()
    assert len(lines) == H and all(len(line) == W for line in lines)
    assert lines[9][9] == "P" and lines[9][8] == "0" and lines[0] == "#" * W
    env.reset(seed=0, options={"ghosts": [(9, 9), (1, 1)]})
    assert env.render().splitlines()[9][9] == "X"
    with pytest.raises(ValueError):
        pacman_v0.parallel_env(render_mode="rgb")


def test_human_render_shows_the_rgb_image_scaled_up():
    human, rgb = (pacman_v0.parallel_env(render_mode=mode) for mode in ("human", "rgb_array"))
    for env in (human, rgb):
        env.reset(seed=0)
        env.step({"ghost_0": EAST, "ghost_1": WEST})
    # The step drew the image: a whole factor 5 brings maze1's 152 x 104 pixels near the 800 pixel window.
    window = pygame.display.get_surface()
    assert window.get_size() == (5 * W * 8, 5 * H * 8)
    np.testing.assert_array_equal(pygame.surfarray.array3d(window).transpose(1, 0, 2)[::5, ::5], rgb.render())
    assert human.render() is None
    human.close()
    assert not pygame.display.get_init()


# ------------------------------------------------------------------------------------------------ Pac-Man's task


def cell(env, rc):
    return int(env.maze.index[rc])


def ghost_actions(maze_env, ghost, pacman, epsilon, seeds=range(50)):
    return {
        pacman_player.scripted_ghost_action(
            maze_env.maze, cell(maze_env, ghost), cell(maze_env, pacman), epsilon, np.random.default_rng(s).random
        )
        for s in seeds
    }


def test_scripted_ghost_steps_along_a_shortest_path():
    env = pacman_v0.parallel_env()
    # Along the corridor of row 3: only East shortens the way.
    assert ghost_actions(env, (3, 1), (3, 5), 0.0) == {EAST}
    # From the top-left corner to (3, 5) South and East are both 6 moves: ties are broken at random.
    assert ghost_actions(env, (1, 1), (3, 5), 0.0) == {SOUTH, EAST}
    # Every chosen move brings the ghost one step closer, wherever the two are.
    dist, nxt = env.maze.dist, env.maze.next_cell
    rng = np.random.default_rng(0)
    for _ in range(200):
        g, p = rng.choice(len(env.maze.cells), size=2, replace=False)
        a = pacman_player.scripted_ghost_action(env.maze, int(g), int(p), 0.0, rng.random)
        assert dist[nxt[g, a], p] == dist[g, p] - 1
    # epsilon = 1: uniformly random actions, Stop included.
    assert ghost_actions(env, (3, 1), (3, 5), 1.0, seeds=range(200)) == {NORTH, SOUTH, EAST, WEST, STOP}


def player(**kwargs) -> pacman_player.PacManPlayerEnv:
    return pacman_player.PacManPlayerEnv(**kwargs)


@pytest.mark.parametrize("render_mode", [None, "rgb_array", "ansi"])
def test_player_env_checkers(render_mode, check_small_image_env):
    for checker in (gym_check_env, sb3_check_env):
        env = gym.make("PacManPlayer-v0", render_mode=render_mode).unwrapped
        assert isinstance(env, pacman_player.PacManPlayerEnv)
        check_small_image_env(checker, env)


def test_player_spaces_and_dynamics_of_the_team_task():
    env = player()
    team = pacman_v0.parallel_env()
    assert env.observation_space == team.pacman_observation_space == gym.spaces.Box(0, 255, (4, H, W), np.uint8)
    assert env.action_space == gym.spaces.Discrete(5)
    assert env.world.possible_agents == ["ghost_0", "ghost_1"]
    # Same slowness and step limit as the team task.
    assert env.world.pacman_speed == team.pacman_speed and env.world.max_cycles == team.max_cycles
    obs, info = env.reset(seed=0)
    assert info == {"pellets_eaten": 0}
    team.reset(seed=0)
    np.testing.assert_array_equal(obs, team.pacman_observation())
    assert where(obs[2]) == [[9, 9]] and where(obs[3]) == [[7, 1], [7, 17]]
    assert player(num_ghosts=1).reset(seed=0)[0][3].sum() // 255 == 1
    with pytest.raises(ValueError, match="ghost_epsilon"):
        player(ghost_epsilon=1.5)
    with pytest.raises(ValueError):
        env.step(5)


def test_player_eating_a_pellet_gives_one():
    env = player(pacman_speed=1.0, ghost_epsilon=0.0)
    obs, _ = env.reset(seed=0, options={"ghosts": [(1, 1), (1, 17)]})
    assert obs[1, 9, 10] == 255
    obs, reward, term, trunc, info = env.step(EAST)
    assert reward == 1.0 and not term and not trunc and info["pellets_eaten"] == 1
    assert obs[1, 9, 10] == 0 and where(obs[2]) == [[9, 10]]
    obs, reward, _, _, info = env.step(WEST)  # back onto the empty start cell
    assert reward == 0.0 and info["pellets_eaten"] == 1
    # Slow Pac-Man: with pacman_speed 0 it never moves, so it never eats.
    env = player(pacman_speed=0.0)
    env.reset(seed=0, options={"ghosts": [(1, 1), (1, 17)]})
    assert env.step(EAST)[1] == 0.0 and env.world.maze.cells[env.world._pac] == (9, 9)


def test_player_caught_gives_minus_ten_and_terminates():
    env = player(pacman_speed=1.0, ghost_epsilon=0.0)
    env.reset(seed=0, options={"pacman": (9, 9), "ghosts": [(9, 8), (1, 1)], "pellets": []})
    _, reward, term, trunc, _ = env.step(STOP)  # ghost_0 chases East onto Pac-Man
    assert reward == -10.0 and term and not trunc
    with pytest.raises(RuntimeError):
        env.step(STOP)
    # A pellet eaten on the step of the capture still counts: 1 - 10.
    env.reset(seed=0, options={"pacman": (9, 9), "ghosts": [(9, 8), (1, 1)], "pellets": [(9, 8)]})
    _, reward, term, _, info = env.step(WEST)  # Pac-Man and ghost_0 swap cells
    assert reward == -9.0 and term and info["pellets_eaten"] == 1


def test_player_step_limit_truncates():
    env = player(max_cycles=3, pacman_speed=1.0)
    env.reset(seed=0, options={"ghosts": [(1, 1), (1, 17)], "pellets": []})
    for _ in range(2):
        _, reward, term, trunc, _ = env.step(STOP)
        assert reward == 0.0 and not term and not trunc
    _, reward, term, trunc, _ = env.step(STOP)
    assert reward == 0.0 and not term and trunc


def test_player_same_seed_same_episode():
    def episode(seed):
        env = player()
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(300):
            obs, reward, term, trunc, _ = env.step(int(rng.integers(5)))
            out += [obs, reward, term, trunc]
            if term or trunc:
                out.append(env.reset()[0])
        return out

    def same(a, b):
        return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))

    assert same(episode(1), episode(1))
    assert not same(episode(1), episode(2))
