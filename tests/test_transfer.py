"""The transfer methods (issue 6): N-step returns, the NSR collector and model, DVFT's loss,
NSR-VFT's phases, save/load and argument checks."""

from __future__ import annotations

import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import LinearSchedule

import sb3_nsr  # noqa: F401  (registers the ids)
from sb3_nsr import DVFTQMIX, DVFTVDN, NSRQMIX, NSRVDN
from sb3_nsr.common.torch_layers import SmallCNN
from sb3_nsr.transfer import NSRCollector, NSRModel, expert_router, n_step_returns
from sb3_nsr.transfer.buffers import ExpertQDictReplayBuffer, ExpertQReplayBufferSamples, RoutedDictReplayBuffer
from sb3_nsr.transfer.handover import large_margin_loss, q_filter
from sb3_nsr.transfer.handover import runs_alone
from stubs import EXPERT_Q, GREEDY, routed_vec_env, stub_experts
from wrappers import NSRRouter
from wrappers.info_keys import EXECUTED_ACTION

SMALL = dict(learning_starts=50, buffer_size=2_000, batch_size=16, train_freq=4, target_update_interval=100)


# ------------------------------------------------------------------------------------------- n-step returns

REWARDS = [-1.0, -1.0, -1.0, 10.0]
VALUES = [1.0, 2.0, 3.0, 4.0, 5.0]  # max_a q(s_t, a) for t = 0 .. 4 (index 4: the state after the last step)


def test_n_step_returns_literal():
    # N = 2, gamma = 0.9: G_0 = -1 - 0.9 = -1.9; G_1 = -1.9; G_2 = -1 + 0.9 * 10 = 8; G_3 = 10 (what is left).
    expected = [-1.9, -1.9, 8.0, 10.0]
    np.testing.assert_allclose(n_step_returns(REWARDS, 0.9, 2), expected)
    # The literal form never bootstraps, truncated or not.
    np.testing.assert_allclose(n_step_returns(REWARDS, 0.9, 2, terminated=False), expected)


def test_n_step_returns_bootstrapped_terminated_versus_truncated():
    # N = 2: + 0.81 * V[t + 2] where t + 2 < T = 4:
    # G_0 = -1.9 + 0.81 * 3 = 0.53; G_1 = -1.9 + 0.81 * 4 = 1.34;
    # G_2: t + N == T: terminated -> 8.0, truncated -> 8 + 0.81 * 5 = 12.05; G_3 = 10 either way (t + N > T).
    terminated = n_step_returns(REWARDS, 0.9, 2, expert_values=VALUES, terminated=True)
    truncated = n_step_returns(REWARDS, 0.9, 2, expert_values=VALUES, terminated=False)
    np.testing.assert_allclose(terminated, [0.53, 1.34, 8.0, 10.0])
    np.testing.assert_allclose(truncated, [0.53, 1.34, 12.05, 10.0])


def test_n_step_returns_window_longer_than_the_episode():
    # N = 10 > T = 4: G_0 = -1 - 0.9 - 0.81 + 0.729 * 10 = 4.58; G_1 = -1 - 0.9 + 0.81 * 10 = 6.2;
    # G_2 = -1 + 9 = 8; G_3 = 10. No window ends at T, so no bootstrap even when truncated.
    expected = [4.58, 6.2, 8.0, 10.0]
    np.testing.assert_allclose(n_step_returns(REWARDS, 0.9, 10), expected)
    np.testing.assert_allclose(n_step_returns(REWARDS, 0.9, 10, expert_values=VALUES, terminated=True), expected)
    np.testing.assert_allclose(n_step_returns(REWARDS, 0.9, 10, expert_values=VALUES, terminated=False), expected)


def test_n_step_returns_window_equal_to_the_episode():
    # N = T = 4: only G_0's window ends at T: literal 4.58, truncated 4.58 + 0.9^4 * 5 = 4.58 + 3.2805 = 7.8605.
    truncated = n_step_returns(REWARDS, 0.9, 4, expert_values=VALUES, terminated=False)
    np.testing.assert_allclose(truncated, [7.8605, 6.2, 8.0, 10.0])
    np.testing.assert_allclose(n_step_returns(REWARDS, 0.9, 4, expert_values=VALUES), [4.58, 6.2, 8.0, 10.0])


def test_n_step_returns_one_step():
    # N = 1: literal = the rewards; bootstrapped = r_t + 0.9 V[t + 1] for t + 1 < 4:
    # -1 + 1.8 = 0.8, -1 + 2.7 = 1.7, -1 + 3.6 = 2.6, then 10 (terminated) or 10 + 0.9 * 5 = 14.5 (truncated).
    np.testing.assert_allclose(n_step_returns(REWARDS, 0.9, 1), REWARDS)
    np.testing.assert_allclose(n_step_returns(REWARDS, 0.9, 1, expert_values=VALUES), [0.8, 1.7, 2.6, 10.0])
    np.testing.assert_allclose(n_step_returns(REWARDS, 0.9, 1, expert_values=VALUES, terminated=False), [0.8, 1.7, 2.6, 14.5])


def test_n_step_returns_needs_the_value_after_the_last_step():
    with pytest.raises(ValueError, match="T \\+ 1"):
        n_step_returns(REWARDS, 0.9, 2, expert_values=VALUES[:4])


# ------------------------------------------------------------------------------------------- collector


def _collector_infos():
    """
    Two envs, two agents, views of shape (2, 3). Env 0: a 3-step episode that terminates at step 2, then an
    unfinished one. Env 1: a 2-step episode truncated at step 1, then an unfinished one.
    Returns the per-step (dones, infos) and the finished episodes as (views, rewards, values, terminated).
    """
    rng = np.random.default_rng(0)
    views = rng.normal(size=(5, 2, 2, 2, 3))  # (step, env, agent, *view)
    rewards = rng.normal(size=(5, 2, 2))
    values = rng.normal(size=(5, 2, 2))
    final = {(2, 0): np.array([7.0, -7.0]), (1, 1): np.array([3.0, 4.0])}
    steps = []
    for t in range(5):
        dones = np.array([t == 2, t == 1])
        infos = []
        for env in range(2):
            info = {"start_local_obs": views[t, env], "rewards": rewards[t, env], "expert_values": values[t, env]}
            if (t, env) in final:
                info["final_expert_values"] = final[(t, env)]
            if (t, env) == (1, 1):
                info["TimeLimit.truncated"] = True
            if (t, env) == (2, 0):
                info["TimeLimit.truncated"] = False
            infos.append(info)
        steps.append((dones, infos))
    # In finishing order: env 1's episode (steps 0-1), then env 0's (steps 0-2).
    episodes = [
        (views[0:2, 1], rewards[0:2, 1], np.concatenate([values[0:2, 1], final[(1, 1)][None]]), False),
        (views[0:3, 0], rewards[0:3, 0], np.concatenate([values[0:3, 0], final[(2, 0)][None]]), True),
    ]
    return steps, episodes


@pytest.mark.parametrize("target", ["bootstrapped", "literal"])
@pytest.mark.parametrize("n_step", [1, 2])
def test_collector_samples_match_n_step_returns(target, n_step):
    steps, episodes = _collector_infos()
    collector = NSRCollector(gamma=0.9, n_step=n_step, target=target)
    for dones, infos in steps:
        collector.add(dones, infos)
    assert collector.n_episodes == 2
    views, targets = collector.samples()
    # 2 + 3 steps of the finished episodes; the unfinished ones (2 steps each) are not returned.
    assert views.shape == (5, 2, 2, 3) and targets.shape == (5, 2)
    expected_views = np.concatenate([episode[0] for episode in episodes])
    np.testing.assert_array_equal(views, expected_views)
    expected_targets = np.concatenate([
        np.stack([
            n_step_returns(r[:, i], 0.9, n_step, v[:, i] if target == "bootstrapped" else None, terminated)
            for i in range(2)
        ], axis=1)
        for _, r, v, terminated in episodes
    ])
    np.testing.assert_allclose(targets, expected_targets, rtol=1e-6)


def test_collector_uses_truncation_and_final_values():
    # One env, one agent, a 2-step episode truncated with N = 2: G_0 = r0 + 0.5 r1 + 0.25 * final.
    collector = NSRCollector(gamma=0.5, n_step=2, target="bootstrapped")
    view = np.zeros((1, 1))
    collector.add(np.array([False]), [{"start_local_obs": view, "rewards": np.array([1.0]), "expert_values": np.array([100.0])}])
    assert collector.n_episodes == 0
    collector.add(np.array([True]), [{"start_local_obs": view, "rewards": np.array([2.0]), "expert_values": np.array([200.0]),
                                      "final_expert_values": np.array([8.0]), "TimeLimit.truncated": True}])
    _, targets = collector.samples()
    # G_0 = 1 + 0.5 * 2 + 0.25 * 8 = 4; G_1 = 2 (window passes the end).
    np.testing.assert_allclose(targets[:, 0], [4.0, 2.0])
    # Terminated: no bootstrap, G_0 = 2.
    collector = NSRCollector(gamma=0.5, n_step=2, target="bootstrapped")
    collector.add(np.array([False]), [{"start_local_obs": view, "rewards": np.array([1.0]), "expert_values": np.array([100.0])}])
    collector.add(np.array([True]), [{"start_local_obs": view, "rewards": np.array([2.0]), "expert_values": np.array([200.0]),
                                      "final_expert_values": np.array([8.0])}])
    np.testing.assert_allclose(collector.samples()[1][:, 0], [2.0, 2.0])


def test_a_robot_s_own_episode_ends_on_its_goal():
    """Robot 1 reaches its goal on the first step of a 3-step episode: from then on the router leaves it out
    (no expert q for DVFT), and its NSR samples stop there, unbootstrapped, as its source task's episode does."""
    router = NSRRouter(gym.make("GridWorldMap1-v0", max_steps=3), experts=stub_experts(), mode="team")
    router.configure(report_start_views=True)
    router.reset(seed=0, options={"positions": {"robot_1": (5, 8), "robot_2": (1, 9)}})
    collector = NSRCollector(gamma=0.9, n_step=1, target="bootstrapped")
    east, south, stop = 2, 1, 4
    for step, action in enumerate([(east, south), (stop, south), (stop, stop)]):
        _, _, terminated, truncated, info = router.step(np.array(action))
        assert info["agents_done"].tolist() == [True, step == 2]  # robot 2's ends with the time limit
        assert info["agents_terminated"].tolist() == [True, False]
        assert np.isnan(info["expert_q_executed"][0]) == (step > 0) and not np.isnan(info["expert_q_executed"][1])
        info["TimeLimit.truncated"] = truncated and not terminated  # what SB3's VecEnv adds
        collector.add(np.array([terminated or truncated]), [info])
    assert truncated and not terminated and info["rewards"][0] == 0
    _, targets = collector.samples()
    # Robot 1: +10 on its goal and nothing after; robot 2: 0 + 0.9 * its stub expert's max q (1.0), truncated.
    np.testing.assert_allclose(targets[:, 0], [10.0, np.nan, np.nan])
    np.testing.assert_allclose(targets[:, 1], [0.9, 0.9, 0.9])


def test_collector_rejects_an_unknown_target():
    with pytest.raises(ValueError, match="target"):
        NSRCollector(0.9, 1, "lambda")


# ------------------------------------------------------------------------------------------- NSR model


def test_nsr_model_fit_reduces_the_loss_and_numpy_matches_torch():
    rng = np.random.default_rng(0)
    space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
    obs = rng.uniform(-1, 1, size=(256, 2, 4)).astype(np.float32)
    targets = np.stack([obs[:, 0].sum(axis=1), 2 * obs[:, 1, 0] - 1], axis=1).astype(np.float32)
    th.manual_seed(0)
    model = NSRModel(space, n_agents=2, net_arch=[32])
    losses = model.fit(obs, targets, n_epochs=30, batch_size=64, learning_rate=1e-2, seed=0)
    assert len(losses) == 30
    assert losses[-1] < 0.05 * losses[0]
    with th.no_grad():
        torch_out = model(th.as_tensor(obs)).numpy()
    assert torch_out.shape == (256, 2)
    assert np.mean((torch_out - targets) ** 2) < 0.05 * np.mean((targets - targets.mean(axis=0)) ** 2)
    for i, network in enumerate(model.numpy_networks()):
        out = network(obs[:, i])
        assert out.shape == (256, 1)
        np.testing.assert_allclose(out[:, 0], torch_out[:, i], rtol=1e-5, atol=1e-6)
    # Seeded fits from the same initialisation are reproducible.
    th.manual_seed(0)
    again = NSRModel(space, n_agents=2, net_arch=[32]).fit(obs, targets, n_epochs=30, batch_size=64, learning_rate=1e-2, seed=0)
    assert again == losses


@pytest.mark.parametrize("extractor", [FlattenExtractor, SmallCNN])
def test_nsr_model_numpy_networks_on_image_views(extractor):
    space = spaces.Box(0, 255, (3, 7, 11), dtype=np.uint8)
    th.manual_seed(1)
    model = NSRModel(space, n_agents=2, net_arch=[16], features_extractor_class=extractor)
    assert model.normalize_images
    views = np.random.default_rng(0).integers(0, 256, size=(8, 2, 3, 7, 11)).astype(np.uint8)
    with th.no_grad():
        torch_out = model(th.as_tensor(views)).numpy()
        # Images are divided by 255 before the networks.
        manual = model.networks[1]["q_net"](model.networks[1]["features_extractor"](th.as_tensor(views[:, 1]).float() / 255))
    np.testing.assert_allclose(torch_out[:, 1], manual[:, 0].numpy(), rtol=1e-6)
    for i, network in enumerate(model.numpy_networks()):
        np.testing.assert_allclose(network(views[:, i])[:, 0], torch_out[:, i], rtol=1e-5, atol=1e-6)


class RecordExecuted(BaseCallback):
    """Records the executed joint actions of the steps the learner stores (phase "learn")."""

    def __init__(self):
        super().__init__()
        self.executed: list[np.ndarray] = []
        self.routed: list[np.ndarray] = []

    def _on_step(self) -> bool:
        # Called before _store_transition and the phase switch: the phase is the one the step is stored under.
        if self.model._current_phase == "learn":
            for info in self.locals["infos"]:
                self.executed.append(np.array(info[EXECUTED_ACTION]))
                self.routed.append(np.array(info["routed"]))
        return True


@pytest.mark.parametrize(("nsr_tau", "routed"), [(1e9, True), (0.0, False)])  # tau 0: only where D is exactly 0
def test_nsr_vdn_buffer_stores_the_executed_action(nsr_tau, routed):
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=nsr_tau, nsr_steps=100, nsr_team_fraction=0.0, seed=0,
                   nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **dict(SMALL, learning_starts=100))
    recorder = RecordExecuted()
    model.learn(300, callback=recorder)
    assert model.nsr_fitted and model.env.get_attr("mode") == ["route"]
    assert model.env.get_attr("tau") == [nsr_tau]
    buffer = model.replay_buffer
    # The NSR phase is not stored: the 200 steps after it are.
    assert buffer.size() == len(recorder.executed) == 200
    stored = buffer.actions[: buffer.size(), 0]
    np.testing.assert_array_equal(stored, np.array(recorder.executed))
    assert np.array(recorder.routed).all() == routed and np.array(recorder.routed).any() == routed
    if routed:  # the experts acted on every step: the buffer holds their greedy actions, not the team's
        assert (stored == GREEDY).all()
    else:
        assert len({tuple(a) for a in stored}) > 1


def test_nsr_bootstrap_executed_values_the_next_state_by_the_routed_action():
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1e9, nsr_steps=100, nsr_team_fraction=0.0, seed=0, nsr_bootstrap="executed",
                   imitation_coef=0.0, nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **dict(SMALL, learning_starts=100))  # TD alone
    model.learn(300)
    buffer = model.replay_buffer
    assert isinstance(buffer, RoutedDictReplayBuffer)
    # Every state is routed (tau is huge): each stored transition says so, with the experts' greedy actions.
    assert buffer.next_routed[: buffer.size(), 0].all()
    assert (buffer.next_expert_actions[: buffer.size(), 0] == GREEDY).all()
    assert (buffer.expert_leads[: buffer.size(), 0] >= 0).all() and buffer.expert_leads[: buffer.size(), 0].any()
    batch = buffer.sample(32)
    expected = model.td_target(batch.rewards, batch.next_observations, batch.dones, th.ones(32, 2),
                               th.as_tensor(np.tile(GREEDY, (32, 1))))  # fmt: skip
    team_value = model.team_value(batch.observations, batch.actions)
    assert th.allclose(model.compute_loss(batch), th.nn.functional.mse_loss(team_value, expected))
    greedy = model.td_target(batch.rewards, batch.next_observations, batch.dones)
    assert not th.allclose(expected, greedy)  # the untrained team's greedy actions are not the experts'


def test_nsr_phase_feeds_the_collector_and_stores_nothing():
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_steps=10**6, delta=0.7, n_step=3, nsr_target="literal",
                   gamma=0.9, seed=0, **SMALL)
    steps = []

    class Record(BaseCallback):
        def _on_step(self):
            dones, infos = self.locals["dones"], self.locals["infos"]
            steps.append((dones.copy(), [{key: np.copy(value) for key, value in info.items() if key != "terminal_observation"}
                                          for info in infos]))
            return True

    model.learn(120, callback=Record())
    assert model._current_phase == "nsr" and not model.nsr_fitted
    router = model.env.envs[0]
    assert (router.mode, router.expert_probability, router.report_start_views) == ("experts", 0.7, True)
    assert model.replay_buffer.size() == 0  # the team does not store the NSR phase
    n_done = sum(int(dones[0]) for dones, _ in steps)
    assert n_done >= 2 and model.nsr_phase.collector.n_episodes == n_done
    # The start views chain: each step starts where the previous one ended (within an episode).
    for (dones, infos), (_, next_infos) in zip(steps, steps[1:]):
        if not dones[0]:
            np.testing.assert_array_equal(next_infos[0]["start_local_obs"], infos[0]["local_obs"])
    reference = NSRCollector(0.9, 3, "literal")
    for dones, infos in steps:
        reference.add(dones, infos)
    views, targets = model.nsr_phase.collector.samples()
    expected_views, expected_targets = reference.samples()
    np.testing.assert_array_equal(views, expected_views)  # (copies taken at each step: no aliasing)
    np.testing.assert_allclose(targets, expected_targets)


def test_nsr_logging(tmp_path):
    from stable_baselines3.common.logger import configure

    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1e9, nsr_steps=100, nsr_team_fraction=0.0, seed=0,
                   nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **SMALL)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(300, log_interval=1)
    lines = (tmp_path / "progress.csv").read_text().splitlines()
    header = lines[0].split(",")
    for key in ("nsr/routed_fraction", "nsr/distance_p10", "nsr/distance_p50", "nsr/distance_p90", "nsr/distance_mean",
                "nsr/fit_loss"):
        assert key in header
    rows = [dict(zip(header, line.split(","))) for line in lines[1:]]
    fractions = [float(row["nsr/routed_fraction"]) for row in rows if row["nsr/routed_fraction"]]
    assert fractions and all(fraction == 1.0 for fraction in fractions)
    assert all(float(row["nsr/distance_p10"]) <= float(row["nsr/distance_p90"]) for row in rows if row["nsr/distance_p10"])
    assert len(model._routed) < 200  # emptied at each dump


def test_a_fitted_nsr_model_learns_without_waiting_for_a_new_nsr_phase(tmp_path):
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_steps=300, seed=0, nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **SMALL)
    model.learn(310)
    model.save(tmp_path / "nsr.zip")
    loaded = NSRVDN.load(tmp_path / "nsr.zip", env=routed_vec_env())
    loaded.learn(200)  # route mode from the first step: 200 stored transitions > learning_starts = 50
    assert loaded._current_phase == "learn" and loaded.replay_buffer.size() == 200
    assert loaded._n_updates > model._n_updates


def test_nsr_tau_is_not_the_soft_update_tau():
    # ``tau`` stays SB3's Polyak coefficient; the routing threshold is ``nsr_tau`` (they once shared a name).
    model = NSRVDN("MlpPolicy", routed_vec_env(), tau=0.5, nsr_tau=3.0, nsr_steps=60, nsr_team_fraction=0.0, seed=0,
                   nsr_kwargs=dict(n_epochs=1, net_arch=[8]), **SMALL)
    assert (model.tau, model.nsr_tau) == (0.5, 3.0)
    model.learn(80)
    assert model.env.get_attr("tau") == [3.0] and model.tau == 0.5
    # Positional arguments keep DQN's order: the fifth is the soft-update tau.
    positional = NSRQMIX("MlpPolicy", routed_vec_env(), 1e-3, 500, 10, 8, 0.25)
    assert (positional.learning_rate, positional.buffer_size, positional.learning_starts, positional.batch_size,
            positional.tau, positional.nsr_tau) == (1e-3, 500, 10, 8, 0.25, "auto")  # nsr_tau: its default


# ------------------------------------------------------------------------------------------- DVFT


def _dvft_with_filled_buffer(alpha=0.3, algo=DVFTVDN):
    model = algo("MlpPolicy", routed_vec_env(), alpha=alpha, pretrain_steps=10**6, seed=0,
                 **dict(SMALL, learning_starts=10**6))
    model.learn(100)
    assert model._current_phase == "pretrain"
    assert model.env.get_attr("mode") == ["experts"]
    assert model.env.get_attr("expert_probability") == [0.9]
    return model


def test_dvft_buffer_keeps_the_experts_q_of_the_executed_actions():
    model = _dvft_with_filled_buffer()
    buffer = model.replay_buffer
    actions = buffer.actions[:100, 0]
    np.testing.assert_allclose(buffer.expert_q_values[:100, 0], EXPERT_Q[[0, 1], actions])
    batch = buffer.sample(16)
    assert isinstance(batch, ExpertQReplayBufferSamples)
    np.testing.assert_allclose(batch.expert_q_values.numpy(), EXPERT_Q[[0, 1], batch.actions.long().numpy()], rtol=1e-6)


def _independent_losses(model, batch):
    """Distillation and TD loss of VDN computed here, without the model's loss code."""
    with th.no_grad():
        q = model.q_net(batch.observations["obs"])  # (B, n_agents, n_actions)
        actions = batch.actions.long()
        rows = th.arange(len(actions))
        chosen = th.stack([q[rows, i, actions[:, i]] for i in range(actions.shape[1])], dim=1)
        q_tot = chosen.sum(dim=1)
        next_online = model.q_net(batch.next_observations["obs"])
        next_target = model.q_net_target(batch.next_observations["obs"])
        next_actions = next_online.argmax(dim=2)  # double Q
        next_chosen = th.stack([next_target[rows, i, next_actions[:, i]] for i in range(actions.shape[1])], dim=1)
        target = batch.rewards[:, 0] + model.gamma * (1 - batch.dones[:, 0]) * next_chosen.sum(dim=1)
        distillation = ((batch.expert_q_values - chosen) ** 2).sum(dim=1).mean()
        td = ((q_tot - target) ** 2).mean()
    return distillation.item(), td.item()


@pytest.mark.parametrize("alpha", [0.3, 0.0, 1.0])
def test_dvft_loss_against_an_independent_computation(alpha):
    model = _dvft_with_filled_buffer(alpha=alpha)
    # Online and target networks differ, so the double-Q target is not trivial.
    with th.no_grad():
        for p in model.q_net_target.parameters():
            p.add_(0.1 * th.randn_like(p))
    sampled = model.replay_buffer.sample(16)
    # A hand-made batch: the sampled transitions with chosen expert q-values and mixed dones.
    expert_q = th.linspace(-2.0, 3.0, 32).reshape(16, 2)
    dones = th.tensor([[1.0], [0.0]] * 8)
    batch = ExpertQReplayBufferSamples(sampled.observations, sampled.actions, sampled.next_observations, dones,
                                       sampled.rewards + 1.0, expert_q)
    distillation, td = _independent_losses(model, batch)
    assert distillation > 0.1 and td > 0.1
    model._current_phase = "pretrain"
    loss = model.compute_loss(batch)
    assert loss.requires_grad
    assert loss.item() == pytest.approx(alpha * distillation + (1 - alpha) * td, rel=1e-5)
    model._current_phase = "learn"
    assert model.compute_loss(batch).item() == pytest.approx(td, rel=1e-5)


def test_dvft_distils_nothing_for_an_agent_whose_episode_is_over():
    model = _dvft_with_filled_buffer(alpha=1.0)
    sampled = model.replay_buffer.sample(16)
    expert_q = th.linspace(-2.0, 3.0, 32).reshape(16, 2)
    expert_q[::2, 0] = th.nan  # robot 1 already on its goal in every other transition
    batch = ExpertQReplayBufferSamples(sampled.observations, sampled.actions, sampled.next_observations,
                                       sampled.dones, sampled.rewards, expert_q)
    with th.no_grad():
        q = model.q_net(batch.observations["obs"])
        chosen = q.gather(2, batch.actions.long().unsqueeze(2)).squeeze(2)
    squared = (expert_q - chosen) ** 2
    expected = (squared[:, 1].sum() + squared[1::2, 0].sum()) / 16
    model._current_phase = "pretrain"
    loss = model.compute_loss(batch)
    assert loss.item() == pytest.approx(expected.item(), rel=1e-5)
    loss.backward()
    assert all(th.isfinite(p.grad).all() for p in model.q_net.parameters() if p.grad is not None)


def test_dvft_phases():
    model = DVFTQMIX("MlpPolicy", routed_vec_env(), pretrain_steps=100, pretrain_epsilon=0.2, seed=0,
                     **dict(SMALL, learning_starts=20))
    recorder, loss_phases = [], []
    compute_loss = model.compute_loss

    def spy(replay_data):
        loss_phases.append(model._current_phase)
        return compute_loss(replay_data)

    model.compute_loss = spy

    class Phase(BaseCallback):
        def _on_step(self):
            recorder.append((self.model._current_phase, self.locals["infos"][0]["routed"].copy()))
            return True

    model.learn(200, callback=Phase())
    assert model._current_phase == "learn" and model.env.get_attr("mode") == ["team"]
    pretrain = np.array([routed for phase, routed in recorder if phase == "pretrain"])
    learn = np.array([routed for phase, routed in recorder if phase == "learn"])
    assert len(pretrain) == 100 and len(learn) == 100
    assert 0.6 < pretrain.mean() < 0.95  # each agent follows its expert w.p. 1 - epsilon = 0.8
    assert not learn.any()
    # Updates ran in both phases (learning_starts = 20, train_freq = 4).
    assert loss_phases.count("pretrain") > 10 and loss_phases.count("learn") > 10
    # The buffer holds the pre-training transitions with their expert q-values, then NaN-free team steps.
    buffer = model.replay_buffer
    assert buffer.size() == 200 and np.isfinite(buffer.expert_q_values[:200]).all()


# ------------------------------------------------------------------------------------------- save / load


def test_nsr_qmix_save_load(tmp_path):
    model = NSRQMIX("MlpPolicy", "GridWorldMap1-v0", tau=0.5, nsr_tau=2.5, nsr_steps=300, nsr_team_fraction=0.0, seed=0,
                    nsr_kwargs=dict(n_epochs=5), **SMALL)
    model.learn(400)
    assert model.nsr_fitted and model.num_timesteps == 400
    model.save(tmp_path / "nsr.zip")
    loaded = NSRQMIX.load(tmp_path / "nsr.zip", env=gym.make("GridWorldMap1-v0"))
    assert loaded.nsr_fitted is True
    assert (loaded.nsr_tau, loaded.tau, loaded.nsr_steps, loaded.nsr_target) == (2.5, 0.5, 300, "bootstrapped")
    for (name, p), (other, q) in zip(model.nsr_model.state_dict().items(), loaded.nsr_model.state_dict().items()):
        assert name == other and th.equal(p, q)
    views = np.random.default_rng(0).integers(0, 256, size=(16, 2, 3, 7, 11)).astype(np.uint8)
    with th.no_grad():
        assert th.equal(model.nsr_model(th.as_tensor(views)), loaded.nsr_model(th.as_tensor(views)))
    for a, b in zip(model.nsr_model.numpy_networks(), loaded.nsr_model.numpy_networks()):
        np.testing.assert_array_equal(a(views[:, 0]), b(views[:, 0]))
    env = gym.make("GridWorldMap1-v0", random_starts=True)
    observations = [env.reset(seed=seed)[0] for seed in range(10)]
    before = [model.predict(obs, deterministic=True)[0] for obs in observations]
    after = [loaded.predict(obs, deterministic=True)[0] for obs in observations]
    np.testing.assert_array_equal(before, after)
    # An evaluation env gets the loaded NSR networks; training goes on in route mode, without a new NSR phase.
    eval_env = make_vec_env("GridWorldMap1-v0", n_envs=1, wrapper_class=expert_router)
    loaded.configure_router(eval_env)
    assert eval_env.get_attr("mode") == ["route"] and eval_env.get_attr("tau") == [2.5]
    loaded.learn(50)
    assert loaded._current_phase == "learn" and loaded.get_env().get_attr("mode") == ["route"]


# ------------------------------------------------------------------------------------------- errors


def test_invalid_arguments():
    env = routed_vec_env()
    with pytest.raises(ValueError, match="nsr_target"):
        NSRVDN("MlpPolicy", env, nsr_target="monte_carlo")
    with pytest.raises(ValueError, match="routing_rule"):
        NSRQMIX("MlpPolicy", env, routing_rule="majority")
    with pytest.raises(ValueError, match="n_step"):
        NSRVDN("MlpPolicy", env, n_step=0)
    with pytest.raises(ValueError, match="nsr_bootstrap must be one of"):
        NSRVDN("MlpPolicy", env, nsr_bootstrap="expected")
    with pytest.raises(ValueError, match="needs a RoutedDictReplayBuffer, got ExpertQDictReplayBuffer"):
        NSRQMIX("MlpPolicy", env, nsr_bootstrap="executed", replay_buffer_class=ExpertQDictReplayBuffer)
    for alpha in (-0.1, 1.5):
        with pytest.raises(ValueError, match="alpha"):
            DVFTVDN("MlpPolicy", env, alpha=alpha)
    with pytest.raises(ValueError, match="wrappers.NSRRouter"):
        NSRVDN("MlpPolicy", make_vec_env("GridWorldMap1-v0", n_envs=2))
    with pytest.raises(ValueError, match="wrappers.NSRRouter"):
        DVFTQMIX("MlpPolicy", make_vec_env("GridWorldMap1-v0", n_envs=1))


class RecordTau(BaseCallback):
    """The routers' tau and the learner's scheduled one, at every step of the learning phase."""

    def __init__(self):
        super().__init__()
        self.pairs: list[tuple[float, float, float]] = []

    def _on_step(self) -> bool:
        if self.model._current_phase == "learn":
            (router_tau,) = self.training_env.get_attr("tau")
            self.pairs.append((self.model._current_progress_remaining, router_tau, self.model.current_nsr_tau))
        return True


def test_a_tau_schedule_reaches_the_router_at_every_step(tmp_path):
    from stable_baselines3.common.logger import configure

    schedule = LinearSchedule(3.0, 0.0, 1.0)  # the zoo's lin_3.0
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=schedule, nsr_steps=100, seed=0,
                   nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **SMALL)  # fmt: skip
    model.set_logger(configure(str(tmp_path), ["csv"]))
    recorder = RecordTau()
    model.learn(300, callback=recorder, log_interval=1)
    # Each step ran with the tau of the progress before it (the learner's _on_step sets the next step's tau,
    # after the callbacks, which still see the progress before the step), and tau went down step by step.
    assert len(recorder.pairs) == 200
    assert all(router_tau == pytest.approx(scheduled) for _, router_tau, scheduled in recorder.pairs)
    assert all(schedule(progress) == pytest.approx(scheduled) for progress, _, scheduled in recorder.pairs)
    assert len({router_tau for _, router_tau, _ in recorder.pairs}) == 200
    assert model.current_nsr_tau == pytest.approx(schedule(model._current_progress_remaining))
    assert model.env.get_attr("tau") == [pytest.approx(model.current_nsr_tau)] and model.current_nsr_tau < 0.05
    taus = [row.split(",") for row in (tmp_path / "progress.csv").read_text().splitlines()]
    column = taus[0].index("nsr/tau")
    logged = [float(row[column]) for row in taus[1:] if row[column]]
    assert len(logged) > 3 and logged == sorted(logged, reverse=True)


def test_two_class_threshold_by_hand():
    from sb3_nsr.transfer.nsr import two_class_threshold

    # Two groups: the split falls between 0.1 and 10, at their geometric mean.
    assert two_class_threshold(np.array([0.1] * 6 + [10.0] * 3)) == pytest.approx(1.0)
    # log D = 0, 0, 1, 5, 6: splitting after 1 gives classes of means 1/3 and 5.5, between-class term
    # 3 * 2 * (1/3 - 5.5)^2 = 160.2, the largest (after 0, 0: 2 * 3 * 4^2 = 96; after 5: 4 * 1 * 4.5^2 = 81;
    # never between the two zeros).
    assert two_class_threshold(np.exp([0.0, 0.0, 1.0, 5.0, 6.0])) == pytest.approx(np.exp(3.0))
    with pytest.raises(ValueError):
        two_class_threshold(np.array([2.0, 2.0]))


def test_nsr_tau_auto_is_chosen_after_the_nsr_phase_and_saved(tmp_path):
    from stable_baselines3.common.logger import configure

    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau="auto", nsr_routed_fraction=None, nsr_outlier_fence=None, nsr_team_fraction=0.0, nsr_steps=100, seed=0,
                   nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **SMALL)  # fmt: skip
    assert np.isnan(model.current_nsr_tau)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(300, log_interval=1)
    tau = model.auto_nsr_tau
    assert tau is not None and 0 < tau < np.inf and model.current_nsr_tau == tau
    assert model.env.get_attr("tau") == [tau]
    header, *rows = [line.split(",") for line in (tmp_path / "progress.csv").read_text().splitlines()]
    assert any(row[header.index("nsr/auto_tau")] == str(tau) for row in rows)
    model.save(tmp_path / "model.zip")
    loaded = NSRVDN.load(tmp_path / "model.zip", env=routed_vec_env())
    assert (loaded.nsr_tau, loaded.auto_nsr_tau) == ("auto", tau)
    with pytest.raises(ValueError, match="auto"):
        NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau="median")


def test_routed_fraction_threshold_by_hand():
    from sb3_nsr.transfer.handover import routed_fraction_threshold

    sorted_d = np.arange(1.0, 11.0)  # D = 1, 2, ..., 10
    assert routed_fraction_threshold(sorted_d, 0.3) == 3.0  # 3 of the 10 states have D <= 3
    assert routed_fraction_threshold(sorted_d, 0.25) == 3.0  # at least a quarter: 3 states
    assert routed_fraction_threshold(sorted_d, 1.0) == 10.0 and routed_fraction_threshold(sorted_d, 0.0) == 0.0
    assert routed_fraction_threshold(sorted_d, 1.2) == 10.0  # above 1: all of them (lin_1.2 holds them all a while)


def test_nsr_routed_fraction_sets_tau_from_the_nsr_phase_and_follows_its_schedule(tmp_path):
    schedule = LinearSchedule(0.9, 0.0, 1.0)
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau="auto", nsr_routed_fraction=schedule, nsr_steps=100, seed=0,
                   nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **SMALL)  # fmt: skip
    model.learn(300)
    distances = model.nsr_phase_distances
    assert distances is not None and len(distances) > 50 and (np.diff(distances) >= 0).all()
    # At the end of training the schedule reaches 0: nothing is routed; the routers got it.
    assert model._current_progress_remaining == 0.0 and model.current_nsr_tau == 0.0
    assert model.env.get_attr("tau") == [0.0]
    # Half-way: the D under which 45% of the NSR phase's states lie.
    model._current_progress_remaining = 0.5
    assert model.current_nsr_tau == distances[int(np.ceil(0.45 * len(distances))) - 1]
    assert model.auto_nsr_tau > model.current_nsr_tau  # chosen at the end of the NSR phase, at a larger fraction
    model.save(tmp_path / "model.zip")
    loaded = NSRVDN.load(tmp_path / "model.zip", env=routed_vec_env())
    np.testing.assert_array_equal(loaded.nsr_phase_distances, distances)
    # A fixed tau is the paper's: the fraction and the fence, which choose an auto tau, are then not used.
    fixed = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1.0, nsr_routed_fraction=0.5, nsr_outlier_fence=3.0)
    assert fixed.current_nsr_tau == 1.0


def test_runs_alone_hands_out_the_fraction_of_the_episode_slots_by_hand():
    # floor((j + 1) f) > floor(j f): with f = 1/4, slots 3 and 7 (floor goes 0, 0, 0, 1, 1, 1, 1, 2).
    assert [runs_alone(j, 0.25) for j in range(8)] == [False, False, False, True] * 2
    assert [runs_alone(j, 0.5) for j in range(6)] == [False, True] * 3
    assert not any(runs_alone(j, 0.0) for j in range(10))
    # 0.4: floor(0.4 j) = 0, 0, 0, 1, 1, 2 for j = 0 .. 5, so slots 2 and 4 of every 5.
    assert [runs_alone(j, 0.4) for j in range(5)] == [False, False, True, False, True]


def test_team_episodes_run_without_the_router_after_the_nsr_phase(tmp_path):
    model = NSRVDN("MlpPolicy", routed_vec_env(n_envs=4), nsr_tau=1e9, nsr_team_fraction=0.5, nsr_steps=200, seed=0,
                   nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **SMALL)  # fmt: skip
    model.learn(80)
    assert model.env.get_attr("mode") == ["experts"] * 4  # the NSR phase takes every env's episodes
    model.learn(600, reset_num_timesteps=False)
    # Slots j = episode * 4 + env: with half of them the team's, envs 1 and 3 run alone episode after episode.
    assert model.env.get_attr("mode") == ["route", "team", "route", "team"]
    buffer = model.replay_buffer
    routed = buffer.routed[: buffer.size()]
    # tau is huge: the routed envs hand every step to the experts, the team's envs none.
    assert routed[:, [0, 2]].all() and not routed[:, [1, 3]].any()
    assert (buffer.actions[: buffer.size(), [0, 2]] == GREEDY).all()
    assert len({tuple(a) for a in buffer.actions[: buffer.size(), 1]}) > 1  # the team's own, exploring, actions
    assert model.routed_fraction == pytest.approx(1 / 2)
    model.save(tmp_path / "model.zip")
    loaded = NSRVDN.load(tmp_path / "model.zip", env=routed_vec_env(n_envs=4))
    loaded.learn(4, reset_num_timesteps=False)
    assert loaded.nsr_team_fraction == 0.5 and loaded.env.get_attr("mode") == ["route", "team", "route", "team"]
    np.testing.assert_array_equal(loaded.nsr_team_episodes, model.nsr_team_episodes)
    with pytest.raises(ValueError, match=r"nsr_team_fraction must be in \[0, 1\)"):
        NSRVDN("MlpPolicy", routed_vec_env(n_envs=4), nsr_team_fraction=1.0)


def test_team_episodes_with_one_env_alternate_with_routed_ones():
    model = NSRVDN("MlpPolicy", routed_vec_env(n_envs=1), nsr_tau=1e9, nsr_team_fraction=0.5, nsr_steps=150, seed=0,
                   nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **SMALL)  # fmt: skip
    model.learn(150 + 6 * 50)  # the NSR phase's three 50-step episodes (the time limit), then six more
    buffer = model.replay_buffer
    ends = np.flatnonzero(buffer.dones[: buffer.size(), 0]) + 1
    episodes = np.split(buffer.routed[: buffer.size(), 0], ends)[: len(ends)]  # the finished ones
    assert len(episodes) == 6 and all(len(e) == 50 for e in episodes)
    # Slot j = episode (one env): the first episode after the phase is routed, the next the team's, and so on.
    assert [bool(e.all()) for e in episodes] == [True, False] * 3
    assert [bool(e.any()) for e in episodes] == [True, False] * 3
    assert model.nsr_team_episodes.tolist() == [6]


def test_a_model_saved_with_a_count_of_team_envs_loads_with_their_fraction(tmp_path):
    model = NSRVDN("MlpPolicy", routed_vec_env(n_envs=4), nsr_steps=200, seed=0, **SMALL)
    model.save(tmp_path / "model.zip")
    # What a zip of before nsr_team_fraction holds: the handover's choices as flat attributes, and a count of
    # team envs, nsr_team_envs.
    with zipfile.ZipFile(tmp_path / "model.zip") as old:
        files = {name: old.read(name) for name in old.namelist()}
    data = json.loads(files["data"])
    del data["handover"]
    data.update(nsr_tau=0.25, imitation_coef=0.5, expert_margin=0.8, nsr_team_envs=2)
    files["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(tmp_path / "old.zip", "w") as new:
        for name, content in files.items():
            new.writestr(name, content)
    loaded = NSRVDN.load(tmp_path / "old.zip", env=routed_vec_env(n_envs=4))
    assert loaded.nsr_team_fraction == 0.5 and not hasattr(loaded, "nsr_team_envs")
    assert (loaded.handover.tau, loaded.handover.imitation_coef, loaded.nsr_tau) == (0.25, 0.5, 0.25)
    # What such a zip does not hold it did as the paper's NSR-VFT, not as the classes' defaults now do.
    assert loaded.nsr_routed_fraction is None and loaded.nsr_outlier_fence is None
    data.pop("nsr_team_envs")  # a zip of before the team's own episodes: every episode routed
    files["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(tmp_path / "older.zip", "w") as new:
        for name, content in files.items():
            new.writestr(name, content)
    assert NSRVDN.load(tmp_path / "older.zip", env=routed_vec_env(n_envs=4)).nsr_team_fraction == 0.0


def test_the_flat_handover_attributes_are_the_handovers_fields(tmp_path):
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=0.5, imitation_q_filter=True, seed=0, **SMALL)
    assert (model.handover.tau, model.handover.q_filter) == (0.5, True)
    model.nsr_tau = 0.75  # written through to the handover
    assert model.handover.tau == 0.75 and "nsr_tau" not in vars(model)
    model.save(tmp_path / "model.zip")
    assert NSRVDN.load(tmp_path / "model.zip").nsr_tau == 0.75
    loaded = NSRVDN.load(tmp_path / "model.zip", nsr_tau=0.125)  # SB3's load() sets its keyword arguments in __dict__
    assert (loaded.handover.tau, loaded.current_nsr_tau) == (0.125, 0.125) and "nsr_tau" not in vars(loaded)


# ------------------------------------------------------------------------------------------- imitation on routed steps
def test_large_margin_loss_by_hand():
    from sb3_nsr.transfer.handover import large_margin_loss

    values = th.tensor([[[1.0, 2.0, 0.5], [3.0, 1.0, 2.5]],
                        [[0.0, 9.0, 0.0], [3.0, 1.0, 2.0]]])  # fmt: skip
    actions = th.tensor([[0, 0], [0, 0]])
    routed = th.tensor([[1.0, 1.0], [0.0, 1.0]])  # the first agent of the second transition acted on its own
    # max_a(q + 0.8 [a != a_E]) - q(a_E): 2.8 - 1.0 = 1.8 and 3.3 - 3.0 = 0.3; the last pair leads by 1 >= 0.8: 0.
    loss = large_margin_loss(values, actions, routed, margin=0.8)
    assert loss.item() == pytest.approx((1.8 + 0.3 + 0.0) / 3)
    assert large_margin_loss(values, actions, th.zeros(2, 2), margin=0.8).item() == 0.0  # nothing routed


def test_q_filter_and_the_filtered_margin_by_hand():
    # The critic's (target network's) values: agent 0 of transition 0 values the expert's action 0 best (2 >= 1, 0);
    # agent 1 values action 2 above the expert's 0 (3 > 1): that pair is the team's. Transition 1: agent 0 ties
    # (1 = 1: kept), agent 1 was not routed (its own action).
    critic = th.tensor([[[2.0, 1.0, 0.0], [1.0, 0.0, 3.0]],
                        [[1.0, 1.0, 0.0], [0.0, 5.0, 0.0]]])  # fmt: skip
    actions = th.tensor([[0, 0], [0, 1]])
    routed = th.tensor([[1.0, 1.0], [1.0, 0.0]])
    kept = q_filter(critic, actions, routed)
    assert kept.tolist() == [[1.0, 0.0], [1.0, 0.0]]
    # The margin over the kept pairs only, on the online values: pair (0, 0): max(1, 2 + 0.8, 0.5 + 0.8) - 1 = 1.8;
    # pair (1, 0): max(0, 9.8, 0.8) - 0 = 9.8; the dropped pair (0, 1), whose gap would be 0.3, counts for nothing.
    online = th.tensor([[[1.0, 2.0, 0.5], [3.0, 1.0, 2.5]],
                        [[0.0, 9.0, 0.0], [3.0, 1.0, 2.0]]])  # fmt: skip
    assert large_margin_loss(online, actions, kept, margin=0.8).item() == pytest.approx((1.8 + 9.8) / 2)


def test_the_q_filtered_margin_lets_go_where_the_critic_prefers_another_action():
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1e9, nsr_steps=100, nsr_team_fraction=0.0, seed=0, nsr_bootstrap="greedy",
                   imitation_coef=1.0, imitation_q_filter=True, expert_margin=0.8, nsr_kwargs=dict(n_epochs=2, net_arch=[8]),
                   **dict(SMALL, learning_starts=100))  # fmt: skip
    model.learn(300)
    th.manual_seed(0)
    batch = model.replay_buffer.sample(32)
    with th.no_grad():
        online = model.q_net(batch.observations["obs"])
        kept = q_filter(model.q_net_target(batch.observations["obs"]), batch.actions, batch.routed)
        filtered = large_margin_loss(online, batch.actions, kept, model.expert_margin)
    # Every step routed, so the filter alone decides which pairs keep the margin, and it drops some of them.
    assert batch.routed.all() and 0 < kept.sum() < batch.routed.sum()
    model.imitation_q_filter = False
    unfiltered = model.compute_loss(batch).item()
    model.imitation_q_filter = True
    assert model.compute_loss(batch).item() != pytest.approx(unfiltered)
    model.imitation_coef = 0.0
    td = model.compute_loss(batch).item()
    model.imitation_coef = 1.0
    assert model.compute_loss(batch).item() == pytest.approx(td + filtered.item(), rel=1e-6)


def test_the_buffer_keeps_which_agents_were_routed():
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1e9, nsr_steps=100, seed=0, nsr_bootstrap="greedy",
                   imitation_coef=1.0, nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **dict(SMALL, learning_starts=100))  # fmt: skip
    recorder = RecordExecuted()
    model.learn(300, callback=recorder)
    assert isinstance(model.replay_buffer, RoutedDictReplayBuffer)  # imitation needs the flags, even with greedy targets
    np.testing.assert_array_equal(model.replay_buffer.routed[: model.replay_buffer.size(), 0], np.array(recorder.routed))


def test_imitation_makes_the_team_choose_the_experts_actions_where_they_acted():
    """Every step routed: the team's greedy actions become the experts' (GREEDY), which TD alone never teaches."""

    def greedy_agreement(imitation_coef: float) -> float:
        model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1e9, nsr_steps=100, nsr_team_fraction=0.0, seed=0, nsr_bootstrap="greedy",
                       imitation_coef=imitation_coef, nsr_kwargs=dict(n_epochs=2, net_arch=[8]),
                       **dict(SMALL, learning_starts=100, train_freq=1))  # fmt: skip
        model.learn(1_100)
        buffer = model.replay_buffer
        observations = {key: th.as_tensor(value[: buffer.size(), 0]) for key, value in buffer.observations.items()}
        with th.no_grad():
            team_actions = model.q_net(observations["obs"]).argmax(dim=2).numpy()
        return float((team_actions == GREEDY).mean())

    assert greedy_agreement(1.0) > 0.95
    assert greedy_agreement(0.0) < 0.8


def test_without_imitation_the_loss_is_the_td_loss_alone():
    from sb3_nsr.common.value_decomposition import LOSSES, ValueDecomposition

    for bootstrap in ("greedy", "executed"):
        model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1.0, nsr_steps=100, seed=0, nsr_bootstrap=bootstrap,
                       replay_buffer_class=RoutedDictReplayBuffer, nsr_kwargs=dict(n_epochs=2, net_arch=[8]),
                       **dict(SMALL, learning_starts=100))  # fmt: skip
        model.learn(300)
        th.manual_seed(0)
        batch = model.replay_buffer.sample(32)
        with th.no_grad():
            loss = model.compute_loss(batch)
            if bootstrap == "greedy":
                expected = ValueDecomposition.compute_loss(model, batch)
            else:
                target = model.td_target(batch.rewards, batch.next_observations, batch.dones, imposed=batch.next_routed,
                                         imposed_actions=batch.next_expert_actions)  # fmt: skip
                expected = LOSSES[model.loss](model.team_value(batch.observations, batch.actions), target)
        assert loss.item() == expected.item()


def test_a_decaying_imitation_coef_weighs_the_margin_by_its_value_now():
    from sb3_nsr.common.value_decomposition import ValueDecomposition
    from sb3_nsr.transfer.handover import large_margin_loss

    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1e9, nsr_steps=100, seed=0, nsr_bootstrap="greedy",
                   imitation_coef=LinearSchedule(1.0, 0.0, 1.0), expert_margin=0.8, nsr_kwargs=dict(n_epochs=2, net_arch=[8]),
                   **dict(SMALL, learning_starts=100))  # fmt: skip
    assert isinstance(model.replay_buffer, RoutedDictReplayBuffer)  # a schedule imitates: it needs the flags
    model.learn(300)
    th.manual_seed(0)
    batch = model.replay_buffer.sample(32)
    with th.no_grad():
        td = ValueDecomposition.compute_loss(model, batch)  # the greedy target: plain TD
        margin = large_margin_loss(model.q_net(batch.observations["obs"]), batch.actions, batch.routed, model.expert_margin)
        assert margin.item() > 0
        for progress_remaining in (0.75, 0.0):
            model._current_progress_remaining = progress_remaining
            expected = td + progress_remaining * margin
            assert model.compute_loss(batch).item() == pytest.approx(expected.item(), rel=1e-6)


# ------------------------------------------------------------------------------------------- an NSR phase that ends early
def test_collector_samples_of_chosen_episodes():
    steps, episodes = _collector_infos()
    collector = NSRCollector(gamma=0.9, n_step=1, target="literal")
    for dones, infos in steps:
        collector.add(dones, infos)
    views, targets = collector.samples([1])  # the second episode to finish only
    np.testing.assert_array_equal(views, episodes[1][0])
    np.testing.assert_array_equal(targets, collector.samples()[1][2:])


def test_nsr_model_loss_is_the_mean_squared_error_of_the_known_targets():
    space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
    th.manual_seed(0)
    model = NSRModel(space, n_agents=2, net_arch=[8])
    obs = np.random.default_rng(0).uniform(-1, 1, size=(5, 2, 3)).astype(np.float32)
    targets = np.array([[1.0, np.nan], [0.0, 2.0], [-1.0, 1.0], [np.nan, np.nan], [3.0, 0.5]], dtype=np.float32)
    with th.no_grad():
        predicted = model(th.as_tensor(obs)).numpy()
    known = ~np.isnan(targets)
    expected = np.mean((predicted[known] - targets[known]) ** 2)  # 7 known targets of 10
    assert model.loss(obs, targets, batch_size=2) == pytest.approx(expected, rel=1e-6)


class SpyFits(BaseCallback):
    """Every NSR fit: its samples, the collector's samples then, and those of every HOLDOUT_EVERY-th episode."""

    def __init__(self):
        super().__init__()
        self.fits: list[tuple[int, int, int]] = []

    def _on_training_start(self) -> None:
        from sb3_nsr.transfer.nsr_phase import HOLDOUT_EVERY

        nsr_model, fits = self.model.nsr_model, self.fits
        fit = nsr_model.fit

        def spied(views, targets, **kwargs):
            collector = self.model.nsr_phase.collector
            held_out = range(HOLDOUT_EVERY - 1, collector.n_episodes, HOLDOUT_EVERY)
            fits.append((len(views), len(collector.samples()[0]), len(collector.samples(held_out)[0]) if held_out else 0))
            return fit(views, targets, **kwargs)

        nsr_model.fit = spied

    def _on_step(self) -> bool:
        return True


def test_the_nsr_phase_ends_once_the_held_out_loss_stops_improving(tmp_path):
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1.0, nsr_steps=20_000, nsr_patience=1, nsr_check_freq=100,
                   seed=0, nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **SMALL)  # fmt: skip
    spy = SpyFits()
    model.learn(6_000, callback=spy)
    steps, losses = model.nsr_check_steps, model.nsr_holdout_losses
    # It stopped at the first check whose loss was no better than the best before it, and not before.
    assert losses[-1] >= min(losses[:-1]) and all(losses[k] < min(losses[:k]) for k in range(1, len(losses) - 1))
    assert model.nsr_phase_end == steps[-1] == model.nsr_phase_steps < 6_000 and model.nsr_fitted
    assert all(b - a >= 100 for a, b in zip(steps, steps[1:]))
    # Every check fitted on the episodes but the held-out ones; the final fit took them all.
    assert len(spy.fits) == len(steps) + 1
    for n_samples, collected, held_out in spy.fits[:-1]:
        assert held_out > 0 and n_samples == collected - held_out
    assert spy.fits[-1][0] == spy.fits[-1][1]
    # The team learned from the phase's end on: every agent step after it counted.
    assert model.learning_agent_steps == 2 * (6_000 - model.nsr_phase_end)
    model.save(tmp_path / "model.zip")
    loaded = NSRVDN.load(tmp_path / "model.zip", env=routed_vec_env())
    assert (loaded.nsr_check_steps, loaded.nsr_holdout_losses, loaded.nsr_phase_end) == (steps, losses, model.nsr_phase_end)


def test_without_patience_or_past_its_cap_the_nsr_phase_takes_nsr_steps():
    for patience in (None, 1_000):
        model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1.0, nsr_steps=300, nsr_patience=patience, nsr_check_freq=100,
                       seed=0, nsr_kwargs=dict(n_epochs=2, net_arch=[8]), **SMALL)  # fmt: skip
        model.learn(500)
        assert model.nsr_phase_end is None and model.nsr_phase_steps == 300
        assert model.learning_agent_steps == 2 * 200
        assert (len(model.nsr_check_steps) > 0) == (patience is not None)


def test_the_team_s_exploration_runs_over_the_steps_after_the_nsr_phase(tmp_path):
    # 1,000 steps, a phase of 200: epsilon goes from 1.0 at step 200 down to 0.05 over 0.5 * 800 = 400 steps.
    model = NSRVDN("MlpPolicy", routed_vec_env(), nsr_tau=1.0, nsr_steps=200, nsr_patience=None, exploration_fraction=0.5,
                   seed=0, nsr_kwargs=dict(n_epochs=1, net_arch=[8]), **SMALL)  # fmt: skip
    rates = {}

    class Rates(BaseCallback):
        def _on_step(self) -> bool:
            rates[self.num_timesteps] = self.model.exploration_rate  # what this step's action was drawn with
            return True

    model.learn(1_000, callback=Rates())
    assert model.team_start_step == 200
    assert rates[150] == 1.0  # the team has not acted yet
    # Each step's epsilon is set after the step before it: step 401's from 200 steps of the team's.
    assert rates[201] == 1.0 and rates[401] == pytest.approx(1.0 - 0.95 * 200 / 400)  # half way down: 0.525
    assert rates[601] == pytest.approx(0.05) and rates[1_000] == pytest.approx(0.05)
    # Going on from a save (reset_num_timesteps=False) keeps the schedule; a new run starts it again.
    model.save(tmp_path / "model.zip")
    loaded = NSRVDN.load(tmp_path / "model.zip", env=routed_vec_env())
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.team_start_step == 200 and loaded.exploration_rate == pytest.approx(0.05)
    rates.clear()
    loaded.learn(100, callback=Rates())  # the phase is over: the team acts from step 0, down over 50 steps
    assert loaded.team_start_step == 0 and rates[26] == pytest.approx(1.0 - 0.95 * 25 / 50)
