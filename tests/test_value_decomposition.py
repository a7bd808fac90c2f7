"""VDN and QMIX: mixers, TD target, executed actions, parameter sharing, SB3 semantics (save/load, vec envs,
callbacks)."""

import copy
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_nsr  # noqa: F401
from sb3_nsr import QMIX, VDN
from sb3_nsr.common.policies import AgentQNetworks
from sb3_nsr.common.torch_layers import SmallCNN, StackedMLP
from sb3_nsr.envs import gridworld_v0, predator_prey_v0
from sb3_nsr.qmix.policies import QMixer
from sb3_nsr.vdn.policies import VDNMixer
from wrappers import JointEnv

ALGOS = [VDN, QMIX]
SMALL = dict(learning_starts=50, buffer_size=2_000, batch_size=16, train_freq=4, target_update_interval=100)


def grid_team(**kwargs) -> JointEnv:
    return JointEnv(gridworld_v0.parallel_env(**kwargs))


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("policy", ["MlpPolicy", "CnnPolicy"])
def test_tiny_run(algo, policy):
    model = algo(policy, "GridWorldMap1-v0", seed=0, **SMALL)
    model.learn(300)
    assert model.num_timesteps == 300
    obs, _ = model.get_env().envs[0].reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (2,) and model.action_space.contains(action)


def test_cnn_policy_uses_small_cnn():
    model = VDN("CnnPolicy", "GridWorldMap1-v0", **SMALL)
    assert all(isinstance(extractor, SmallCNN) for extractor in model.q_net.agents.extractors)


def test_vdn_team_value_is_the_sum_of_chosen_agent_values():
    model = VDN("MlpPolicy", grid_team(), **SMALL)
    obs, _ = model.env.reset(), None
    obs = {key: th.as_tensor(value) for key, value in obs.items()}
    actions = th.tensor([[2, 4]])
    agent_values = model.q_net(obs["obs"])
    expected = agent_values[0, 0, 2] + agent_values[0, 1, 4]
    assert th.allclose(model.team_value(obs, actions), expected.reshape(1, 1))
    assert th.allclose(VDNMixer(3, 7)(th.tensor([[1.0, -2.0, 0.5]]), th.zeros(1, 7)), th.tensor([[-0.5]]))


def test_qmix_is_monotonic_in_every_agent_value():
    th.manual_seed(0)
    mixer = QMixer(n_agents=3, state_dim=10, embed_dim=8, hypernet_embed_dim=16)
    agent_values = th.randn(256, 3, requires_grad=True)
    team_value = mixer(agent_values, th.randn(256, 10) * 3)
    (gradient,) = th.autograd.grad(team_value.sum(), agent_values)
    assert (gradient >= 0).all()
    assert (gradient > 0).any()


def test_qmix_bias_depends_on_the_state():
    th.manual_seed(0)
    mixer = QMixer(n_agents=2, state_dim=4)
    zero_values = th.zeros(2, 2)
    states = th.randn(2, 4)
    values = mixer(zero_values, states)
    assert not th.allclose(values[0], values[1])


class TableQ(th.nn.Module):
    """Agent q-values read from a table indexed by the first observation entry (the batch row id)."""

    def __init__(self, table):
        super().__init__()
        self.table = th.as_tensor(table, dtype=th.float32)

    def forward(self, obs):
        return self.table[obs[:, 0, 0].long()]


# Two transitions; next-state q-values of two agents with three actions, online and target networks.
ONLINE_Q = [[[1.0, 5.0, 0.0, 0, 0], [2.0, 0.0, 3.0, 0, 0]], [[0.0, 0.0, 9.0, 0, 0], [4.0, 1.0, 0.0, 0, 0]]]
TARGET_Q = [[[10.0, 20.0, 30.0, 0, 0], [1.0, 2.0, 3.0, 0, 0]], [[5.0, 6.0, 7.0, 0, 0], [8.0, 9.0, 1.0, 0, 0]]]


def table_vdn(double_q: bool):
    """A VDN (gamma 0.5) whose networks read ONLINE_Q / TARGET_Q, and the two next observations that index them."""
    model = VDN("MlpPolicy", make_vec_env(lambda: JointEnv(predator_prey_v0.parallel_env(num_adversaries=2))),
                gamma=0.5, double_q=double_q, **SMALL)
    model.q_net.agents.forward = TableQ(ONLINE_Q).forward
    model.q_net_target.agents.forward = TableQ(TARGET_Q).forward
    next_obs = {"obs": th.tensor([0.0, 1.0]).reshape(2, 1, 1).expand(2, 2, 1), "state": th.zeros(2, 20)}
    return model, next_obs


@pytest.mark.parametrize("double_q", [True, False])
def test_td_target_against_a_hand_computed_batch(double_q):
    model, next_obs = table_vdn(double_q)
    rewards = th.tensor([[1.0], [-1.0]])
    dones = th.tensor([[0.0], [1.0]])  # the second transition ends the episode: no bootstrap
    # Double Q: online argmax (1, 2) for row 0 -> target values 20 + 3; without: target max 30 + 3.
    next_value = 20.0 + 3.0 if double_q else 30.0 + 3.0
    expected = th.tensor([[1.0 + 0.5 * next_value], [-1.0]])
    assert th.allclose(model.td_target(rewards, next_obs, dones), expected)


def test_td_target_with_imposed_next_actions():
    model, next_obs = table_vdn(double_q=True)
    rewards, dones = th.tensor([[1.0], [-1.0]]), th.tensor([[0.0], [0.0]])
    # Row 0: agent 0 is imposed action 0 (target value 10), agent 1 keeps its greedy 2 (3).
    # Row 1: both imposed, actions 1 and 1 (6 + 9); the greedy ones would be 2 and 0 (7 + 8).
    imposed = th.tensor([[1.0, 0.0], [1.0, 1.0]])
    imposed_actions = th.tensor([[0, 1], [1, 1]])
    expected = th.tensor([[1.0 + 0.5 * (10.0 + 3.0)], [-1.0 + 0.5 * (6.0 + 9.0)]])
    assert th.allclose(model.td_target(rewards, next_obs, dones, imposed, imposed_actions), expected)
    nothing_imposed = model.td_target(rewards, next_obs, dones, th.zeros(2, 2), imposed_actions)
    assert th.allclose(nothing_imposed, model.td_target(rewards, next_obs, dones))


def test_truncation_is_bootstrapped_termination_is_not():
    # Robot 1 alone, one step west of its goal, with a one-step limit: "East" terminates, "Stop" truncates.
    env = DummyVecEnv([lambda: grid_team(robots=("robot_1",), max_steps=1)])
    model = VDN("MlpPolicy", env, learning_starts=10**6, buffer_size=100)
    goal_row, goal_col = gridworld_v0.parse_layout(gridworld_v0.MAPS["map1"]).goals["robot_1"]
    for action in (gridworld_v0.EAST, gridworld_v0.STOP):
        env.set_options({"positions": {"robot_1": (goal_row, goal_col - 1)}})
        model._last_obs = env.reset()
        new_obs, rewards, dones, infos = env.step(np.array([[action]]))
        model._store_transition(model.replay_buffer, np.array([[action]]), new_obs, rewards, dones, infos)
    buffer = model.replay_buffer
    assert buffer.rewards[:2, 0].tolist() == [10.0, 0.0]
    # What the learner bootstraps from: SB3's buffer samples ``dones * (1 - timeouts)``.
    assert (buffer.dones[:2, 0] * (1 - buffer.timeouts[:2, 0])).tolist() == [1.0, 0.0]


class ForcedAction(gym.Wrapper):
    """Executes a fixed joint action whatever the team asks, and reports it (docs/design.md, contract 6)."""

    def __init__(self, env, action):
        super().__init__(env)
        self.forced = np.asarray(action)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(self.forced)
        info["executed_action"] = self.forced.copy()
        return obs, reward, terminated, truncated, info


@pytest.mark.parametrize("algo", ALGOS)
def test_buffer_stores_the_executed_action(algo):
    model = algo("MlpPolicy", ForcedAction(grid_team(), [4, 1]), **SMALL)
    model.learn(200)
    stored = model.replay_buffer.actions[: model.replay_buffer.size(), 0]
    assert (stored == np.array([4, 1])).all()


def test_parameter_counts_shared_versus_separate():
    obs_dim, n_agents, hidden, n_actions = 4 * 7 * 11, 2, 32, 5
    policy_kwargs = dict(net_arch=[hidden])
    shared = VDN("MlpPolicy", grid_team(), policy_kwargs=dict(share_parameters=True, **policy_kwargs), **SMALL)
    separate = VDN("MlpPolicy", grid_team(), policy_kwargs=dict(share_parameters=False, **policy_kwargs), **SMALL)
    count = lambda model: sum(p.numel() for p in model.q_net.parameters())  # noqa: E731
    assert count(shared) == (obs_dim + n_agents) * hidden + hidden + hidden * n_actions + n_actions
    assert count(separate) == n_agents * (obs_dim * hidden + hidden + hidden * n_actions + n_actions)


def test_qmix_mixer_options_from_policy_kwargs():
    model = QMIX("MlpPolicy", grid_team(), policy_kwargs=dict(mixer_kwargs=dict(embed_dim=8, hypernet_layers=1)), **SMALL)
    mixer = model.q_net.mixer
    state_dim = 5 * 7 * 11
    # One-layer hypernetworks: V's hidden layer (8), W_1 (2 agents x 8), w_final (8) and b_1 (8) read the state.
    assert mixer.state_in.weight.shape == (8 + 2 * 8 + 8 + 8, state_dim)
    assert not hasattr(mixer, "w_1_out") and mixer.value_out.weight.shape == (1, 8)


def test_stacked_mlp_equals_its_networks_one_by_one():
    th.manual_seed(0)
    mlps = [th.nn.Sequential(th.nn.Linear(6, 4), th.nn.Tanh(), th.nn.Linear(4, 3)) for _ in range(3)]
    stacked = StackedMLP(mlps)
    inputs = th.randn(3, 5, 6)
    expected = th.stack([mlp(x) for mlp, x in zip(mlps, inputs)])
    assert th.allclose(stacked(inputs), expected, atol=1e-6)
    assert th.equal(stacked.network_weights(1)["1.weight"], mlps[1][2].weight)


def separate_layout_mixer(n_agents: int, state_dim: int, embed: int, hidden: int) -> dict[str, th.Tensor]:
    """The weights of a QMixer as saved before ``state_in``: one module per function of the state."""
    generator = th.Generator().manual_seed(1)
    shapes = {
        "hyper_w_1.0": (hidden, state_dim), "hyper_w_1.2": (n_agents * embed, hidden),
        "hyper_w_final.0": (hidden, state_dim), "hyper_w_final.2": (embed, hidden),
        "hyper_b_1": (embed, state_dim), "state_value.0": (embed, state_dim), "state_value.2": (1, embed),
    }  # fmt: skip
    weights = {}
    for name, shape in shapes.items():
        weights[f"{name}.weight"], weights[f"{name}.bias"] = th.randn(shape, generator=generator), th.randn(shape[0], generator=generator)
    return weights


def test_qmix_mixer_saved_with_one_module_per_function_loads_as_the_formula():
    n_agents, state_dim, embed, hidden = 3, 6, 4, 5
    w = separate_layout_mixer(n_agents, state_dim, embed, hidden)
    mixer = QMixer(n_agents, state_dim, embed_dim=embed, hypernet_embed_dim=hidden)
    mixer.load_state_dict(dict(w))
    q, s = th.randn(7, n_agents), th.randn(7, state_dim)
    layer = lambda x, name: x @ w[f"{name}.weight"].T + w[f"{name}.bias"]  # noqa: E731
    w_1 = layer(th.relu(layer(s, "hyper_w_1.0")), "hyper_w_1.2").abs().view(7, n_agents, embed)
    hidden_layer = th.nn.functional.elu(th.einsum("ba,bae->be", q, w_1) + layer(s, "hyper_b_1"))
    w_final = layer(th.relu(layer(s, "hyper_w_final.0")), "hyper_w_final.2").abs()
    value = layer(th.relu(layer(s, "state_value.0")), "state_value.2")
    expected = (hidden_layer * w_final).sum(dim=1, keepdim=True) + value
    assert th.allclose(mixer(q, s), expected, atol=1e-5)


def older_layout(tensors: dict[str, th.Tensor], model: QMIX, prefix: str) -> dict[str, th.Tensor]:
    """
    ``tensors`` (named like ``model.policy``'s parameters) in the layout of the networks before StackedMLP and
    QMixer.state_in: one Sequential per agent, one module per function of the state, in registration order.
    """
    agents, mixer = model.q_net.agents, model.q_net.mixer
    older = {name: value for name, value in tensors.items() if not name.startswith(prefix)}
    for i in range(agents.n_agents):
        for j in range(len(agents.heads.weights)):  # create_mlp: Linear, activation, Linear, ...
            older[f"{prefix}agents.heads.{i}.{2 * j}.weight"] = tensors[f"{prefix}agents.heads.weights.{j}"][i]
            older[f"{prefix}agents.heads.{i}.{2 * j}.bias"] = tensors[f"{prefix}agents.heads.biases.{j}"][i]
    first = dict(zip(mixer.layout, zip(*(tensors[f"{prefix}mixer.state_in.{kind}"].split(mixer.widths) for kind in ("weight", "bias")))))
    second = {"hyper_w_1": "w_1_out", "hyper_w_final": "w_final_out", "state_value": "value_out"}
    for name in ("hyper_w_1", "hyper_w_final", "hyper_b_1", "state_value"):
        layers = [(f"{name}.0", first[name]), (f"{name}.2", None)] if name in second else [(name, first[name])]
        for module, weights in layers:
            weights = weights or tuple(tensors[f"{prefix}mixer.{second[name]}.{kind}"] for kind in ("weight", "bias"))
            older[f"{prefix}mixer.{module}.weight"], older[f"{prefix}mixer.{module}.bias"] = weights
    return older


def test_qmix_model_saved_with_the_older_network_layout_loads_and_trains_on():
    model = QMIX("MlpPolicy", grid_team(), seed=0, policy_kwargs=dict(share_parameters=False), **SMALL)
    model.learn(300)
    params = model.get_parameters()
    policy, optimizer = params["policy"], params["policy.optimizer"]
    old_policy = older_layout(older_layout(policy, model, "q_net."), model, "q_net_target.")
    # The optimizer steps one flat tensor; before FlatParameters it held one state per parameter.
    online = {f"q_net.{name}": p.shape for name, p in model.q_net.named_parameters()}
    sizes = [shape.numel() for shape in online.values()]
    flat_state = optimizer["state"][0]
    moments = {
        key: older_layout({name: part.view(shape) for (name, shape), part in zip(online.items(), flat_state[key].split(sizes))}, model, "q_net.")
        for key in ("exp_avg", "exp_avg_sq")
    }
    old_online = [name for name in old_policy if name.startswith("q_net.")]
    step = flat_state["step"]
    old_optimizer = {
        "state": {i: {"step": step, **{key: moments[key][name] for key in moments}} for i, name in enumerate(old_online)},
        "param_groups": [{**optimizer["param_groups"][0], "params": list(range(len(old_online)))}],
    }
    assert "q_net.mixer.hyper_b_1.weight" in old_policy and "q_net.agents.heads.1.2.weight" in old_policy

    loaded = QMIX("MlpPolicy", grid_team(), seed=1, policy_kwargs=dict(share_parameters=False), **SMALL)
    loaded.set_parameters({"policy": old_policy, "policy.optimizer": old_optimizer})
    for p, q in zip(model.policy.parameters(), loaded.policy.parameters()):
        assert th.equal(p, q)
    for state, loaded_state in zip(model.policy.optimizer.state.values(), loaded.policy.optimizer.state.values()):
        assert all(th.equal(state[key], loaded_state[key]) for key in ("step", "exp_avg", "exp_avg_sq"))
    loaded.learn(100)


def test_nsr_qmix_of_the_paper_suite_loads_and_plays_its_episode():
    """A save file from before state_in loads: the paper suite's seed-0 grid model (a copy of
    benchmarks/paper_full/runs/grid_map1/nsr_qmix/seed_0/model.zip) plays the episode of BENCHMARKS.md, Figure 6(b)."""
    from zoo.similarity import greedy_episode, load_trained_agent

    model = load_trained_agent(str(Path(__file__).parent / "data" / "nsr_qmix_map1_saved_before_state_in.zip"))
    episode = greedy_episode("GridWorldMap1-v0", None, model=model)
    assert episode["team_return"] == 20 and len(episode["routed"]) == 15


@pytest.mark.parametrize("algo", ALGOS)
def test_save_load_reproduces_predict(algo, tmp_path):
    model = algo("MlpPolicy", "GridWorldMap1-v0", seed=0, policy_kwargs=dict(share_parameters=False), **SMALL)
    model.learn(300)
    env = gym.make("GridWorldMap1-v0", random_starts=True)
    observations = [env.reset(seed=seed)[0] for seed in range(20)]
    before = [model.predict(obs, deterministic=True)[0] for obs in observations]
    model.save(tmp_path / "team.zip")
    loaded = algo.load(tmp_path / "team.zip", env=gym.make("GridWorldMap1-v0"))
    after = [loaded.predict(obs, deterministic=True)[0] for obs in observations]
    assert np.array_equal(before, after)
    assert loaded.policy_kwargs["share_parameters"] is False
    for p, q in zip(model.policy.parameters(), loaded.policy.parameters()):
        assert th.equal(p, q)
    loaded.learn(100)  # and it trains on


def test_load_checks_spaces(tmp_path):
    VDN("MlpPolicy", "GridWorldMap1-v0", **SMALL).save(tmp_path / "map1.zip")
    with pytest.raises(ValueError, match="Observation spaces do not match"):
        VDN.load(tmp_path / "map1.zip", env=gym.make("GridWorldMap2-v0"))


def test_replay_buffer_round_trip(tmp_path):
    model = QMIX("MlpPolicy", "GridWorldMap1-v0", **SMALL)
    model.learn(200)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    other = QMIX("MlpPolicy", "GridWorldMap1-v0", **SMALL)
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    assert other.replay_buffer.size() == model.replay_buffer.size() == 200
    assert np.array_equal(other.replay_buffer.observations["state"], model.replay_buffer.observations["state"])


@pytest.mark.parametrize("algo", ALGOS)
def test_four_envs(algo):
    env = make_vec_env("GridWorldMap1-v0", n_envs=4, seed=0)
    model = algo("MlpPolicy", env, **SMALL)
    model.learn(400)
    assert model.num_timesteps == 400
    assert model.replay_buffer.size() == 100  # one row holds the 4 envs' transitions of one step
    # 100 steps of each env, episodes of at most 50 (map1's max_cycles): at least two episodes each, all monitored.
    assert len(model.ep_info_buffer) >= 8 and all({"r", "l"} <= info.keys() for info in model.ep_info_buffer)


def agent_networks(share_parameters: bool, activation_fn: type[th.nn.Module] = th.nn.ReLU) -> AgentQNetworks:
    """Two agents on 2x3 uint8 images, one with 3 actions and one with 5 (seeded: the tests must not depend on their order)."""
    th.manual_seed(0)
    space = gym.spaces.Box(0, 255, (2, 3), dtype=np.uint8)
    return AgentQNetworks(space, np.array([3, 5]), FlattenExtractor, {}, [8, 8], activation_fn, share_parameters, True)


@pytest.mark.parametrize("share_parameters", [True, False])
def test_numpy_q_values_equal_the_torch_forward(share_parameters):
    agents = agent_networks(share_parameters)
    obs = np.random.default_rng(0).integers(0, 256, (16, 2, 2, 3), dtype=np.uint8)
    assert agents.evaluates_with_numpy
    with th.no_grad():
        expected = agents(th.as_tensor(obs)).numpy()
    q_values = agents.numpy_q_values(obs)
    assert np.isneginf(q_values[:, 0, 3:]).all() and np.isfinite(q_values[:, 1]).all()
    np.testing.assert_allclose(q_values, expected, rtol=1e-5, atol=1e-6)


def test_numpy_q_values_follow_the_optimizer_and_each_copy_reads_its_own_weights():
    agents = agent_networks(share_parameters=True)
    obs = np.random.default_rng(1).integers(0, 256, (4, 2, 2, 3), dtype=np.uint8)
    before = agents.numpy_q_values(obs)
    target = copy.deepcopy(agents)
    optimizer = th.optim.Adam(agents.parameters(), lr=0.1)
    agents(th.as_tensor(obs))[:, 1].sum().backward()
    optimizer.step()
    with th.no_grad():
        expected = agents(th.as_tensor(obs)).numpy()
    np.testing.assert_allclose(agents.numpy_q_values(obs), expected, rtol=1e-5, atol=1e-6)
    assert not np.allclose(agents.numpy_q_values(obs)[:, 1], before[:, 1])
    np.testing.assert_allclose(target.numpy_q_values(obs), before, rtol=1e-6)
    target.load_state_dict(agents.state_dict())  # in place, as a hard target update
    np.testing.assert_allclose(target.numpy_q_values(obs), expected, rtol=1e-5, atol=1e-6)


def test_only_relu_mlp_agents_act_through_numpy():
    assert not agent_networks(share_parameters=True, activation_fn=th.nn.Tanh).evaluates_with_numpy
    assert not VDN("CnnPolicy", "GridWorldMap1-v0", **SMALL).q_net.agents.evaluates_with_numpy


@pytest.mark.parametrize("algo", ALGOS)
def test_predict_acts_greedily_on_the_torch_q_values(algo):
    model = algo("MlpPolicy", make_vec_env("PredatorPrey-v0", n_envs=1, seed=0), seed=0, **SMALL)
    model.learn(300)
    env = gym.make("PredatorPrey-v0")
    observations = [env.reset(seed=seed)[0] for seed in range(10)]
    batch = {key: np.stack([obs[key] for obs in observations]) for key in observations[0]}
    with th.no_grad():
        greedy = model.q_net(th.as_tensor(batch["obs"])).argmax(dim=2).numpy()
    actions, _ = model.predict(batch, deterministic=True)
    assert np.array_equal(actions, greedy)
    assert np.array_equal(model.predict(observations[3], deterministic=True)[0], greedy[3])


def test_invalid_inputs():
    with pytest.raises(ValueError, match="Unknown loss"):
        VDN("MlpPolicy", grid_team(), loss="l3")
    with pytest.raises(AssertionError, match="MultiDiscrete"):
        VDN("MlpPolicy", "GridWorldMap1Robot1-v0")
    with pytest.raises(ValueError, match="joint adapter"):
        VDN("MlpPolicy", gym.wrappers.FlattenObservation(grid_team()))


def test_sb3_logging_callbacks_and_evaluation(tmp_path):
    model = QMIX("MlpPolicy", "PredatorPrey-v0", **SMALL)
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    eval_callback = EvalCallback(gym.make("PredatorPrey-v0"), eval_freq=200, n_eval_episodes=2,
                                 log_path=str(tmp_path / "eval"), best_model_save_path=str(tmp_path / "best"))
    checkpoint = CheckpointCallback(save_freq=200, save_path=str(tmp_path / "checkpoints"), name_prefix="qmix")
    model.learn(400, callback=[eval_callback, checkpoint], log_interval=1, progress_bar=True)
    assert (tmp_path / "eval" / "evaluations.npz").exists()
    assert (tmp_path / "best" / "best_model.zip").exists()
    assert (tmp_path / "checkpoints" / "qmix_400_steps.zip").exists()
    header = (tmp_path / "log" / "progress.csv").read_text().splitlines()[0].split(",")
    for key in ("rollout/ep_rew_mean", "rollout/exploration_rate", "train/loss", "time/fps"):
        assert key in header
    mean, std = evaluate_policy(model, gym.make("PredatorPrey-v0"), n_eval_episodes=2)
    assert -50 <= mean <= 10 and std >= 0
