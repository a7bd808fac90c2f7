"""The state-by-state handover (issue 30, item 3): the router's rule on the team's critic, the critic's snapshot,
the distillation of the experts' values at the NSR phase's end, and the learner that joins them."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

import sb3_nsr  # noqa: F401  (registers the ids)
from sb3_nsr import NSRQMIX, NSRVDN
from sb3_nsr.common.torch_layers import SmallCNN
from sb3_nsr.transfer.handover import ExpertValueDistillation, TeamCritic
from wrappers import NSRRouter
from wrappers.info_keys import START_EXPERT_Q_VALUES

# The experts' q-values (agent 0: greedy 3; agent 1: greedy 0, and action 4 valued as high) and NSR values that
# make D = |R - max q| = [0.5, 2.0].
EXPERT_Q = np.array([[0.0, 0.2, 0.4, 1.0, 0.1], [1.0, 0.0, -0.5, 0.3, 1.0]])
NSR_VALUES = [1.5, 3.0]
TEAM_ACTION = np.array([1, 2])


class Constant:
    """A network with fixed outputs; counts its calls."""

    def __init__(self, outputs):
        self.outputs = np.asarray(outputs, dtype=np.float64)
        self.calls = 0

    def __call__(self, batch):
        self.calls += 1
        return np.tile(self.outputs, (len(batch),) + (1,) * self.outputs.ndim)


def critic_preferring(action_0: int, action_1: int) -> Constant:
    """A team critic whose greedy actions are ``action_0`` and ``action_1``."""
    values = np.zeros((2, 5))
    values[0, action_0] = values[1, action_1] = 1.0
    return Constant(values)


def make_router(tau: float = 10.0, rule: str = "joint", critic=None) -> NSRRouter:
    experts = [Constant(EXPERT_Q[0]), Constant(EXPERT_Q[1])]
    nsr = [Constant([NSR_VALUES[0]]), Constant([NSR_VALUES[1]])]
    return NSRRouter(gym.make("GridWorldMap1-v0"), experts=experts, nsr_networks=nsr, tau=tau, rule=rule, mode="route",
                     team_critic=critic)  # fmt: skip


@pytest.mark.parametrize(
    ("team_greedy", "rule", "routed"),
    [
        ((3, 0), "joint", [True, True]),  # the team's greedy actions are the experts': both routed
        ((3, 4), "joint", [True, True]),  # agent 1's expert values action 4 as high as its greedy 0: agreeing
        ((2, 0), "joint", [False, False]),  # agent 0's expert values 2 at 0.4 < 1.0: taken over, so the whole team acts
        ((2, 0), "per_agent", [False, True]),  # only agent 0 acts on its own
        ((3, 1), "per_agent", [True, False]),
    ],
)
def test_the_router_hands_over_where_the_team_s_critic_disagrees_with_the_expert(team_greedy, rule, routed):
    router = make_router(rule=rule, critic=critic_preferring(*team_greedy))
    router.reset(seed=0)
    info = router.step(TEAM_ACTION)[4]
    assert info["routed"].tolist() == routed
    np.testing.assert_array_equal(info["executed_action"], np.where(routed, EXPERT_Q.argmax(axis=1), TEAM_ACTION))
    np.testing.assert_allclose(info["nsr_distance"], [0.5, 2.0])  # D is reported as without a critic


def test_the_critic_is_asked_only_where_d_routes_and_never_for_a_finished_agent():
    critic = critic_preferring(2, 1)  # disagrees with both experts
    router = make_router(tau=1.0, rule="joint", critic=critic)  # max D = 2 > 1: D routes no one
    router.reset(seed=0)
    assert not router.step(TEAM_ACTION)[4]["routed"].any()
    assert critic.calls == 0
    # Per agent, D routes agent 0 (0.5 <= 1): the critic is asked, and takes it over.
    router.configure(rule="per_agent")
    assert router.step(TEAM_ACTION)[4]["routed"].tolist() == [False, False]
    assert critic.calls > 0
    np.testing.assert_array_equal(router.taken_over(np.zeros((2, 1)), EXPERT_Q, np.array([False, True])), [True, False])


def test_a_new_critic_takes_effect_from_the_next_state_on():
    router = make_router(critic=critic_preferring(3, 0))
    router.reset(seed=0)
    first = router.step(TEAM_ACTION)[4]
    assert first["next_routed"].all()
    router.set_team_critic(critic_preferring(2, 0))
    second = router.step(TEAM_ACTION)[4]
    assert second["routed"].all()  # as announced at the last step
    assert not second["next_routed"].any()
    assert not router.step(TEAM_ACTION)[4]["routed"].any()
    router.set_team_critic(None)  # D alone again
    router.step(TEAM_ACTION)
    assert router.step(TEAM_ACTION)[4]["routed"].all()


def test_the_nsr_phase_reports_the_experts_q_values_at_the_start_state():
    router = make_router()
    router.set_mode("experts", 1.0)
    router.configure(report_start_views=True)
    router.reset(seed=0)
    np.testing.assert_allclose(router.step(TEAM_ACTION)[4][START_EXPERT_Q_VALUES], EXPERT_Q)


@pytest.mark.parametrize("cnn", [False, True])
def test_the_team_critic_is_a_pickling_snapshot_of_the_agent_networks(cnn):
    policy_kwargs = dict(features_extractor_class=SmallCNN) if cnn else {}
    model = NSRVDN("MlpPolicy", "GridWorldMap1-v0", policy_kwargs=policy_kwargs, nsr_steps=100, seed=0)
    agents = model.q_net_target.agents
    critic = TeamCritic(agents)
    obs = np.stack([model.observation_space["obs"].sample() for _ in range(3)])
    with th.no_grad():
        expected = agents(th.as_tensor(obs)).numpy()
    np.testing.assert_allclose(critic(obs), expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(pickle.loads(pickle.dumps(critic))(obs), expected, rtol=1e-5, atol=1e-6)
    with th.no_grad():
        next(agents.parameters()).add_(1.0)
    np.testing.assert_allclose(critic(obs), expected, rtol=1e-5, atol=1e-6)  # a snapshot: later updates do not show


class Biases(th.nn.Module):
    """Agent networks whose q-values are their biases, whatever the observation: (n_agents, n_actions)."""

    def __init__(self, n_agents: int, n_actions: int) -> None:
        super().__init__()
        self.bias = th.nn.Parameter(th.zeros(n_agents, n_actions))

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.bias.expand(len(obs), -1, -1)


def test_the_distillation_loss_by_hand_and_its_fit():
    distillation = ExpertValueDistillation()
    # Agent 0's expert values 1 and 3; agent 1's own episode is over (NaN): nothing to fit there.
    distillation.add(np.zeros((2, 4)), np.array([[1.0, 3.0], [np.nan, np.nan]]))
    agents = Biases(2, 2)
    losses = []
    loss = distillation.fit(agents, lambda loss: losses.append(loss.item()), n_steps=1, batch_size=4, seed=0)
    assert loss == pytest.approx((1.0**2 + 3.0**2) / 2)  # the mean over the known entries
    assert losses == [loss]
    optimizer = th.optim.Adam(agents.parameters(), lr=0.05)

    def step(loss: th.Tensor) -> None:
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    distillation.fit(agents, step, n_steps=300, batch_size=4, seed=0)
    np.testing.assert_allclose(agents.bias.detach()[0].numpy(), [1.0, 3.0], atol=0.05)
    np.testing.assert_array_equal(agents.bias.detach()[1].numpy(), [0.0, 0.0])  # no gradient where unknown


def test_distilling_the_experts_lead_only_by_hand():
    distillation = ExpertValueDistillation()
    distillation.add(np.zeros((2, 4)), np.array([[1.0, 3.0], [np.nan, np.nan]]))  # agent 0's expert: greedy 1
    agents = Biases(2, 2)
    # At zero values: max_a [q(a) + 0.8 (a != 1)] - q(1) = 0.8, over the one agent whose episode is on.
    loss = distillation.fit(agents, lambda loss: None, n_steps=1, batch_size=4, target="lead", margin=0.8, seed=0)
    assert loss == pytest.approx(0.8)
    optimizer = th.optim.SGD(agents.parameters(), lr=0.1)

    def step(loss: th.Tensor) -> None:
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    distillation.fit(agents, step, n_steps=100, batch_size=4, target="lead", margin=0.8, seed=0)
    # Each step moves the two values 0.1 apart each way until the lead is the margin; then the loss is 0.
    lead = agents.bias.detach()[0, 1] - agents.bias.detach()[0, 0]
    assert 0.8 - 1e-5 <= lead.item() <= 1.0 + 1e-5
    assert distillation.fit(agents, lambda loss: None, n_steps=1, batch_size=4, target="lead", seed=0) == pytest.approx(0.0, abs=1e-5)
    np.testing.assert_array_equal(agents.bias.detach()[1].numpy(), [0.0, 0.0])
    with pytest.raises(ValueError, match="target"):
        distillation.fit(agents, step, n_steps=1, batch_size=4, target="actions")


def stub_expert_router(env: gym.Env) -> NSRRouter:
    return NSRRouter(env, experts=[Constant(EXPERT_Q[0]), Constant(EXPERT_Q[1])])


@pytest.mark.parametrize("algo", [NSRVDN, NSRQMIX])
def test_the_critic_handover_distils_the_experts_and_gives_the_routers_the_target_critic(algo, tmp_path):
    env = make_vec_env("GridWorldMap1-v0", n_envs=2, seed=0, wrapper_class=stub_expert_router)
    model = algo("MlpPolicy", env, nsr_handover="critic", nsr_distil_steps=400, nsr_steps=200, nsr_patience=None,
                 learning_starts=10_000, target_update_interval=100, learning_rate=1e-2, seed=0)  # fmt: skip
    model.learn(300)
    assert len(model.nsr_distillation) == 0  # emptied once fitted
    obs = model.env.reset()["obs"]
    with th.no_grad():
        online = model.q_net.agents(th.as_tensor(obs)).numpy()
        target = model.q_net_target.agents(th.as_tensor(obs)).numpy()
    # The experts' q-values are the same everywhere: the team's agent networks now give them (learning has not
    # started: learning_starts), and the target network is synchronised.
    np.testing.assert_allclose(online, np.broadcast_to(EXPERT_Q, online.shape), atol=0.1)
    np.testing.assert_allclose(target, online, atol=1e-6)
    for critic in model.env.get_attr("team_critic"):
        assert isinstance(critic, TeamCritic)
        np.testing.assert_allclose(critic(obs), target, atol=1e-5)
    model.save(tmp_path / "model")
    loaded = algo.load(tmp_path / "model", env=make_vec_env("GridWorldMap1-v0", n_envs=1, seed=0, wrapper_class=stub_expert_router))
    assert (loaded.nsr_handover, loaded.nsr_distil_steps) == ("critic", 400)
    loaded.configure_router(loaded.env)
    assert isinstance(loaded.env.get_attr("team_critic")[0], TeamCritic)


def test_the_routers_get_a_new_critic_at_every_target_update():
    env = make_vec_env("GridWorldMap1-v0", n_envs=2, seed=0, wrapper_class=stub_expert_router)
    model = NSRVDN("MlpPolicy", env, nsr_handover="critic", nsr_steps=100, nsr_patience=None, learning_starts=100,
                   target_update_interval=50, seed=0)  # fmt: skip
    model.learn(140)
    first = model.env.get_attr("team_critic")[0]
    model.learn(60, reset_num_timesteps=False)  # one target update later (every 25 calls of 2 envs)
    second = model.env.get_attr("team_critic")[0]
    assert second is not first
    obs = model.env.reset()["obs"]
    with th.no_grad():
        np.testing.assert_allclose(second(obs), model.q_net_target.agents(th.as_tensor(obs)).numpy(), atol=1e-5)


def test_invalid_handover_arguments():
    with pytest.raises(ValueError, match="nsr_handover"):
        NSRVDN("MlpPolicy", "GridWorldMap1-v0", nsr_handover="values")
    with pytest.raises(ValueError, match="nsr_distil_steps"):
        NSRVDN("MlpPolicy", "GridWorldMap1-v0", nsr_distil_steps=-1)
    with pytest.raises(ValueError, match="nsr_distil_target"):
        NSRVDN("MlpPolicy", "GridWorldMap1-v0", nsr_distil_target="actions")


def test_the_handover_s_margin_with_and_without_its_q_filter_by_hand():
    from sb3_nsr.transfer.handover import Handover

    # One transition, two agents, both routed: agent 0's expert chose action 0, agent 1's action 1.
    values = th.tensor([[[1.0, 0.5], [1.0, 0.5]]])
    actions, routed = th.tensor([[0, 1]]), th.ones(1, 2)
    loss, kept = Handover(expert_margin=0.8).margin_loss(values, actions, routed)
    # Agent 0: max(1.0, 0.5 + 0.8) - 1.0 = 0.3; agent 1: max(1.0 + 0.8, 0.5) - 0.5 = 1.3; their mean 0.8.
    assert loss.item() == pytest.approx(0.8) and kept is None
    # The critic agrees with agent 0's expert only: the filter keeps that pair, half of them.
    critic = th.tensor([[[2.0, 0.0], [2.0, 0.0]]])
    loss, kept = Handover(expert_margin=0.8, q_filter=True).margin_loss(values, actions, routed, critic)
    assert loss.item() == pytest.approx(0.3) and kept == 0.5


def test_the_handover_chooses_tau_from_the_phase_s_distances_by_the_routed_fraction():
    from sb3_nsr.transfer.handover import Handover

    handover = Handover(tau="auto", routed_fraction=0.5)
    distances = np.array([[4.0, 1.0], [2.0, 3.0], [0.5, 0.25], [8.0, 0.0]])  # the joint rule compares max_i D
    assert handover.choose_tau(distances, "joint", progress_remaining=1.0) == 3.0  # two of the maxima 4, 3, 0.5, 8
    np.testing.assert_array_equal(handover.phase_distances, [0.5, 3.0, 4.0, 8.0])
    assert handover.tau_now(1.0) == 3.0


def test_the_outlier_fence_against_hand_computed_numbers_and_any_reward_scale():
    from sb3_nsr.transfer.handover import outlier_fence

    # median 2; absolute deviations 1, 1, 0, 0, 98: their median 1; 2 + 3 * 1.4826 * 1
    distances = np.array([1.0, 3.0, 2.0, 2.0, 100.0])
    assert outlier_fence(distances, 3.0) == pytest.approx(6.4478)
    assert outlier_fence(10.0 * distances, 3.0) == pytest.approx(64.478)  # no unit: D scales, so does the fence


def test_the_fence_keeps_the_interfering_states_from_the_routed_fraction():
    from sb3_nsr.transfer.handover import Handover

    # the joint rule's maxima 1, 2, 3, 2, 100, 2: median 2, deviations' median 0.5, fence 2 + 3 * 1.4826 * 0.5
    distances = np.array([[1.0, 0.5], [2.0, 1.0], [3.0, 0.0], [2.0, 2.0], [100.0, 1.0], [0.1, 2.0]])
    fenced = Handover(tau="auto", outlier_fence=3.0)
    assert fenced.choose_tau(distances, "joint", progress_remaining=1.0) == pytest.approx(4.2239)
    both = Handover(tau="auto", routed_fraction=0.5, outlier_fence=3.0)
    both.choose_tau(distances, "joint", progress_remaining=1.0)
    np.testing.assert_array_equal(both.phase_distances, [1.0, 2.0, 2.0, 2.0, 3.0])  # 100 left out
    assert both.tau_now(1.0) == 2.0  # three of the five under the fence
    both.routed_fraction = 1.0
    assert both.tau_now(1.0) == 3.0  # every state under the fence, and not the one above it


def test_a_fixed_tau_leaves_the_fence_and_the_fraction_unused_and_the_fence_is_positive():
    from sb3_nsr.transfer.handover import Handover

    fixed = Handover(tau=1.0, routed_fraction=0.5, outlier_fence=3.0)
    fixed.check()
    assert fixed.tau_now(1.0) == 1.0 and fixed.tau_now(0.0) == 1.0
    with pytest.raises(ValueError, match="nsr_outlier_fence must be above 0"):
        Handover(tau="auto", outlier_fence=0.0).check()


def test_the_expert_s_lead_by_hand():
    from wrappers.nsr_router import action_lead

    # Agent 0: 1.0 over 0.4; agent 1: its greedy 0 and action 4 tie at 1.0, so no lead.
    np.testing.assert_allclose(action_lead(EXPERT_Q), [0.6, 0.0])
    assert np.isnan(action_lead(np.array([np.nan, 1.0])))
    router = make_router()
    router.reset(seed=0)
    np.testing.assert_allclose(router.step(TEAM_ACTION)[4]["expert_lead"], [0.6, 0.0])


def test_the_auto_margin_is_each_expert_s_own_lead_on_any_reward_scale():
    from sb3_nsr.transfer.handover import Handover

    # As in the fixed margin's case by hand, but each pair's margin is its expert's lead: 0.3 and 1.0.
    values = th.tensor([[[1.0, 0.5], [1.0, 0.5]]])
    actions, routed, leads = th.tensor([[0, 1]]), th.ones(1, 2), th.tensor([[0.3, 1.0]])
    handover = Handover(expert_margin="auto")
    loss, _ = handover.margin_loss(values, actions, routed, expert_leads=leads)
    # Agent 0: max(1.0, 0.5 + 0.3) - 1.0 = 0; agent 1: max(1.0 + 1.0, 0.5) - 0.5 = 1.5; their mean 0.75.
    assert loss.item() == pytest.approx(0.75)
    # Rewards ten times larger make values and leads ten times larger: the loss scales, its zeros stay.
    assert handover.margin_loss(10 * values, actions, routed, expert_leads=10 * leads)[0].item() == pytest.approx(7.5)
    assert handover.margin_loss(values, actions, th.tensor([[1.0, 0.0]]), expert_leads=leads)[0].item() == 0.0


def test_distilling_the_lead_with_the_auto_margin_uses_each_state_s_own():
    distillation = ExpertValueDistillation()
    distillation.add(np.zeros((2, 4)), np.array([[1.0, 3.0], [np.nan, np.nan]]))  # agent 0's expert leads by 2.0
    loss = distillation.fit(Biases(2, 2), lambda loss: None, n_steps=1, batch_size=4, target="lead", margin="auto", seed=0)
    assert loss == pytest.approx(2.0)


def test_the_auto_margin_trains_on_the_stored_leads_and_only_auto_is_a_word():
    from sb3_nsr.transfer.handover import large_margin_loss

    env = make_vec_env("GridWorldMap1-v0", n_envs=1, seed=0, wrapper_class=stub_expert_router)
    model = NSRVDN("MlpPolicy", env, nsr_tau=1e9, nsr_team_fraction=0.0, nsr_steps=100, nsr_patience=None,
                   learning_starts=100, expert_margin="auto", seed=0)  # fmt: skip
    model.learn(300)
    batch = model.replay_buffer.sample(16)
    np.testing.assert_allclose(batch.expert_leads.numpy(), np.tile([0.6, 0.0], (16, 1)), atol=1e-6)
    with th.no_grad():
        values = model.q_net(batch.observations["obs"])
        by_lead = model.handover.margin_loss(values, batch.actions, batch.routed, expert_leads=batch.expert_leads)[0]
        expected = large_margin_loss(values, batch.actions, batch.routed, batch.expert_leads)
    assert by_lead.item() == pytest.approx(expected.item())
    with pytest.raises(ValueError, match="expert_margin must be a positive number or 'auto'"):
        NSRVDN("MlpPolicy", "GridWorldMap1-v0", expert_margin="lead")
