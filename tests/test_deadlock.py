"""The deadlock task: two experts that cannot see each other block each other forever.

``gridworld_v0.MAPS["corridor"]`` is two one-cell-wide rooms joined by a doorway. Each robot must cross it to
reach its goal in the other room, both stand next to the doorway after one step, and moving in together is a
collision (-10 each, both stay): the experts, the exact optimal values of the one-robot source tasks
(``gridworld_v0.OptimalExpert``), do so at every step. A team solves it only if one robot steps back into its
room's far cell to let the other by. How the NSR learners fare there is a benchmark (``benchmarks/deadlock_probe.py``,
BENCHMARKS.md "The deadlock corridor").
"""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

import sb3_nsr
from sb3_nsr.envs import gridworld_v0
from wrappers import NSRRouter

GAMMA = 0.95


@pytest.fixture(scope="module")
def corridor_id() -> str:
    return sb3_nsr.register_layout("TestCorridor", gridworld_v0.MAPS["corridor"]).env_id


def test_the_optimal_expert_by_hand():
    expert = gridworld_v0.OptimalExpert("corridor", "robot_1", GAMMA)
    env = gridworld_v0.parallel_env(map_name="corridor")
    _, infos = env.reset(seed=0)
    (q_values,) = expert(infos["robot_1"]["local_obs"][None])
    # From (1, 1), 4 moves from its goal (3, 3): South leads to (2, 1) at 3; North and West are walls (stays at 4),
    # East a wall too; Stop stays at 4.
    far = 10 * GAMMA**4
    np.testing.assert_allclose(q_values, [far, 10 * GAMMA**3, far, far, far])
    # At the cell before the goal, entering it pays 10 now.
    _, infos = env.reset(options={"positions": {"robot_1": (2, 3), "robot_2": (1, 1)}})
    assert expert(infos["robot_1"]["local_obs"][None])[0, gridworld_v0.SOUTH] == pytest.approx(10.0)


def test_the_experts_alone_collide_at_every_step(corridor_id):
    experts = [gridworld_v0.OptimalExpert("corridor", robot, GAMMA) for robot in gridworld_v0.ROBOTS]
    env = make_vec_env(corridor_id, n_envs=1, seed=0, wrapper_class=NSRRouter,
                       wrapper_kwargs=dict(experts=experts, mode="experts", expert_probability=1.0))  # fmt: skip
    env.reset()
    rewards = []
    for _ in range(16):  # the corridor's step limit: 4 times its longest way
        _, reward, done, _ = env.step(np.zeros((1, 2), dtype=np.int64))
        rewards.append(float(reward[0]))
    # One free step to the doorway's sides, then a collision (-10 each) at every step until the time limit.
    assert rewards == [0.0] + [-20.0] * 15 and done[0]
