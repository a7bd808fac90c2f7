"""The project's main job in one command: a VDN team learns the two-robot doorway grid world.

    python -m zoo.demo [--algo vdn|qmix] [--budget STEPS] [--seed 0]

Training stops as soon as the greedy team solves the task (both robots at their goals, no collision: team
return 20), or at the budget. The end prints what a person wants to know: the greedy return, the steps it
took, the greedy episode drawn as text, and a random team for comparison.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import EvalCallback, StopTrainingOnRewardThreshold
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor

from sb3_nsr import QMIX, VDN
from zoo.hyperparams import shipped_arguments

ENV_ID = "GridWorldMap1-v0"
OPTIMAL_RETURN = 20.0
ALGOS = {"vdn": VDN, "qmix": QMIX}


def greedy_episode(policy, seed: int = 0) -> tuple[float, int, list[str]]:
    """Play one episode with ``policy(obs) -> joint action``; return its team return, length and text frames."""
    env = gym.make(ENV_ID, render_mode="ansi")
    obs, _ = env.reset(seed=seed)
    frames, episode_return, done = [env.render()], 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        episode_return += reward
        frames.append(env.render())
        done = terminated or truncated
    return episode_return, len(frames) - 1, frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=["vdn", "qmix"], default="vdn")
    parser.add_argument("--budget", type=int, default=None, help="most env steps to train (default: the yaml's)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)

    algo = ALGOS[args.algo]
    settings, hyperparams = shipped_arguments(args.algo, algo, ENV_ID)
    budget = args.budget or settings["n_timesteps"]
    env = make_vec_env(ENV_ID, n_envs=settings["n_envs"], seed=args.seed)
    model = algo(settings["policy"], env, seed=args.seed, **hyperparams)
    solved = StopTrainingOnRewardThreshold(reward_threshold=OPTIMAL_RETURN - 0.1)
    evaluation = EvalCallback(Monitor(gym.make(ENV_ID)), callback_on_new_best=solved, eval_freq=1_000,
                              n_eval_episodes=1, verbose=0)
    print(f"Training {args.algo.upper()} on {ENV_ID} (two robots, one doorway), hyperparameters from "
          f"hyperparams/{args.algo}.yml, at most {budget:,} steps:")
    model.learn(budget, callback=evaluation, progress_bar=True)

    team_return, length, frames = greedy_episode(lambda obs: model.predict(obs, deterministic=True)[0])
    random_space = gym.make(ENV_ID).action_space
    random_space.seed(args.seed)
    random_returns = [greedy_episode(lambda obs: random_space.sample(), seed)[0] for seed in range(100)]

    print(f"\nGreedy {args.algo.upper()} episode, first and last frames (1, 2: robots; a, b: their goals):")
    print(frames[0], "\n", frames[-1], sep="")
    verdict = "solved" if team_return == OPTIMAL_RETURN else "not solved"
    print(f"\n  greedy team return: {team_return:.0f} of {OPTIMAL_RETURN:.0f} ({verdict}), episode length {length}")
    print(f"  training steps taken: {model.num_timesteps:,}")
    print(f"  random team, 100 episodes: {np.mean(random_returns):.1f} +- {np.std(random_returns):.1f}")


if __name__ == "__main__":
    main()
