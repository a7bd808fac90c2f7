"""Every registered id builds, and every team id runs random steps under SB3's vector envs."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import sb3_nsr
from sb3_nsr.envs import scripted
from sb3_nsr.registration import scripted_policy, team_task
from sb3_nsr.shipped_tasks import SHIPPED_TEAM_IDS
from wrappers import JointEnv, SingleAgentEnv

# The shipped ids: a user's task that another test module declares (docs/examples/spread_task.py) is not known to
# SubprocVecEnv's fresh workers, which import sb3_nsr alone; its own tests run it.
TEAM_IDS = list(SHIPPED_TEAM_IDS)
SOURCE_IDS = list(dict.fromkeys(source for team_id in TEAM_IDS for source in team_task(team_id).source_ids))


@pytest.mark.parametrize("env_id", TEAM_IDS)
def test_team_id_is_the_joint_adapter(env_id):
    env = gym.make(env_id)
    assert isinstance(env.unwrapped, JointEnv)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert info["local_obs"].shape == env.unwrapped.local_observation_space.shape


@pytest.mark.parametrize("env_id", SOURCE_IDS)
def test_source_id_is_one_learner_alone(env_id):
    env = gym.make(env_id)
    assert isinstance(env.unwrapped, SingleAgentEnv)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", SOURCE_IDS)
def test_dqn_runs_on_every_source_task(env_id):
    env = gym.make(env_id)
    model = DQN("MlpPolicy", env, learning_starts=100, buffer_size=1_000, seed=0, device="cpu")
    model.learn(1_000)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(int(action))


# "sb3_nsr:<id>" makes gym.make import the package first: SubprocVecEnv's workers start from a fresh
# interpreter (forkserver) in which the ids are not registered yet.
@pytest.mark.parametrize("vec_env_cls", [DummyVecEnv, SubprocVecEnv])
@pytest.mark.parametrize("env_id", TEAM_IDS)
def test_team_id_runs_random_steps_in_vec_env(env_id, vec_env_cls):
    n_envs, n_steps = 4, 2_500  # 10,000 joint steps
    vec_env = make_vec_env(f"sb3_nsr:{env_id}", n_envs=n_envs, seed=0, vec_env_cls=vec_env_cls)
    vec_env.action_space.seed(0)
    obs = vec_env.reset()
    episodes = 0
    for _ in range(n_steps):
        actions = np.stack([vec_env.action_space.sample() for _ in range(n_envs)])
        obs, rewards, dones, infos = vec_env.step(actions)
        assert rewards.shape == (n_envs,) and np.isfinite(rewards).all()
        for done, info in zip(dones, infos):
            if done:
                episodes += 1
                assert "terminal_observation" in info and "TimeLimit.truncated" in info
                assert "episode" in info  # the Monitor that make_vec_env adds
    assert obs["obs"].shape == (n_envs, *vec_env.observation_space["obs"].shape)
    assert episodes > 0
    vec_env.close()


SMALL_MAP = """
#######
#1.#.2#
#..D..#
#b.#.a#
#######
"""


def test_register_layout_declares_a_team_id_and_its_source_ids():
    task = sb3_nsr.register_layout("TinyTest", SMALL_MAP)
    assert (task.env_id, task.source_ids) == ("TinyTest-v0", ("TinyTestRobot1-v0", "TinyTestRobot2-v0"))
    assert sb3_nsr.team_task("TinyTest-v0") is task and task.solved_return == 20.0
    assert task.solved_threshold == pytest.approx(19.9)  # a mean return counts as solved from here
    assert task.nsr_reset_options == {"random_starts": True}
    assert gym.make("TinyTest-v0").unwrapped.parallel_env.layout.walls.shape == (5, 7)
    assert gym.make("TinyTestRobot2-v0").unwrapped.parallel_env.possible_agents == ["robot_2"]
    with pytest.raises(FileNotFoundError, match="No expert for robot_1: expected a DQN trained on TinyTestRobot1-v0"):
        sb3_nsr.load_experts("TinyTest-v0")
    # A layout's robots get the grid's hand-written baseline, as the shipped maps' do.
    assert scripted_policy("TinyTestRobot1-v0") is scripted_policy("GridWorldMap1Robot1-v0") is scripted.shortest_path_to_goal


def test_what_a_tool_needs_of_a_task_is_declared_for_ids_and_agents_of_the_task():
    from sb3_nsr.registration import policy_metrics

    assert policy_metrics("PacManPlayer-v0")["pellets"]([1.0, 0.0, 1.0, -9.0, 1.0]) == 3.0  # a pellet, +1 each
    assert policy_metrics("PacManSingleGhost-v0") == {}
    from zoo.expert_quality import evaluate

    assert evaluate("PacManPlayer-v0", scripted_policy("PacManPlayer-v0"), n_episodes=1)["mean_pellets"] > 0
    assert sb3_nsr.team_task("PacMan-v0").source_kwargs == {"ghost_0": {"ghost_starts": (0,)}, "ghost_1": {"ghost_starts": (1,)}}
    with pytest.raises(ValueError, match=r"policy_metrics names \['Elsewhere-v0'\]"):
        sb3_nsr.register_team_task("Strays-v0", lambda: None, sources={"agent": "PredatorPreySingle-v0"},
                                   policy_metrics={"Elsewhere-v0": {"x": len}})  # fmt: skip
    with pytest.raises(ValueError, match=r"source_kwargs names \['stranger'\], not agents of sources"):
        sb3_nsr.register_team_task("Strays-v0", lambda: None, sources={"agent": "PredatorPreySingle-v0"},
                                   source_kwargs={"stranger": {}})  # fmt: skip


def test_a_scripted_policy_is_declared_for_a_policy_id_of_the_task():
    assert scripted_policy("PacManPlayer-v0") is scripted.eat_pellets and scripted_policy("NoSuchPolicy-v0") is None
    with pytest.raises(ValueError, match=r"scripted_policies names \['Elsewhere-v0'\], neither a source nor an opponent id"):
        sb3_nsr.register_team_task("Strays-v0", lambda: None, sources={"agent": "PredatorPreySingle-v0"},
                                   scripted_policies={"Elsewhere-v0": scripted.chase_the_prey})  # fmt: skip


def test_a_declaration_names_what_it_misses():
    with pytest.raises(ValueError, match=r"source ids \['NoSuchSource-v0'\] are not registered"):
        sb3_nsr.register_team_task("Broken-v0", lambda: None, sources={"agent": "NoSuchSource-v0"})
    with pytest.raises(ValueError, match="'Broken-v0' is not a declared team task"):
        sb3_nsr.team_task("Broken-v0")
    with pytest.raises(ValueError):
        sb3_nsr.register_layout("NoDoorway", "#####\n#1.a#\n#####\n")


@pytest.mark.parametrize("policy_id", ["GridWorldMap1Robot1-v0", "GridWorldMap2Robot2-v0", "PacManSingleGhost-v0"])
def test_the_grid_baselines_take_a_shortest_path(policy_id):
    from zoo.expert_quality import evaluate

    # One seeded episode: the robot's goal and the ghost's Pac-Man are reached (the robot's path is 18 moves on map 2).
    result = evaluate(policy_id, scripted_policy(policy_id), n_episodes=1)
    assert result["success_rate"] == 1.0
    if policy_id == "GridWorldMap2Robot2-v0":
        assert result["mean_length"] == 18
