"""The shipped policies: readable without SB3, loaded with one call, as good as their metadata says."""

import math
import shutil
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3 import DQN

import sb3_nsr
from sb3_nsr.common.torch_layers import SmallCNN
from sb3_nsr.envs import gridworld_v0
from sb3_nsr.envs.opponents import EXPERT_DIR_VARIABLE, GreedyQPolicy, model_path
from sb3_nsr.registration import policy_ids, team_task
from sb3_nsr.shipped_tasks import SHIPPED_TEAM_IDS
from zoo.expert_quality import by_agent_start, evaluate, shipped_policy

SHIPPED = list(policy_ids(list(SHIPPED_TEAM_IDS)))

GRID_EXPERTS = [env_id for env_id in SHIPPED if env_id.startswith("GridWorld")]


def tiny_dqn(env_id: str, policy: str = "MlpPolicy", **policy_kwargs) -> DQN:
    model = DQN(policy, gym.make(env_id), learning_starts=0, buffer_size=500, policy_kwargs=policy_kwargs, seed=0)
    return model.learn(200)


@pytest.mark.parametrize(
    "env_id, policy, policy_kwargs",
    [
        ("GridWorldMap1Robot1-v0", "MlpPolicy", dict(net_arch=[32, 16])),
        ("GridWorldMap1Robot1-v0", "CnnPolicy", dict(features_extractor_class=SmallCNN)),
        ("PredatorPreySingle-v0", "MlpPolicy", {}),
    ],
)
def test_greedy_q_policy_reads_what_dqn_computes(tmp_path, env_id, policy, policy_kwargs):
    model = tiny_dqn(env_id, policy, **policy_kwargs)
    model.save(tmp_path / "model.zip")
    greedy = GreedyQPolicy(tmp_path / "model.zip", normalize_images=env_id.startswith("GridWorld"))
    space = model.observation_space
    space.seed(0)
    obs = np.stack([space.sample() for _ in range(64)])
    with th.no_grad():
        expected = model.q_net(model.policy.obs_to_tensor(obs)[0]).numpy()
    np.testing.assert_allclose(greedy.q_values(obs), expected, rtol=1e-5, atol=1e-4)
    assert [greedy(o) for o in obs] == [int(model.predict(o, deterministic=True)[0]) for o in obs]


def test_greedy_q_policy_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="zoo.train_experts"):
        GreedyQPolicy(tmp_path / "missing.zip", normalize_images=False)
    (tmp_path / "broken.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable SB3 zip"):
        GreedyQPolicy(tmp_path / "broken.zip", normalize_images=False)


@pytest.mark.parametrize("team_id", SHIPPED_TEAM_IDS)
def test_load_experts_gives_one_checked_expert_per_agent(team_id, recwarn):
    env = gym.make(team_id)
    task = env.unwrapped.parallel_env
    recwarn.clear()
    for experts in (sb3_nsr.load_experts(team_id), sb3_nsr.load_experts(env)):
        assert len(experts) == len(task.possible_agents)
        for agent, expert in zip(task.possible_agents, experts):
            assert isinstance(expert, DQN)
            assert expert.observation_space == task.local_observation_space(agent)
    # Agents with the same source task share one model.
    sources = list(team_task(team_id).sources.values())
    assert len({id(e) for e in experts}) == len(set(sources))
    # Loading for acting says nothing (an n-step expert once made SB3 warn on every load).
    assert [str(w.message) for w in recwarn] == []


def copy_experts(folder, team_id):
    for source_id in team_task(team_id).source_ids:
        model_path(source_id, folder).parent.mkdir(parents=True)
        shutil.copy(model_path(source_id), model_path(source_id, folder))


def test_load_experts_names_what_is_wrong(tmp_path):
    with pytest.raises(ValueError, match="'CartPole-v1' is not a declared team task"):
        sb3_nsr.load_experts("CartPole-v1")
    with pytest.raises(FileNotFoundError, match="No expert for robot_1: expected a DQN trained on GridWorldMap1Robot1-v0"):
        sb3_nsr.load_experts("GridWorldMap1-v0", path=tmp_path)

    copy_experts(tmp_path, "GridWorldMap1-v0")
    model_path("GridWorldMap1Robot2-v0", tmp_path).write_bytes(b"corrupt")
    with pytest.raises(ValueError, match="The expert for robot_2 at .* could not be loaded"):
        sb3_nsr.load_experts("GridWorldMap1-v0", path=tmp_path)

    # A map-2 expert in map 1's place: its image is the wrong size.
    shutil.copy(model_path("GridWorldMap2Robot2-v0"), model_path("GridWorldMap1Robot2-v0", tmp_path))
    with pytest.raises(ValueError, match=r"robot_2 .* expected observation space Box\(0, 255, \(3, 7, 11\), uint8\), "
                                         r"found Box\(0, 255, \(3, 9, 15\), uint8\)"):  # fmt: skip
        sb3_nsr.load_experts("GridWorldMap1-v0", path=tmp_path)


def test_expert_dir_variable_is_where_experts_come_from(tmp_path, monkeypatch):
    copy_experts(tmp_path, "GridWorldMap1-v0")
    monkeypatch.setenv(EXPERT_DIR_VARIABLE, str(tmp_path))
    assert model_path("GridWorldMap1Robot1-v0") == tmp_path / "GridWorldMap1Robot1-v0" / "GridWorldMap1Robot1-v0.zip"
    assert len(sb3_nsr.load_experts("GridWorldMap1-v0")) == 2


@pytest.mark.parametrize("env_id", SHIPPED)
def test_shipped_policy_is_as_good_as_its_metadata(env_id):
    metadata = yaml.safe_load((model_path(env_id).parent / "metadata.yml").read_text())
    assert metadata["env_id"] == env_id and metadata["algo"] == "dqn"
    assert metadata["observation_space"] == repr(gym.make(env_id).observation_space)
    recorded = metadata["evaluation"]
    # Fresh episodes (other seeds than the metadata's), so the comparison is against the sampling noise:
    # within 4 standard errors of a binomial success rate, and of the episode length.
    n = 100
    result = evaluate(env_id, shipped_policy(env_id), n, seed=10_000)
    p = recorded["success_rate"]
    assert abs(result["success_rate"] - p) <= 4 * math.sqrt(max(p * (1 - p), 0.01) / n) + 1e-9
    length_noise = max(recorded["std_length"], 1.0) / math.sqrt(n)
    assert abs(result["mean_length"] - recorded["mean_length"]) <= 4 * length_noise


def test_by_agent_start_plays_each_ghost_from_its_own_start():
    results = by_agent_start("PacMan-v0", shipped_policy("PacManSingleGhost-v0"), n_episodes=3)
    assert list(results) == ["ghost_0", "ghost_1"]
    # ghost_0 starts where the expert was trained: its numbers are the source task's own.
    assert results["ghost_0"] == evaluate("PacManSingleGhost-v0", shipped_policy("PacManSingleGhost-v0"), 3)
    assert results["ghost_1"] != results["ghost_0"]


@pytest.mark.parametrize("env_id", GRID_EXPERTS)
def test_grid_expert_takes_a_shortest_path_from_every_start(env_id):
    env = gym.make(env_id)
    task = env.unwrapped.parallel_env
    (robot,) = task.possible_agents
    goal = task.layout.goals[robot]
    distances = gridworld_v0.bfs_distances(task.layout, goal)
    expert = shipped_policy(env_id)
    starts = [tuple(int(x) for x in cell) for cell in np.argwhere(distances > 0)]
    wrong = {}
    for start in starts:
        obs, _ = env.reset(seed=0, options={"positions": {robot: start}})
        steps, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            obs, _, terminated, truncated, _ = env.step(expert(obs))
            steps += 1
        if not terminated or steps != distances[start]:
            wrong[start] = (steps if terminated else "never", int(distances[start]))
    assert not wrong, f"{len(wrong)} of {len(starts)} starts off a shortest path: {wrong}"


def test_train_experts_writes_a_zip_and_metadata(tmp_path):
    command = [sys.executable, "-m", "zoo.train_experts", "--out", str(tmp_path), "--tasks", "GridWorldMap1Robot1-v0",
               "-n", "300", "--eval-episodes", "2"]  # fmt: skip
    subprocess.run(command, check=True, capture_output=True, text=True)
    metadata = yaml.safe_load((tmp_path / "GridWorldMap1Robot1-v0" / "metadata.yml").read_text())
    assert metadata["n_timesteps"] == 300 and metadata["seed"] == 0 and metadata["evaluation"]["episodes"] == 2
    assert set(metadata["versions"]) >= {"python", "stable_baselines3", "torch", "gymnasium", "pettingzoo"}
    assert "zoo.train --algo dqn --env GridWorldMap1Robot1-v0" in metadata["command"]
    assert DQN.load(model_path("GridWorldMap1Robot1-v0", tmp_path)).observation_space == gym.make(
        "GridWorldMap1Robot1-v0"
    ).observation_space


def test_train_experts_needs_the_opponent_first(tmp_path):
    command = [sys.executable, "-m", "zoo.train_experts", "--out", str(tmp_path), "--tasks", "PacManSingleGhost-v0"]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode != 0
    assert result.returncode == 2
    assert "PacManSingleGhost-v0 reads a policy that is neither in --tasks nor in" in result.stderr
    assert "PacManPlayer-v0" in result.stderr
