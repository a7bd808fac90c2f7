"""The deadlock task: two experts that cannot see each other block each other forever.

``gridworld_v0.MAPS["corridor"]`` is two one-cell-wide rooms joined by a doorway. Each robot must cross it to
reach its goal in the other room, both stand next to the doorway after one step, and moving in together is a
collision (-10 each, both stay): the experts, the exact optimal values of the one-robot source tasks
(``gridworld_v0.OptimalExpert``), do so at every step. A team solves it only if one robot steps back into its
room's far cell to let the other by. How the NSR learners fare there is a benchmark (``benchmarks/deadlock_probe.py``,
BENCHMARKS.md "The deadlock corridor"); the handover by the team's critic (``nsr_handover="critic"``) gives those
states to the team, and that is tested here.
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


# The 8 states before either robot has crossed: robot 1 in the left room, robot 2 in the right one, not both on
# the cell before the other's goal (there the episode is one step from solved).
LEFT, RIGHT = [(1, 1), (2, 1), (3, 1)], [(1, 3), (2, 3), (3, 3)]
BEFORE_CROSSING = [(left, right) for left in LEFT for right in RIGHT if (left, right) != ((3, 1), (3, 3))]
# A learning run of 80,000 steps a seed, so a benchmark run by hand (``pytest -m slow``), results in BENCHMARKS.md
# ("The deadlock corridor": at this budget the probe's runs solve 5 seeds of 5, at half of it 4; this test's own
# seed-0 run hands the states over but its team alone does not solve, so the recipe is not yet reliable).
SEEDS = [0, 1, 2]
CORRIDOR_BUDGET = 80_000


def routed_before_crossing(model, corridor_id: str, experts) -> float:
    """The fraction of :data:`BEFORE_CROSSING` that the model's router hands to the experts now."""
    env = make_vec_env(corridor_id, n_envs=1, wrapper_class=NSRRouter, wrapper_kwargs=dict(experts=experts))
    model.configure_router(env)
    router = env.envs[0]
    routed = []
    for positions in BEFORE_CROSSING:
        obs, info = router.reset(options={"positions": dict(zip(gridworld_v0.ROBOTS, positions))})
        views = info["local_obs"]
        routed.append(router.routing(views, np.zeros(2, dtype=bool), router.expert_q_values(views), obs["obs"])[1].any())
    return float(np.mean(routed))


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_the_critic_s_handover_gives_the_deadlock_to_the_team(corridor_id, seed):
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_nsr import NSRQMIX
    from wrappers.info_keys import TEAM

    experts = [gridworld_v0.OptimalExpert("corridor", robot, GAMMA) for robot in gridworld_v0.ROBOTS]
    env = make_vec_env(corridor_id, n_envs=4, seed=seed, wrapper_class=NSRRouter, wrapper_kwargs=dict(experts=experts))
    # The recipe of BENCHMARKS.md's row (zoo.benchmark.CRITIC_HANDOVER_LEAD), on the classes' other defaults.
    model = NSRQMIX("MlpPolicy", env, gamma=GAMMA, nsr_handover="critic", nsr_distil_steps=10_000, nsr_distil_target="lead",
                    imitation_coef=0.0, nsr_patience=2, nsr_team_fraction=0.5, nsr_bootstrap="executed", seed=seed)  # fmt: skip

    class FirstRouting(BaseCallback):
        fraction: float | None = None

        def _on_step(self) -> bool:
            if self.fraction is None and self.model.nsr_fitted:
                self.fraction = routed_before_crossing(self.model, corridor_id, experts)
            return True

    first = FirstRouting()
    model.learn(CORRIDOR_BUDGET, callback=first)
    # D routes the start and the states beside the doorway at first: the experts' deadlock...
    assert first.fraction >= 0.25
    # ...and the team's critic has taken them over by the end, and its team alone solves the corridor.
    assert routed_before_crossing(model, corridor_id, experts) <= 0.125
    team = make_vec_env(corridor_id, n_envs=1, seed=10_000 + seed, wrapper_class=NSRRouter, wrapper_kwargs=dict(experts=experts))
    team.env_method("set_mode", TEAM)
    assert evaluate_policy(model, team, n_eval_episodes=1)[0] == 20.0
