"""Tests of MPE predator-prey (``sb3_nsr.envs.predator_prey_v0``) and its single-adversary source task."""

from __future__ import annotations

import os

# Before pygame is imported: the "human" render mode (which the env checkers try) then needs no display.
os.environ["SDL_VIDEODRIVER"] = "dummy"

import warnings

import gymnasium as gym
import numpy as np
import pygame
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from mpe2.simple_tag import simple_tag  # simple_tag_v3 in mpe2 1.1, simple_tag_v4 in 1.2
from pettingzoo.test import parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_nsr  # noqa: F401  (registers the ids)
from sb3_nsr.envs import predator_prey_v0, prey_escape
from sb3_nsr.envs.opponents import GreedyQPolicy
from wrappers import SingleAgentEnv

ADVERSARIES = ("adversary_0", "adversary_1", "adversary_2")
FAR = np.array([[5.0, 5.0], [-5.0, 5.0], [5.0, -5.0]])  # out of everyone's reach for a few steps
OBSTACLES = np.array([[-0.6, -0.6], [0.6, -0.6]])


def still_prey(obs, rng):
    return 0


def situation(adversary_pos, prey_pos=(0.0, 0.0), adversary_vel=None, prey_vel=(0.0, 0.0)):
    adversary_pos = np.asarray(adversary_pos, dtype=float)
    return {
        "adversary_pos": adversary_pos,
        "adversary_vel": np.zeros_like(adversary_pos) if adversary_vel is None else adversary_vel,
        "prey_pos": prey_pos,
        "prey_vel": prey_vel,
        "obstacle_pos": OBSTACLES,
    }


def still(env):
    return dict.fromkeys(env.agents, 0)


# ------------------------------------------------------------------------------------------------ API


@pytest.mark.parametrize("num_adversaries", [3, 1])
def test_parallel_api(num_adversaries):
    parallel_api_test(predator_prey_v0.parallel_env(num_adversaries=num_adversaries), num_cycles=1000)
    parallel_api_test(
        predator_prey_v0.parallel_env(num_adversaries=num_adversaries, prey_policy="random"), num_cycles=1000
    )


@pytest.mark.parametrize("num_adversaries", [3, 1])
@pytest.mark.parametrize("prey_policy", ["scripted", "random"])
def test_parallel_seed(num_adversaries, prey_policy):
    parallel_seed_test(lambda: predator_prey_v0.parallel_env(num_adversaries=num_adversaries, prey_policy=prey_policy))


def test_spaces_and_state_layout():
    env = predator_prey_v0.parallel_env()
    assert env.possible_agents == list(ADVERSARIES)
    assert env.metadata["name"] == "predator_prey_v0"
    obs, infos = env.reset(seed=3, options=situation([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]], (-0.1, -0.2)))
    for agent in ADVERSARIES:
        assert env.observation_space(agent).shape == (16,)
        assert env.local_observation_space(agent).shape == (12,)
        assert obs[agent] in env.observation_space(agent)
        assert infos[agent]["local_obs"] in env.local_observation_space(agent)
        assert env.action_space(agent).n == 5
    state = env.state()
    assert state.dtype == np.float32 and state.shape == env.state_space.shape == (20,)
    np.testing.assert_allclose(state[:6], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6], rtol=1e-6)
    np.testing.assert_allclose(state[6:12], 0.0)
    np.testing.assert_allclose(state[12:14], [-0.1, -0.2], rtol=1e-6)
    np.testing.assert_allclose(state[16:], OBSTACLES.ravel(), rtol=1e-6)
    assert env.team_reward({a: -1.0 for a in ADVERSARIES}) == -1.0


def test_bad_reset_option():
    env = predator_prey_v0.parallel_env()
    with pytest.raises(ValueError, match="adversary_pos"):
        env.reset(options={"adversary_pos": [[0.0, 0.0]]})


def test_prey_starts_apart_from_adversaries():
    env = predator_prey_v0.parallel_env()
    for seed in range(200):
        env.reset(seed=seed)
        state = env.state()
        gap = state[:6].reshape(3, 2) - state[12:14]
        assert np.hypot(*gap.T).min() >= 0.5 - 1e-6


# ------------------------------------------------------------------------------------------------ mpe2 physics


def split_state(state, n):
    """``state()`` as ``(adversary_pos, adversary_vel, prey_pos, prey_vel, obstacle_pos)``."""
    adversaries, prey = state[: 4 * n].reshape(2, n, 2), state[4 * n : 4 * n + 4].reshape(2, 2)
    return adversaries[0], adversaries[1], prey[0], prey[1], state[4 * n + 4 :].reshape(-1, 2)


@pytest.mark.parametrize("num_adversaries", [3, 1])
def test_same_physics_and_observations_as_mpe2(num_adversaries):
    """Each step matches mpe2's own simple_tag stepped from the same state with the same actions."""
    n = num_adversaries
    actions_rng = np.random.default_rng(0)
    prey = {"action": 0}
    env = predator_prey_v0.parallel_env(num_adversaries=n, prey_policy=lambda obs, rng: prey["action"])
    reference = simple_tag.raw_env(num_adversaries=n, continuous_actions=False, max_cycles=10**6)
    reference.reset(seed=0)
    world = reference.world
    sizes = np.array([e.size for e in world.entities])
    env.reset(seed=1)
    contacts = 0
    for t in range(300):
        # Both worlds start each step from the state the last one reached (as float32): no drift to tolerate.
        adv_pos, adv_vel, prey_pos, prey_vel, obstacle_pos = split_state(env.state().astype(np.float64), n)
        if t % 10 == 0:  # a crowded situation now and then, so that the contact forces are exercised
            crowd = actions_rng.uniform(-0.3, 0.3, (len(sizes), 2))
            adv_pos, prey_pos, obstacle_pos = crowd[:n], crowd[n], crowd[n + 1 :]
        options = {
            "adversary_pos": adv_pos,
            "adversary_vel": adv_vel,
            "prey_pos": prey_pos,
            "prey_vel": prey_vel,
            "obstacle_pos": obstacle_pos,
        }
        obs, _ = env.reset(options=options)
        for agent, pos, vel in zip(world.agents, [*adv_pos, prey_pos], [*adv_vel, prey_vel]):
            agent.state.p_pos, agent.state.p_vel = pos.copy(), vel.copy()
        for landmark, pos in zip(world.landmarks, obstacle_pos):
            landmark.state.p_pos = pos.copy()
        for agent in env.possible_agents:
            assert np.array_equal(obs[agent], reference.observe(agent))
        native = reference.observe("agent_0")  # [vel, pos, obstacles, adversaries by index]
        adversaries = native[4 + 2 * len(obstacle_pos) :].reshape(n, 2)
        nearest = np.argsort(np.hypot(*adversaries.T.astype(np.float64)), kind="stable")[np.arange(3) % n]
        expected = np.concatenate((native[: 4 + 2 * len(obstacle_pos)], adversaries[nearest].ravel()))
        assert np.array_equal(env.prey_observation(), expected)
        positions = np.array([e.state.p_pos for e in world.entities])
        gaps = np.linalg.norm(positions[:, None] - positions[None], axis=-1) - sizes[:, None] - sizes[None]
        contacts += bool((gaps[: n + 1] < 0.01)[~np.eye(n + 1, len(sizes), dtype=bool)].any())

        actions = {agent: int(actions_rng.integers(5)) for agent in env.possible_agents}
        prey["action"] = int(actions_rng.integers(5))
        for _ in range(n + 1):  # mpe2's AEC order: the adversaries, then the prey; the world steps after the last
            name = reference.agent_selection
            reference.step(prey["action"] if name == "agent_0" else actions[name])
        env.step(actions)
        adv_pos, adv_vel, prey_pos, prey_vel, _ = split_state(env.state(), n)
        np.testing.assert_allclose(adv_pos, [a.state.p_pos for a in world.agents[:n]], atol=1e-6)
        np.testing.assert_allclose(adv_vel, [a.state.p_vel for a in world.agents[:n]], atol=1e-6)
        np.testing.assert_allclose(prey_pos, world.agents[n].state.p_pos, atol=1e-6)
        np.testing.assert_allclose(prey_vel, world.agents[n].state.p_vel, atol=1e-6)
    assert contacts > 10  # the contact forces were exercised


# ------------------------------------------------------------------------------------------------ rewards


def test_step_penalty():
    env = predator_prey_v0.parallel_env(prey_policy=still_prey)
    env.reset(seed=0, options=situation([[0.8, 0.8], [-0.8, 0.8], [0.8, -0.8]]))
    for _ in range(3):
        _, rewards, terminations, truncations, _ = env.step(still(env))
        assert rewards == dict.fromkeys(ADVERSARIES, -1.0)
        assert not any(terminations.values()) and not any(truncations.values())
        assert env.team_reward(rewards) == -1.0
    assert env.agents == list(ADVERSARIES)


@pytest.mark.parametrize("catcher", range(3))
def test_capture_rewards_everyone_and_terminates(catcher):
    env = predator_prey_v0.parallel_env(prey_policy=still_prey)
    positions = FAR.copy()
    positions[catcher] = [0.1, 0.0]  # radii 0.075 + 0.05: touching
    env.reset(seed=0, options=situation(positions, prey_pos=(0.0, 0.0)))
    _, rewards, terminations, truncations, _ = env.step(still(env))
    assert rewards == dict.fromkeys(ADVERSARIES, 10.0)
    assert env.team_reward(rewards) == 10.0
    assert all(terminations.values()) and not any(truncations.values())
    assert env.agents == []


def test_just_out_of_reach_is_no_capture():
    env = predator_prey_v0.parallel_env(num_adversaries=1, prey_policy=still_prey)
    env.reset(seed=0, options=situation([[0.14, 0.0]]))  # 0.14 > 0.125 after the (tiny) contact push
    _, rewards, terminations, _, _ = env.step(still(env))
    assert rewards == {"adversary_0": -1.0} and not terminations["adversary_0"]


def test_step_limit_truncates():
    env = predator_prey_v0.parallel_env(max_cycles=4, prey_policy=still_prey)
    env.reset(seed=0, options=situation(FAR))
    for t in range(4):
        _, rewards, terminations, truncations, _ = env.step(still(env))
        assert rewards == dict.fromkeys(ADVERSARIES, -1.0)
        assert not any(terminations.values())
        assert all(truncations.values()) == (t == 3)
    assert env.agents == []


def test_capture_on_last_step_terminates():
    env = predator_prey_v0.parallel_env(max_cycles=1, prey_policy=still_prey)
    env.reset(seed=0, options=situation([[0.1, 0.0], *FAR[1:]]))
    _, rewards, terminations, truncations, _ = env.step(still(env))
    assert all(terminations.values()) and not any(truncations.values())
    assert rewards == dict.fromkeys(ADVERSARIES, 10.0)


# ------------------------------------------------------------------------------------------------ local view


@pytest.mark.parametrize("i", range(3))
def test_local_view_is_the_source_task_observation(i):
    rng = np.random.default_rng(i)
    own_pos, own_vel = rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.3, 0.3, 2)
    prey_pos, prey_vel = own_pos + [0.4, 0.3], rng.uniform(-0.3, 0.3, 2)
    positions, velocities = FAR.copy(), np.zeros((3, 2))
    positions[i], velocities[i] = own_pos, own_vel
    prey_moves_right = lambda obs, rng: 2  # noqa: E731  (the scripted prey would react to the far adversaries)

    team = predator_prey_v0.parallel_env(prey_policy=prey_moves_right)
    source = SingleAgentEnv(predator_prey_v0.parallel_env(num_adversaries=1, prey_policy=prey_moves_right))
    _, team_infos = team.reset(seed=0, options=situation(positions, prey_pos, velocities, prey_vel))
    source_obs, _ = source.reset(seed=1, options=situation([own_pos], prey_pos, [own_vel], prey_vel))
    agent = ADVERSARIES[i]
    assert source.observation_space == team.local_observation_space(agent)
    assert np.array_equal(team_infos[agent]["local_obs"], source_obs)
    for action in (4, 1, 1, 0, 2):
        actions = dict.fromkeys(ADVERSARIES, 0)
        actions[agent] = action
        _, team_rewards, _, _, team_infos = team.step(actions)
        source_obs, source_reward, *_ = source.step(action)
        local = team_infos[agent]["local_obs"]
        assert local.dtype == source_obs.dtype == np.float32
        np.testing.assert_array_equal(local, source_obs)
        assert team_rewards[agent] == source_reward


def test_local_obs_is_fresh_each_step():
    env = predator_prey_v0.parallel_env()
    _, infos = env.reset(seed=0)
    kept = infos["adversary_0"]["local_obs"].copy()
    held = infos["adversary_0"]["local_obs"]
    env.step(dict.fromkeys(env.agents, 2))
    assert np.array_equal(held, kept)


# ------------------------------------------------------------------------------------------------ source task


def test_source_task_checkers_have_no_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("PredatorPreySingle-v0")
        assert env.observation_space.shape == (12,)
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
        sb3_check_env(SingleAgentEnv(predator_prey_v0.parallel_env(num_adversaries=1, prey_policy="random")))
    assert [str(w.message) for w in caught] == []


def test_team_id():
    env = gym.make("PredatorPrey-v0")
    obs, _ = env.reset(seed=0)
    assert obs["obs"].shape == (3, 16) and obs["state"].shape == (20,)


# ------------------------------------------------------------------------------------------------ prey


def test_scripted_prey_flees():
    env = predator_prey_v0.parallel_env(num_adversaries=1)
    rng = np.random.default_rng(0)
    gains = []
    for _ in range(50):
        prey_pos = rng.uniform(-0.4, 0.4, 2)
        angle = rng.uniform(0, 2 * np.pi)
        adversary_pos = prey_pos + 0.3 * np.array([np.cos(angle), np.sin(angle)])
        far_obstacles = [[5.0, 5.0], [-5.0, -5.0]]
        options = {"adversary_pos": [adversary_pos], "prey_pos": prey_pos, "obstacle_pos": far_obstacles}
        env.reset(seed=0, options=options)
        for _ in range(4):
            env.step({"adversary_0": 0})
        state = env.state()
        gains.append(np.linalg.norm(state[4:6] - state[:2]) - 0.3)
    assert np.mean(gains) > 0.1 and np.mean(np.array(gains) > 0) > 0.9


def test_scripted_prey_keeps_off_the_border():
    assert predator_prey_v0.scripted_prey_action(np.array([0.95, 0.0]), np.array([[0.5, 0.0]])) == 1
    assert predator_prey_v0.scripted_prey_action(np.array([0.0, 0.0]), np.array([[0.0, 0.3]])) == 3


def test_callable_prey_policy_is_used():
    calls = []

    def run_left(obs, rng):
        calls.append(obs)
        assert isinstance(rng, np.random.Generator)
        return np.int64(1)

    env = predator_prey_v0.parallel_env(prey_policy=run_left)
    env.reset(seed=0, options=situation(FAR, prey_pos=(0.0, 0.0)))
    env.step(still(env))
    assert len(calls) == 1 and calls[0].shape == (4 + 4 + 6,) and calls[0].dtype == np.float32
    np.testing.assert_allclose(calls[0][4:8], (OBSTACLES - [0.0, 0.0]).ravel(), rtol=1e-6)
    np.testing.assert_allclose(calls[0][8:], (FAR - [0.0, 0.0]).ravel(), rtol=1e-6)  # equally far: by index
    prey_vel = env.state()[14:16]
    assert prey_vel[0] < 0 and prey_vel[1] == 0

    bad = predator_prey_v0.parallel_env(prey_policy=lambda obs, rng: 7)
    bad.reset(seed=0)
    with pytest.raises(ValueError, match="prey_policy"):
        bad.step(still(bad))


def test_rgb_render():
    env = predator_prey_v0.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (350, 350, 3) and frame.dtype == np.uint8
    colours = {tuple(c) for c in frame.reshape(-1, 3)}
    assert {(255, 255, 255), (170, 70, 70), (70, 170, 70), (50, 50, 50)} <= colours


def test_human_render_shows_the_rgb_view_scaled_up():
    human, rgb = (predator_prey_v0.parallel_env(render_mode=mode) for mode in ("human", "rgb_array"))
    for env in (human, rgb):
        env.reset(seed=0)
        env.step(still(env))
    # The step drew the view, twice as large as the 350 pixel frame (mpe2's 700 pixel window).
    window = pygame.display.get_surface()
    assert window.get_size() == (700, 700)
    np.testing.assert_array_equal(pygame.surfarray.array3d(window).transpose(1, 0, 2)[::2, ::2], rgb.render())
    assert human.render() is None
    human.close()
    assert not pygame.display.get_init()


# ------------------------------------------------------------------------------------------------ prey observation


def test_prey_observation_nearest_first():
    env = predator_prey_v0.parallel_env()
    adversaries = [[0.5, 0.0], [0.0, -0.3], [-0.3, 0.3]]  # from the prey: 0.447, 0.510, 0.412 away
    env.reset(seed=0, options=situation(adversaries, prey_pos=(0.1, 0.2), prey_vel=(0.3, -0.4)))
    obs = env.prey_observation()
    assert obs.dtype == np.float32 and obs.shape == env.prey_observation_space.shape == (14,)
    assert obs in env.prey_observation_space
    expected = [0.3, -0.4, 0.1, 0.2, -0.7, -0.8, 0.5, -0.8, -0.4, 0.1, 0.4, -0.2, -0.1, -0.5]
    np.testing.assert_allclose(obs, expected, rtol=1e-6, atol=1e-7)


def test_prey_observation_repeats_cyclically():
    one = predator_prey_v0.parallel_env(num_adversaries=1)
    one.reset(seed=0, options=situation([[0.5, 0.0]], prey_pos=(0.1, 0.2)))
    obs = one.prey_observation()
    assert obs.shape == one.prey_observation_space.shape == (14,)
    np.testing.assert_allclose(obs[8:], [0.4, -0.2] * 3, rtol=1e-6)

    two = predator_prey_v0.parallel_env(num_adversaries=2)
    two.reset(seed=0, options=situation([[0.5, 0.0], [-0.3, 0.3]], prey_pos=(0.1, 0.2)))
    np.testing.assert_allclose(two.prey_observation()[8:], [-0.4, 0.1, 0.4, -0.2, -0.4, 0.1], rtol=1e-6)
    assert two.prey_observation_space == one.prey_observation_space == predator_prey_v0.parallel_env().prey_observation_space


def test_prey_observation_space_has_no_adversary_count():
    spaces = [predator_prey_v0.parallel_env(num_adversaries=n).prey_observation_space for n in (1, 3, 5)]
    assert spaces[0] == spaces[1] == spaces[2]
    assert predator_prey_v0.parallel_env(num_obstacles=3, prey_policy="scripted").prey_observation_space.shape == (16,)


def test_shipped_prey_is_the_default_and_refuses_other_worlds():
    env = predator_prey_v0.parallel_env()
    assert isinstance(env.prey_policy, GreedyQPolicy)
    with pytest.raises(ValueError, match=r"prey_policy='dqn': the policy at .* other observations than this task's \(16,\)"):
        predator_prey_v0.parallel_env(num_obstacles=3)


# ------------------------------------------------------------------------------------------------ prey's task


def test_scripted_chaser_heads_for_the_prey():
    chase = prey_escape.scripted_chaser_action
    assert chase(np.array([0.0, 0.0]), np.array([0.5, 0.1])) == 2
    assert chase(np.array([0.0, 0.0]), np.array([-0.5, 0.4])) == 1
    assert chase(np.array([0.2, 0.3]), np.array([0.1, -0.4])) == 3
    assert chase(np.array([0.2, -0.3]), np.array([0.25, 0.4])) == 4
    assert chase(np.array([0.0, 0.0]), np.array([0.3, 0.3])) == 2  # a tie goes to the horizontal move
    assert chase(np.array([0.1, 0.1]), np.array([0.1, 0.1])) == 0


def test_boundary_penalty():
    penalty = prey_escape.boundary_penalty
    assert penalty(np.array([0.89, -0.5])) == 0.0
    assert penalty(np.array([0.95, 0.0])) == pytest.approx(0.5)
    assert penalty(np.array([-0.95, 1.2])) == pytest.approx(0.5 + np.exp(0.4))
    assert penalty(np.array([3.0, 0.0])) == 10.0


def test_prey_escape_checkers_have_no_warnings():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("PredatorPreyEscape-v0")
        assert isinstance(env.unwrapped, prey_escape.PreyEscapeEnv)
        assert env.observation_space.shape == (14,) and env.action_space.n == 5
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
        sb3_check_env(prey_escape.PreyEscapeEnv(num_adversaries=1, chaser_epsilon=0.3))
    assert [str(w.message) for w in caught] == []


def test_prey_escape_observation_is_the_prey_observation():
    env = prey_escape.PreyEscapeEnv()
    obs, _ = env.reset(seed=0, options=situation([[0.5, 0.0], [0.0, -0.3], [-0.3, 0.3]], prey_pos=(0.1, 0.2)))
    assert np.array_equal(obs, env.world_env.prey_observation())
    assert env.observation_space == env.world_env.prey_observation_space


def test_prey_escape_capture_is_minus_ten_and_terminates():
    env = prey_escape.PreyEscapeEnv()
    env.reset(seed=0, options=situation([[0.1, 0.0], *FAR[1:]]))  # touching
    _, reward, terminated, truncated, info = env.step(0)
    assert reward == -10.0 and terminated and not truncated
    assert info == {"is_success": False}
    with pytest.raises(RuntimeError):
        env.step(0)


def test_prey_escape_boundary_penalty_and_truncation():
    env = prey_escape.PreyEscapeEnv(max_cycles=3)
    env.reset(seed=0, options=situation(FAR, prey_pos=(0.95, 0.0)))  # the chasers are far: no capture
    # The prey stays still (its velocity is zero, nothing pushes it): -(0.95 - 0.9) * 10 each step.
    for t in range(3):
        obs, reward, terminated, truncated, info = env.step(0)
        np.testing.assert_allclose(obs[2:4], [0.95, 0.0], rtol=1e-6)
        assert reward == pytest.approx(-0.5) and not terminated
        assert truncated == (t == 2)
    assert info == {"is_success": True}
    env.reset(seed=0, options=situation(FAR, prey_pos=(0.2, -0.3)))
    assert env.step(0)[1] == 0.0


def test_prey_escape_chasers_chase():
    env = prey_escape.PreyEscapeEnv(num_adversaries=1)
    env.reset(seed=0, options=situation([[0.6, 0.0]], prey_pos=(0.0, 0.0)))
    for _ in range(5):
        env.step(0)
    adversary = env.world_env.state()[:2]
    assert adversary[0] < 0.4 and abs(adversary[1]) < 1e-6


def test_prey_escape_same_seed_same_episode():
    def episode(seed, epsilon):
        env = prey_escape.PreyEscapeEnv(chaser_epsilon=epsilon)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        trace = [obs]
        for _ in range(50):
            obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            trace += [obs, np.float32(reward)]
            if terminated or truncated:
                break
        return np.concatenate([np.ravel(x) for x in trace])

    for epsilon in (0.0, 0.5):
        assert np.array_equal(episode(3, epsilon), episode(3, epsilon))
    assert not np.array_equal(episode(3, 0.5), episode(4, 0.5))


def test_prey_escape_world_is_the_team_task_world():
    """reset(seed=s) draws the world of PredatorPreyEnv.reset(seed=s), so prey policies compare on the same starts."""
    escape = prey_escape.PreyEscapeEnv()
    team = predator_prey_v0.parallel_env()
    for seed in range(5):
        escape.reset(seed=seed)
        team.reset(seed=seed)
        assert np.array_equal(escape.world_env.state(), team.state())


def test_prey_escape_random_chasers():
    env = prey_escape.PreyEscapeEnv(chaser_epsilon=1.0)
    env.reset(seed=0, options=situation([[0.6, 0.0], *FAR[1:]], prey_pos=(0.0, 0.0)))
    for _ in range(10):
        env.step(0)
    assert not np.allclose(env.world_env.state()[1], 0.0)  # a straight chaser would not move vertically
    with pytest.raises(ValueError, match="chaser_epsilon"):
        prey_escape.PreyEscapeEnv(chaser_epsilon=1.5)
    with pytest.raises(ValueError, match="action"):
        env.step(5)


def test_prey_distance_reads_each_adversary_s_view():
    env = predator_prey_v0.parallel_env()
    # Adversaries at (0.1, 0.2), (0.4, 0.3), (-0.5, -0.1); the prey at (0.1, -0.1): 0.3, 0.5 and 0.6 from it.
    _, infos = env.reset(seed=0, options=situation([[0.1, 0.2], [0.4, 0.3], [-0.5, -0.1]], (0.1, -0.1)))
    views = np.stack([infos[agent]["local_obs"] for agent in ADVERSARIES])
    np.testing.assert_allclose(predator_prey_v0.prey_distance(views), [0.3, 0.5, 0.6], rtol=1e-5)
