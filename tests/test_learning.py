"""Small real learning runs: VDN and QMIX solve the doorway grid world; QMIX beats a random team at
predator-prey. Budgets are stated here and in BENCHMARKS.md; each run takes about a minute on one core."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import EvalCallback, StopTrainingOnRewardThreshold
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor

import sb3_nsr  # noqa: F401
from sb3_nsr import QMIX, VDN

# Two heterogeneous robots: separate networks. gamma 0.9 keeps the gap between a step towards the goal and a
# step away well above the q-network's error (at 0.99 it is about 1% of the value and greedy paths wander).
GRID_HYPERPARAMS = dict(
    learning_rate=1e-3,
    gamma=0.9,
    buffer_size=100_000,
    learning_starts=1_000,
    batch_size=64,
    train_freq=1,
    target_update_interval=500,
    exploration_fraction=0.3,
    policy_kwargs=dict(net_arch=[64], share_parameters=False),
)
GRID_BUDGET = 200_000  # env steps, 4 envs
OPTIMAL_GRID_RETURN = 20.0  # both robots at their goals (+10 each), no collision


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


# CI runs seed 0; the other seeds are the same check run by hand (``pytest -m slow``), results in BENCHMARKS.md.
SEEDS = [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)]


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("algo", [VDN, QMIX])
def test_solves_the_doorway_grid_world(algo, seed):
    env = make_vec_env("GridWorldMap1-v0", n_envs=4, seed=seed)
    solved = StopTrainingOnRewardThreshold(reward_threshold=OPTIMAL_GRID_RETURN - 0.1)
    # The task and the greedy policy are deterministic: one evaluation episode is the whole story.
    evaluation = EvalCallback(Monitor(gym.make("GridWorldMap1-v0")), callback_on_new_best=solved,
                              eval_freq=1_000, n_eval_episodes=1, verbose=0)
    model = algo("MlpPolicy", env, seed=seed, **GRID_HYPERPARAMS)
    model.learn(GRID_BUDGET, callback=evaluation)
    print(f"{algo.__name__} seed {seed}: solved after {model.num_timesteps} steps")

    episode_return, both_at_goals, collided = greedy_episode(model, gym.make("GridWorldMap1-v0"))
    assert both_at_goals and not collided and episode_return == OPTIMAL_GRID_RETURN
    assert model.num_timesteps < GRID_BUDGET


PREDATOR_PREY_BUDGET = 150_000


def team_returns(env, policy, n_episodes):
    returns = []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=1_000 + episode)
        episode_return, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy(obs))
            episode_return += reward
            done = terminated or truncated
        returns.append(episode_return)
    return np.array(returns)


@pytest.mark.parametrize("seed", SEEDS)
def test_qmix_beats_a_random_team_at_predator_prey(seed):
    env = make_vec_env("PredatorPrey-v0", n_envs=4, seed=seed)
    # Captures are rare under random actions (0.1% of random episodes): frequent target updates and a long
    # exploration phase let the few early captures propagate back to the chase.
    model = QMIX("MlpPolicy", env, seed=seed, learning_rate=1e-3, gamma=0.9, learning_starts=1_000, batch_size=64,
                 train_freq=1, target_update_interval=250, exploration_fraction=0.5,
                 policy_kwargs=dict(net_arch=[64, 64]))
    model.learn(PREDATOR_PREY_BUDGET)

    eval_env = gym.make("PredatorPrey-v0")
    eval_env.action_space.seed(0)
    random_returns = team_returns(eval_env, lambda obs: eval_env.action_space.sample(), 100)
    greedy_returns = team_returns(eval_env, lambda obs: model.predict(obs, deterministic=True)[0], 100)
    print(f"QMIX seed {seed}: greedy {greedy_returns.mean():.1f} +- {greedy_returns.std():.1f}, "
          f"random {random_returns.mean():.1f} +- {random_returns.std():.1f}")
    assert greedy_returns.mean() > random_returns.mean() + 3 * random_returns.std()
