"""The NSR router (``wrappers.nsr_router``): D, the routing rule, its modes, its reports and its argument checks."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from stubs import DISTANCE, EXPERT_Q, GREEDY, N_ACTIONS, NSR_VALUES, StubNetwork, stub_experts, stub_nsr
from wrappers import NSRRouter
from wrappers.info_keys import EXECUTED_ACTION
from wrappers.nsr_router import nsr_distance, routed_agents, routing_statistic


def test_nsr_distance():
    q = np.array([[0.0, 2.0, 1.0], [-1.0, -3.0, -2.0]])
    np.testing.assert_allclose(nsr_distance(np.array([0.5, 1.0]), q.max(axis=-1)), [1.5, 2.0])


def test_routing_statistic_by_hand():
    d = np.array([[0.5, 2.0], [1.0, np.nan], [3.0, 0.2], [np.nan, np.nan]])  # NaN: an agent that had finished
    np.testing.assert_array_equal(routing_statistic(d, "joint"), [2.0, 1.0, 3.0])  # each state's largest D
    np.testing.assert_array_equal(routing_statistic(d, "per_agent"), [0.5, 2.0, 1.0, 3.0, 0.2])


def make_router(**kwargs):
    return NSRRouter(gym.make("GridWorldMap1-v0"), experts=kwargs.pop("experts", None) or stub_experts(), **kwargs)


TEAM_ACTION = np.array([1, 2])


def _step_and_check_execution(router, action, expected_executed, seed=0):
    """Step the router once from reset(seed) and check that the env executed ``expected_executed``."""
    _, reset_info = router.reset(seed=seed)
    obs, reward, terminated, truncated, info = router.step(action)
    twin = gym.make("GridWorldMap1-v0")
    twin.reset(seed=seed)
    twin_obs, twin_reward, *_ = twin.step(np.asarray(expected_executed))
    np.testing.assert_array_equal(info[EXECUTED_ACTION], expected_executed)
    for key in obs:
        np.testing.assert_array_equal(obs[key], twin_obs[key])
    assert reward == twin_reward
    return reset_info, info


@pytest.mark.parametrize(("tau", "routed"), [(1.99, False), (2.0, True), (2.01, True), (0.4, False)])
def test_router_joint_rule_routes_iff_max_distance_within_tau(tau, routed):
    router = make_router(nsr_networks=stub_nsr(), tau=tau, rule="joint", mode="route")
    expected = GREEDY if routed else TEAM_ACTION
    _, info = _step_and_check_execution(router, TEAM_ACTION, expected)
    assert info["routed"].tolist() == [routed, routed]
    np.testing.assert_allclose(info["nsr_distance"], DISTANCE)
    np.testing.assert_allclose(info["expert_values"], EXPERT_Q.max(axis=1))
    np.testing.assert_allclose(info["expert_q_executed"], EXPERT_Q[[0, 1], expected])


@pytest.mark.parametrize(("tau", "routed"), [(0.4, [False, False]), (0.5, [True, False]), (1.99, [True, False]), (2.0, [True, True])])
def test_router_per_agent_rule_routes_each_agent(tau, routed):
    router = make_router(nsr_networks=stub_nsr(), tau=tau, rule="per_agent", mode="route")
    expected = np.where(routed, GREEDY, TEAM_ACTION)
    _, info = _step_and_check_execution(router, TEAM_ACTION, expected)
    assert info["routed"].tolist() == routed
    np.testing.assert_allclose(info["nsr_distance"], DISTANCE)


def test_router_evaluates_the_start_views_and_reports_episode_ends():
    experts, nsr = stub_experts(), stub_nsr()
    router = NSRRouter(gym.make("GridWorldMap1-v0", max_steps=3), experts=experts, nsr_networks=nsr, tau=10.0, mode="route")
    router.configure(report_start_views=True)
    _, info = router.reset(seed=0)
    start = info["local_obs"]
    _, _, _, _, info = router.step(TEAM_ACTION)
    for i in range(2):
        np.testing.assert_array_equal(experts[i].calls[0], start[i][None])
        np.testing.assert_array_equal(nsr[i].calls[0], start[i][None])
    np.testing.assert_array_equal(info["start_local_obs"], start)
    assert "final_expert_values" not in info
    next_start = info["local_obs"]
    _, _, _, _, info = router.step(TEAM_ACTION)
    np.testing.assert_array_equal(info["start_local_obs"], next_start)
    _, _, terminated, truncated, info = router.step(TEAM_ACTION)
    assert truncated and not terminated
    np.testing.assert_allclose(info["final_expert_values"], EXPERT_Q.max(axis=1))
    # The final values are the experts' on the last state.
    for i in range(2):
        np.testing.assert_array_equal(experts[i].calls[-1], info["local_obs"][i][None])
    router.configure(report_start_views=False)
    router.reset(seed=0)
    assert "start_local_obs" not in router.step(TEAM_ACTION)[4]


def test_router_reports_its_decision_at_the_next_state():
    # Agent 0's NSR value alternates 1.5, 3.0, 1.5, ... per call: D = 0.5, 2.0, 0.5, ... With tau 1 and the
    # per-agent rule agent 0 is routed every other step; agent 1 (D = 2) never.
    values = iter([1.5, 3.0] * 10)

    def nsr_agent_0(views):
        return np.full((len(views), 1), next(values))

    router = make_router(nsr_networks=[nsr_agent_0, stub_nsr()[1]], tau=1.0, rule="per_agent", mode="route")
    router.reset(seed=0)
    previous = None
    for step in range(6):
        info = router.step(TEAM_ACTION)[4]
        assert info["routed"].tolist() == [step % 2 == 0, False]
        if previous is not None:  # what the last step announced is what this step did
            np.testing.assert_array_equal(previous["next_routed"], info["routed"])
        np.testing.assert_array_equal(info["next_routed"], [step % 2 == 1, False])
        np.testing.assert_array_equal(info["next_expert_action"], GREEDY)
        previous = info
    router.set_mode("team")
    assert "next_routed" not in router.step(TEAM_ACTION)[4]


def test_router_set_nsr_networks_and_configure_switch_routing():
    router = make_router(nsr_networks=stub_nsr(), tau=1.0, mode="route")
    router.reset(seed=0)
    assert not router.step(TEAM_ACTION)[4]["routed"].any()  # max D = 2 > 1
    router.set_nsr_networks(stub_nsr([1.0, 1.0]))  # D = [0, 0]
    assert router.step(TEAM_ACTION)[4]["routed"].all()
    router.set_nsr_networks(stub_nsr())
    router.configure(tau=3.0)
    assert router.step(TEAM_ACTION)[4]["routed"].all()
    router.configure(tau=1.0, rule="per_agent")
    assert router.step(TEAM_ACTION)[4]["routed"].tolist() == [True, False]
    np.testing.assert_allclose(router.expert_q_values(np.zeros((2, 3, 7, 11), np.uint8)), EXPERT_Q)


def test_router_experts_mode_with_probability_one_executes_the_greedy_actions():
    router = make_router(mode="experts", expert_probability=1.0)
    router.reset(seed=0)
    for _ in range(20):
        _, _, terminated, truncated, info = router.step(TEAM_ACTION)
        np.testing.assert_array_equal(info[EXECUTED_ACTION], GREEDY)
        assert info["routed"].all()
        assert "nsr_distance" not in info
        if terminated or truncated:
            router.reset()


def _experts_mode_run(seed, probability, n_steps=40):
    router = make_router(mode="experts", expert_probability=probability)
    router.reset(seed=seed)
    executed, routed = [], []
    for _ in range(n_steps):
        _, _, terminated, truncated, info = router.step(TEAM_ACTION)
        executed.append(info[EXECUTED_ACTION])
        routed.append(info["routed"])
        if terminated or truncated:
            router.reset()
    return np.array(executed), np.array(routed)


def test_router_experts_mode_with_probability_zero_is_random_and_seeded():
    executed, routed = _experts_mode_run(seed=3, probability=0.0)
    assert not routed.any()
    # Uniform random actions: neither the team's nor only the experts'.
    assert len({tuple(a) for a in executed}) > 5
    assert set(np.unique(executed)) <= set(range(N_ACTIONS)) and len(np.unique(executed)) == N_ACTIONS
    again, _ = _experts_mode_run(seed=3, probability=0.0)
    np.testing.assert_array_equal(executed, again)
    other, _ = _experts_mode_run(seed=4, probability=0.0)
    assert not np.array_equal(executed, other)


def test_router_experts_mode_mixes_with_delta():
    executed, routed = _experts_mode_run(seed=0, probability=0.5, n_steps=200)
    assert 0.3 < routed.mean() < 0.7
    np.testing.assert_array_equal(executed[routed], np.broadcast_to(GREEDY, routed.shape)[routed])


def test_router_team_mode_passes_through():
    router = make_router(mode="team")
    for action in ([0, 4], [2, 3]):
        _, info = _step_and_check_execution(router, np.array(action), np.array(action))
        assert not info["routed"].any()
        assert "nsr_distance" not in info
        np.testing.assert_allclose(info["expert_values"], EXPERT_Q.max(axis=1))
        np.testing.assert_allclose(info["expert_q_executed"], EXPERT_Q[[0, 1], action])


def test_router_set_mode():
    router = make_router()
    assert router.mode == "team"
    router.set_mode("experts", 0.25)
    assert (router.mode, router.expert_probability) == ("experts", 0.25)
    router.set_mode("team")
    assert router.expert_probability == 0.25
    with pytest.raises(ValueError, match="needs the NSR networks"):
        router.set_mode("route")
    router.set_nsr_networks(stub_nsr())
    router.set_mode("route")
    assert router.mode == "route"


def test_invalid_router_arguments():
    with pytest.raises(ValueError, match="rule"):
        make_router(rule="majority")
    with pytest.raises(ValueError, match="mode"):
        make_router(mode="auto")
    with pytest.raises(ValueError, match="needs the NSR networks"):
        make_router(mode="route")
    with pytest.raises(ValueError, match="expert_probability"):
        make_router(mode="experts", expert_probability=1.5)
    with pytest.raises(ValueError, match="3 experts for a team of 2"):
        make_router(experts=[*stub_experts(), StubNetwork(EXPERT_Q[0])])
    with pytest.raises(ValueError, match="1 NSR networks"):
        make_router(nsr_networks=stub_nsr()[:1])
    router = make_router()
    with pytest.raises(ValueError, match="rule"):
        router.configure(rule="majority")
    with pytest.raises(gym.error.ResetNeeded):
        router.step(TEAM_ACTION)


def test_router_configure_reroutes_the_current_state_without_evaluating_it_again():
    router = make_router(nsr_networks=stub_nsr(), tau=1.0, mode="route")
    router.reset(seed=0)
    calls = []
    networks = router.nsr_networks
    router.nsr_networks = [lambda x, net=net: calls.append(1) or net(x) for net in networks]
    router.configure(tau=3.0)  # max D = 2: the decision already made at this state now routes
    assert not calls
    assert router.step(TEAM_ACTION)[4]["routed"].all()


def test_nsr_distance_leaves_finished_agents_out():
    distance = nsr_distance(np.array([1.5, 3.0]), np.array([1.0, 1.0]), agents_done=np.array([False, True]))
    np.testing.assert_array_equal(distance, [0.5, np.nan])


@pytest.mark.parametrize(
    ("rule", "tau", "done", "taken_over", "routed"),
    [
        ("joint", 2.0, [False, False], None, [True, True]),  # max D = 2 <= tau
        ("joint", 1.0, [False, False], None, [False, False]),  # agent 1's D = 2 holds the team back
        ("joint", 1.0, [False, True], None, [True, False]),  # a finished agent holds nobody back, is never routed
        ("joint", 2.0, [False, False], [False, True], [False, False]),  # one agent taken over: the whole team acts
        ("per_agent", 1.0, [False, False], None, [True, False]),
        ("per_agent", 2.0, [False, False], [True, False], [False, True]),
    ],
)
def test_the_routing_rule_by_hand(rule, tau, done, taken_over, routed):
    done = np.array(done)
    distance = nsr_distance(NSR_VALUES, EXPERT_Q.max(axis=1), done)
    taken_over = None if taken_over is None else np.array(taken_over)
    np.testing.assert_array_equal(routed_agents(distance, tau, rule, done, taken_over), routed)
