"""The held-out task of a user's from a third-party package (``docs/examples/spread_task.py``): mpe2's
``simple_spread`` with one-agent sources, declared with ``register_team_task``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from docs.examples import spread_task
from sb3_nsr import load_experts

EXPERTS = Path(__file__).resolve().parents[1] / "benchmarks" / "held_out" / "spread_experts"


def test_the_task_passes_pettingzoo_s_parallel_api_test():
    parallel_api_test(spread_task.team_task(), num_cycles=30)


def test_each_agent_s_view_is_its_own_landmark_seen_as_in_the_one_agent_task():
    env = spread_task.team_task()
    _, infos = env.reset(seed=3)
    world = env.unwrapped.world
    for i, agent in enumerate(env.possible_agents):
        body = world.agents[i]
        expected = np.concatenate([body.state.p_vel, body.state.p_pos, world.landmarks[i].state.p_pos - body.state.p_pos])
        np.testing.assert_allclose(infos[agent]["local_obs"], expected, rtol=1e-6)
        assert env.local_observation_space(agent).contains(infos[agent]["local_obs"])
    # The one-agent source task shows exactly such a view as its observation.
    source = spread_task.source_task()
    observations, infos = source.reset(seed=3)
    np.testing.assert_array_equal(observations["agent_0"], infos["agent_0"]["local_obs"])


def test_the_source_passes_check_env_and_the_trained_expert_loads():
    check_env(gym.make("SpreadSource-v0").unwrapped, skip_render_check=True)
    experts = load_experts("Spread-v0", path=EXPERTS)  # the spaces are checked against each agent's view
    assert experts[0] is experts[1]  # both agents' source task is one
    actions, _ = experts[0].predict(np.zeros((3, 6), np.float32), deterministic=True)
    assert actions.shape == (3,)


def test_the_zoo_trains_the_critic_s_handover_on_it_with_the_trained_expert(tmp_path):
    root = Path(__file__).resolve().parents[1]
    command = ["zoo.train", "--algo", "nsr_qmix", "--env", "Spread-v0", "-n", "800", "--eval-freq", "400",
               "--eval-episodes", "2", "--expert-dir", str(EXPERTS), "--gym-packages", "docs.examples.spread_task",
               "-f", str(tmp_path), "-params", "nsr_steps:300", "learning_starts:100", "nsr_handover:critic",
               "nsr_distil_steps:50", "nsr_distil_target:lead"]  # fmt: skip
    result = subprocess.run([sys.executable, "-m", *command], cwd=root, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    run_folder = tmp_path / "nsr_qmix" / "Spread-v0_1"
    for evaluations in ("evaluations.npz", "team_alone/evaluations.npz"):
        assert list(np.load(run_folder / evaluations)["timesteps"]) == [400, 800]
