"""The NSR router (the paper's Algorithm 2, lines 13-21) and the expert-driven phases of the transfer methods."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from wrappers import info_keys as keys
from wrappers.info_keys import EXPERTS, JOINT, MODES, ROUTE, RULES, TEAM

# A network of one agent: a batch of local views -> outputs (q-values of every action, or the NSR value).
AgentNetwork = Callable[[np.ndarray], np.ndarray]
# The team's own agent networks: a batch of the team's per-agent observations (batch, n_agents, *obs) -> q-values
# (batch, n_agents, n_actions).
TeamCritic = Callable[[np.ndarray], np.ndarray]


def nsr_distance(nsr_values: np.ndarray, expert_values: np.ndarray, agents_done: np.ndarray | None = None) -> np.ndarray:
    """
    ``D(s_i) = |R(s_i) - q_i(s_i, pi_i(s_i))|`` (the paper's Section 3.2): how far the NSR value of an agent's
    local view lies from its expert's own value there, the expert's value of its greedy action.

    :param nsr_values: ``R(s_i)``, any shape
    :param expert_values: ``q_i(s_i, pi_i(s_i))`` (``q_values.max(axis=-1)``), the same shape
    :param agents_done: where an agent's own episode is over: its ``D`` is NaN (it takes no part in routing)
    """
    distance = np.abs(np.asarray(nsr_values) - np.asarray(expert_values))
    return distance if agents_done is None else np.where(agents_done, np.nan, distance)


def action_lead(q_values: np.ndarray) -> np.ndarray:
    """
    How far the greedy action's value leads the next best action's, ``max_a q(a) - max_{a != argmax} q(a)``, along
    the last axis: in the values' own units, so a margin of it scales with the task's rewards (0 where two actions
    tie, NaN where the values are).
    """
    top_two = np.sort(np.asarray(q_values), axis=-1)[..., -2:]
    return top_two[..., 1] - top_two[..., 0]


def routed_agents(distance: np.ndarray, tau: float, rule: str, agents_done: np.ndarray, taken_over: np.ndarray | None = None) -> np.ndarray:
    """
    The routing rule (Algorithm 2, line 15): per agent, whether it executes its expert's greedy action. With
    ``rule="joint"`` (the paper's) every agent does when ``max_i D_i <= tau``; with ``"per_agent"`` each agent does
    when its own ``D_i <= tau``. An agent the team has taken over (``taken_over``) counts as dissimilar; one whose
    own episode is over is never routed and, with the joint rule, does not hold the others back.
    """
    similar = (distance <= tau) | agents_done
    if taken_over is not None:
        similar &= ~taken_over
    return (similar.all() if rule == JOINT else similar) & ~agents_done


def routing_statistic(distances: np.ndarray, rule: str) -> np.ndarray:
    """What :func:`routed_agents` compares with tau, from ``D`` (n, n_agents) with NaN for finished agents: each
    state's largest ``D`` (``"joint"``) or every agent's (``"per_agent"``); NaN left out."""
    if rule == JOINT:
        rows = ~np.isnan(distances).all(axis=1)
        values = np.nanmax(distances[rows], axis=1)
    else:
        values = distances.ravel()
    return values[~np.isnan(values)]


def team_observations(obs: Any) -> np.ndarray | None:
    """The team's per-agent observations in a team env's observation (``"obs"`` of :class:`wrappers.JointEnv`'s
    ``Dict``; ``None`` in another env's, where no team critic can read them)."""
    return obs.get("obs") if isinstance(obs, dict) else None


class NSRRouter(gym.Wrapper):
    """
    Hands control to the single-agent experts where the team task looks like their source tasks.

    Wraps a team env (:class:`wrappers.JointEnv`, possibly under ``Monitor``) whose ``info["local_obs"]``
    stacks the agents' local views. Every step it evaluates each agent's expert on its view and, by ``mode``:

    * ``"route"`` (Algorithm 2, lines 13-21): with ``D_i = |R(s_i) - q_i(s_i, pi_i(s_i))|`` from the NSR
      networks, when ``max_i D_i <= tau`` (``rule="joint"``, the paper's) every agent executes its expert's
      greedy action, otherwise the team's action passes through; with ``rule="per_agent"`` each agent follows
      its own expert when its own ``D_i <= tau``; with a team critic (:meth:`set_team_critic`), an agent whose
      team's greedy action there is one its expert values below its own greedy action is not handed to its
      expert (:meth:`taken_over`): the team has taken that state over (with the joint rule, the whole team acts);
    * ``"experts"`` (the NSR phase and DVFT's pre-training): each agent executes its expert's greedy action with
      probability ``expert_probability``, otherwise a uniformly random action (seeded by ``reset(seed=...)``);
    * ``"team"``: the team's action passes through.

    ``info`` reports what the algorithm stores and logs (``docs/design.md``, contract 6; the keys are
    :mod:`wrappers.info_keys`):

    * ``"executed_action"``: the joint action executed;
    * ``"routed"``: per agent, whether its action came from its expert;
    * ``"nsr_distance"``: per agent, ``D_i`` (``"route"`` mode; NaN for an agent whose own episode is over, such
      as a robot on its goal: it takes no part in the rule);
    * ``"expert_values"``: per agent, ``max_a q_i(s_i, a)`` at the state the step started from, and
      ``"expert_q_executed"``: ``q_i(s_i, executed a_i)`` (NaN for an agent whose own episode was already over:
      its source task has no such state);
    * ``"start_local_obs"``: the local views the step started from, and ``"start_expert_q_values"``: every
      agent's expert q-values there (NaN for an agent whose own episode was already over), when
      ``report_start_views`` is set (the NSR phase fits on them, and the team may distil them);
    * at the end of an episode, ``"final_expert_values"``: ``max_a q_i`` at the last state;
    * in ``"route"`` mode, what the router will do at the state the step reached: ``"next_routed"`` (per agent)
      and ``"next_expert_action"`` (each expert's greedy action there), so that a learner can value the next
      state by the action that will be executed there (``NSRVDN(nsr_bootstrap="executed")``).

    :param env: the team env
    :param experts: one network per agent (a batch of local views -> q-values);
        :func:`sb3_nsr.transfer.expert_router` builds the router with a team task's registered experts
    :param nsr_networks: one network per agent (a batch of local views -> one value); needed by ``"route"``
    :param tau: the similarity threshold
    :param rule: ``"joint"`` or ``"per_agent"``
    :param mode: ``"route"``, ``"experts"`` or ``"team"``
    :param expert_probability: probability that an agent follows its expert in ``"experts"`` mode (delta)
    :param team_critic: the team's own agent networks (a batch of the team's per-agent observations,
        ``obs["obs"]`` of :class:`wrappers.JointEnv`, -> q-values), or ``None``: route on ``D`` alone
    """

    def __init__(
        self,
        env: gym.Env,
        experts: Sequence[AgentNetwork],
        nsr_networks: Sequence[AgentNetwork] | None = None,
        tau: float = 1.0,
        rule: str = JOINT,
        mode: str = TEAM,
        expert_probability: float = 1.0,
        team_critic: TeamCritic | None = None,
    ) -> None:
        super().__init__(env)
        if rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
        self.n_agents = len(env.action_space.nvec)
        self.experts = list(experts)
        if len(self.experts) != self.n_agents:
            raise ValueError(f"{len(self.experts)} experts for a team of {self.n_agents} agents")
        self.tau = tau
        self.rule = rule
        self.nsr_networks: list[AgentNetwork] | None = None
        self.set_nsr_networks(nsr_networks)
        self.set_mode(mode, expert_probability)
        self.team_critic = team_critic
        self.report_start_views = False
        self.reset_options: dict[str, Any] = {}
        self._rng = np.random.default_rng()
        self._local_obs: np.ndarray | None = None
        self._team_obs: np.ndarray | None = None  # what the team critic reads
        # The expert q-values and routing decision at the current state, worked out at the end of the last step.
        self._current: tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None] | None = None

    def set_mode(self, mode: str, expert_probability: float | None = None) -> None:
        """Switch between ``"route"``, ``"experts"`` and ``"team"`` (algorithms call it through ``env_method``)."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if mode == ROUTE and self.nsr_networks is None:
            raise ValueError("mode 'route' needs the NSR networks (set_nsr_networks)")
        if expert_probability is not None:
            if not 0.0 <= expert_probability <= 1.0:
                raise ValueError(f"expert_probability must be in [0, 1], got {expert_probability}")
            self.expert_probability = expert_probability
        self.mode = mode
        self._current = None

    def set_nsr_networks(self, nsr_networks: Sequence[AgentNetwork] | None) -> None:
        if nsr_networks is not None and len(nsr_networks) != self.n_agents:
            raise ValueError(f"{len(nsr_networks)} NSR networks for a team of {self.n_agents} agents")
        self.nsr_networks = None if nsr_networks is None else list(nsr_networks)
        self._current = None

    def set_team_critic(self, team_critic: TeamCritic | None) -> None:
        """
        Route only where the team's own critic agrees with the experts (:meth:`taken_over`); ``None``: on ``D``
        alone. It takes effect from the next state on, so that ``"next_routed"`` stays what will be done.
        """
        self.team_critic = team_critic

    def configure(
        self,
        tau: float | None = None,
        rule: str | None = None,
        report_start_views: bool | None = None,
        reset_options: dict[str, Any] | None = None,
    ) -> None:
        """
        Set ``tau``, the rule, whether ``info`` carries the start views, or the ``options`` merged into every
        reset (``{}`` for none), through ``env_method``.
        """
        if rule is not None and rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
        self.tau = self.tau if tau is None else tau
        self.rule = self.rule if rule is None else rule
        self.report_start_views = self.report_start_views if report_start_views is None else report_start_views
        self.reset_options = self.reset_options if reset_options is None else dict(reset_options)
        if self._current is not None and self._current[1] is not None:
            # D at the current state does not depend on tau or the rule: only who is routed there changes.
            q_values, (distance, _) = self._current
            self._current = q_values, (distance, self._route(distance, self._agents_done, q_values, self._team_obs))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        obs, info = self.env.reset(seed=seed, options={**self.reset_options, **(options or {})})
        self._local_obs = info[keys.LOCAL_OBS]
        self._team_obs = team_observations(obs)
        self._agents_done = np.zeros(self.n_agents, dtype=bool)
        self._current = None
        return obs, info

    def expert_q_values(self, local_obs: np.ndarray) -> np.ndarray:
        """Every agent's expert q-values on its view: (n_agents, n_actions)."""
        return np.stack([expert(local_obs[i][None])[0] for i, expert in enumerate(self.experts)])

    def routing(
        self, local_obs: np.ndarray, agents_done: np.ndarray, q_values: np.ndarray, team_obs: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        ``"route"`` mode's decision at one state: ``D`` per agent and which agents follow their experts. The team
        critic, if there is one, reads ``team_obs`` (without them, ``D`` alone decides).
        """
        nsr = np.array([net(local_obs[i][None])[0, 0] for i, net in enumerate(self.nsr_networks)])
        # Agents whose own episode is over (a robot on its goal) take no part: the task ignores their actions.
        distance = nsr_distance(nsr, q_values.max(axis=1), agents_done)
        return distance, self._route(distance, agents_done, q_values, team_obs)

    def taken_over(self, team_obs: np.ndarray, q_values: np.ndarray, agents_done: np.ndarray) -> np.ndarray:
        """
        Per agent, whether the team has taken its state over: the team critic's greedy action there is one the
        agent's expert values below its own greedy one. An action the expert values as high as its greedy one
        (a move into a wall and Stop, say) counts as agreeing.

        :param team_obs: the team's per-agent observations at the state, (n_agents, *obs)
        :param q_values: the experts' q-values there, (n_agents, n_actions)
        :param agents_done: per agent, whether its own episode is over (never taken over: it takes no part)
        """
        team_greedy = self.team_critic(team_obs[None])[0].argmax(axis=1)
        expert_value_of_team_greedy = q_values[np.arange(self.n_agents), team_greedy]
        return ~np.isclose(expert_value_of_team_greedy, q_values.max(axis=1)) & ~agents_done

    def _route(self, distance: np.ndarray, agents_done: np.ndarray, q_values: np.ndarray, team_obs: np.ndarray | None) -> np.ndarray:
        routed = routed_agents(distance, self.tau, self.rule, agents_done)
        if routed.any() and self.team_critic is not None and team_obs is not None:  # the critic only where D routes
            taken_over = self.taken_over(team_obs, q_values, agents_done)
            routed = routed_agents(distance, self.tau, self.rule, agents_done, taken_over)
        return routed

    def _decide(self, local_obs: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
        q_values = self.expert_q_values(local_obs)
        return q_values, self.routing(local_obs, self._agents_done, q_values, self._team_obs) if self.mode == ROUTE else None

    def step(self, action):
        if self._local_obs is None:
            raise gym.error.ResetNeeded("NSRRouter.step() before reset()")
        team_action = np.asarray(action, dtype=np.int64).reshape(self.n_agents)
        start_views, done_at_start = self._local_obs, self._agents_done
        q_values, decision = self._current if self._current is not None else self._decide(start_views)
        greedy = q_values.argmax(axis=1)
        extra: dict[str, Any] = {}
        if self.mode == ROUTE:
            distance, routed = decision
            extra[keys.NSR_DISTANCE] = distance
        elif self.mode == EXPERTS:
            routed = self._rng.random(self.n_agents) < self.expert_probability
            team_action = self._rng.integers(self.env.action_space.nvec)  # the agents that do not follow
        else:
            routed = np.zeros(self.n_agents, dtype=bool)
        executed = np.where(routed, greedy, team_action)

        obs, reward, terminated, truncated, info = self.env.step(executed)
        self._local_obs = info[keys.LOCAL_OBS]
        self._team_obs = team_observations(obs)
        # Agents that finished their task (a robot on its goal). Not the time limit's: at a truncation the
        # decision at the last state is what a learner bootstraps with, as if the episode went on.
        self._agents_done = info.get(keys.AGENTS_TERMINATED, self._agents_done)
        self._current = self._decide(self._local_obs)
        info[keys.EXECUTED_ACTION] = executed
        info[keys.ROUTED] = routed
        info[keys.EXPERT_VALUES] = q_values.max(axis=1)
        info[keys.EXPERT_Q_EXECUTED] = np.where(done_at_start, np.nan, q_values[np.arange(self.n_agents), executed])
        info[keys.EXPERT_LEAD] = np.where(done_at_start, np.nan, action_lead(q_values))
        info.update(extra)
        if self.report_start_views:
            info[keys.START_LOCAL_OBS] = start_views
            info[keys.START_EXPERT_Q_VALUES] = np.where(done_at_start[:, None], np.nan, q_values)
        next_q_values, next_decision = self._current
        if next_decision is not None:
            info[keys.NEXT_ROUTED] = next_decision[1]
            info[keys.NEXT_EXPERT_ACTION] = next_q_values.argmax(axis=1)
        if terminated or truncated:
            info[keys.FINAL_EXPERT_VALUES] = next_q_values.max(axis=1)
        return obs, reward, terminated, truncated, info
