"""Small real learning runs with the shipped hyperparameters (``hyperparams/<algo>.yml``), within their
``n_timesteps``: VDN and QMIX solve the doorway grid world; QMIX beats a random team at predator-prey.
Budgets and results are in BENCHMARKS.md; each run takes one to two minutes on one core."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import EvalCallback, StopTrainingOnRewardThreshold
from stable_baselines3.common.monitor import Monitor

import sb3_nsr  # noqa: F401
from sb3_nsr import QMIX, VDN
from zoo.runs import play_episode, shipped_run

OPTIMAL_GRID_RETURN = 20.0  # both robots at their goals (+10 each), no collision
# CI runs seed 0; the other seeds are the same check run by hand (``pytest -m slow``), results in BENCHMARKS.md.
SEEDS = [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)]


def greedy_episode(model, env, seed=0):
    obs, _ = env.reset(seed=seed)
    episode_return, collided, done = 0.0, False, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        episode_return += reward
        collided |= bool((info["rewards"] < 0).any())
        done = terminated or truncated
    return episode_return, terminated, collided


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("algo", [VDN, QMIX])
def test_solves_the_doorway_grid_world(algo, seed):
    shipped = shipped_run(algo.__name__.lower(), "GridWorldMap1-v0", seed)
    model, budget = shipped.model, shipped.n_timesteps
    solved = StopTrainingOnRewardThreshold(reward_threshold=OPTIMAL_GRID_RETURN - 0.1)
    # The task and the greedy policy are deterministic: one evaluation episode is the whole story.
    evaluation = EvalCallback(Monitor(gym.make("GridWorldMap1-v0")), callback_on_new_best=solved,
                              eval_freq=1_000, n_eval_episodes=1, verbose=0)
    model.learn(budget, callback=evaluation)
    print(f"{algo.__name__} seed {seed}: solved after {model.num_timesteps} steps")

    episode_return, both_at_goals, collided = greedy_episode(model, gym.make("GridWorldMap1-v0"))
    assert both_at_goals and not collided and episode_return == OPTIMAL_GRID_RETURN
    assert model.num_timesteps < budget


def team_returns(env, policy, n_episodes):
    return np.array([sum(play_episode(env, policy, seed=1_000 + episode).rewards) for episode in range(n_episodes)])


# The scripted fleeing prey this check was specified and measured with. Against the shipped DQN prey, now the
# task's default, QMIX does not clear the bar within this budget (BENCHMARKS.md).
SCRIPTED_PREY = {"prey_policy": "scripted"}


@pytest.mark.parametrize("seed", SEEDS)
def test_qmix_beats_a_random_team_at_predator_prey(seed):
    shipped = shipped_run("qmix", "PredatorPrey-v0", seed, {"env_kwargs": SCRIPTED_PREY})
    model, budget = shipped.model, shipped.n_timesteps
    model.learn(budget)

    eval_env = gym.make("PredatorPrey-v0", **SCRIPTED_PREY)
    eval_env.action_space.seed(0)
    random_returns = team_returns(eval_env, lambda obs: eval_env.action_space.sample(), 100)
    greedy_returns = team_returns(eval_env, lambda obs: model.predict(obs, deterministic=True)[0], 100)
    print(f"QMIX seed {seed}: greedy {greedy_returns.mean():.1f} +- {greedy_returns.std():.1f}, "
          f"random {random_returns.mean():.1f} +- {random_returns.std():.1f}")
    assert greedy_returns.mean() > random_returns.mean() + 3 * random_returns.std()
