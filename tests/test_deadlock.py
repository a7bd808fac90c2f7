"""The deadlock task: two experts that cannot see each other block each other forever, and NSR-VFT with the
classes' defaults hands those states to the team, which learns to let the other pass.

The corridor is a grid world of two one-cell-wide rooms joined by a doorway. Each robot must cross it to reach
its goal in the other room, both arrive next to the doorway at the same step, and moving in together is a
collision (-10 each, both stay): the experts, exact value functions of the one-robot source tasks, do so at
every step of the episode. The team must have one robot step back into its room's far cell to let the other by.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

import sb3_nsr
from sb3_nsr import NSRQMIX
from wrappers import NSRRouter
from wrappers.info_keys import TEAM

CORRIDOR = """
#####
#1#2#
#.D.#
#b#a#
#####
"""
LEFT, RIGHT = [(1, 1), (2, 1), (3, 1)], [(1, 3), (2, 3), (3, 3)]
MOVES = [(-1, 0), (1, 0), (0, 1), (0, -1), (0, 0)]  # North, South, East, West, Stop
GAMMA = 0.95


class ExactExpert:
    """A robot's optimal q-values alone on the corridor: entering the goal pays 10, so ``q(s, a) = 10 gamma^d(s')``
    with ``d`` the BFS distance of the cell the move leads to (a wall: the robot stays)."""

    def __init__(self, goal: tuple[int, int]) -> None:
        from sb3_nsr.envs.gridworld_v0 import bfs_distances

        self.distances = bfs_distances(CORRIDOR, goal)

    def __call__(self, views: np.ndarray) -> np.ndarray:
        q_values = np.zeros((len(views), len(MOVES)))
        for n, view in enumerate(views):
            row, col = np.argwhere(view[1] > 0)[0]  # channel 1: the robot's own cell
            for a, (dr, dc) in enumerate(MOVES):
                cell = (row + dr, col + dc) if self.distances[row + dr, col + dc] >= 0 else (row, col)
                q_values[n, a] = 10 * GAMMA ** self.distances[cell]
        return q_values


@pytest.fixture(scope="module")
def corridor_id() -> str:
    return sb3_nsr.register_layout("DeadlockCorridor", CORRIDOR).env_id


def router_env(env_id: str, seed: int, n_envs: int = 1):
    experts = [ExactExpert((3, 3)), ExactExpert((3, 1))]  # robot 1's goal a, robot 2's goal b
    return make_vec_env(env_id, n_envs=n_envs, seed=seed, wrapper_class=NSRRouter, wrapper_kwargs=dict(experts=experts))


def routed_before_crossing(model: NSRQMIX, env_id: str) -> float:
    """Of the states before either robot has crossed (robot 1 in the left room, robot 2 in the right one), the
    fraction the router hands to the experts at the model's tau now."""
    env = router_env(env_id, seed=0)
    model.configure_router(env)
    router = env.envs[0]  # make_vec_env puts the router outermost
    routed = []
    for left in LEFT:
        for right in RIGHT:
            if left == (3, 1) and right == (3, 3):
                continue  # both on the other's goal: not a state of the task (never reached before crossing)
            _, info = router.reset(options={"positions": {"robot_1": left, "robot_2": right}})
            views = info["local_obs"]
            q_values = router.expert_q_values(views)
            routed.append(router.routing(views, np.zeros(2, dtype=bool), q_values)[1].any())
    return float(np.mean(routed))


class RoutedBeforeCrossing(BaseCallback):
    def __init__(self, env_id: str, every: int) -> None:
        super().__init__()
        self.env_id, self.every, self.fractions = env_id, every, []

    def _on_step(self) -> bool:
        if self.model.nsr_fitted and self.n_calls % self.every == 0:
            self.fractions.append(routed_before_crossing(self.model, self.env_id))
        return True


def test_the_experts_alone_deadlock(corridor_id):
    env = router_env(corridor_id, seed=0)
    env.env_method("set_mode", "experts", 1.0)
    returns, lengths = evaluate_policy(_NoTeam(env), env, n_eval_episodes=1, return_episode_rewards=True)
    assert lengths == [16] and returns[0] == -10 * 2 * 15  # one free step, then a collision every step


class _NoTeam:
    """Actions for ``evaluate_policy`` where the router replaces every one of them."""

    def __init__(self, env) -> None:
        self.env = env

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((self.env.num_envs, 2), dtype=np.int64), None


def test_the_default_hands_the_deadlock_to_the_team(corridor_id):
    th.manual_seed(0)
    model = NSRQMIX("MlpPolicy", router_env(corridor_id, seed=0, n_envs=4), gamma=GAMMA, seed=0)
    tracker = RoutedBeforeCrossing(corridor_id, every=500)
    model.learn(20_000, callback=tracker)
    team_env = router_env(corridor_id, seed=10_000)
    team_env.env_method("set_mode", TEAM)
    alone, _ = evaluate_policy(model, team_env, n_eval_episodes=1)
    print(tracker.fractions, alone, model.nsr_phase_steps, model.routed_fraction)
    assert alone == 20.0  # the team alone solves it
    assert tracker.fractions[-1] < tracker.fractions[0]
