"""
How NSR-VFT's team takes states over from its experts: the handover choices, in one place, held by a
:class:`Handover` (``NSRValueTransfer.handover``; the learner takes them as flat SB3-style keyword arguments):

* tau (``nsr_tau``): the paper's fixed number, a schedule, or ``"auto"``: from the NSR phase's distances, by their
  two-class split or so that a routed fraction of its states (``nsr_routed_fraction``, a number or a schedule)
  lies under it (:func:`tau_now`, :func:`routed_fraction_threshold`), those far above the bulk of D left out
  (``nsr_outlier_fence``, :func:`outlier_fence`);
* training episodes of the team's own, router off (``nsr_team_fraction``, handed out by :func:`runs_alone`);

and beyond the paper's tau (all extensions):

* DQfD's margin on the routed steps (:func:`large_margin_loss`), a number of reward units or ``"auto"``, each
  expert's own lead at the state (:func:`wrappers.nsr_router.action_lead`), which may let go where the team's
  critic prefers another action (:func:`q_filter`);
* the handover by the team's own critic (``NSRVDN(nsr_handover="critic")``): the router hands an agent to its
  expert only where the team's critic agrees with the expert (:meth:`wrappers.NSRRouter.taken_over`), so a state
  the team has learned to do better in is the team's, whatever tau says; the routers read a snapshot of it
  (:class:`TeamCritic`);
* for that the critic must start from the experts, or it would disagree nearly everywhere and route nothing from
  the start: at the NSR phase's end the team's agent networks are fitted to the experts on the phase's states
  (:class:`ExpertValueDistillation`): to their q-values, as DVFT distils them but before the team acts, or only to
  their greedy actions' lead.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th

from stable_baselines3.common.utils import LinearSchedule

from sb3_nsr.common.policies import AgentQNetworks
from sb3_nsr.common.ranges import check_ranges
from sb3_nsr.transfer.nsr import two_class_threshold
from wrappers.nsr_router import action_lead, routing_statistic

#: ``nsr_tau`` chosen from the NSR phase's distances; ``expert_margin`` read from each expert's own lead.
AUTO = "auto"
#: The default ``nsr_routed_fraction`` (the zoo's ``lin_1.2``): every state under the fence for the first sixth of
#: training, where the jump start is read, then fewer, linearly, down to none at the end.
HELD_FRACTION = LinearSchedule(1.2, 0.0, 1.0)
#: The default ``nsr_outlier_fence``: three robust standard deviations, the usual line of an outlier.
OUTLIER_FENCE = 3.0
#: ``nsr_handover``: by ``tau`` alone (the paper's), or also by the team's own critic.
TAU, CRITIC = "tau", "critic"
HANDOVERS = (TAU, CRITIC)
#: ``nsr_distil_target``: the experts' q-values of every action, or only their greedy action's lead (the margin).
VALUES, LEAD = "values", "lead"
DISTIL_TARGETS = (VALUES, LEAD)


def routed_fraction_threshold(sorted_distances: np.ndarray, fraction: float) -> float:
    """The smallest tau under which ``fraction`` of ``sorted_distances`` lie (0 for none: D is positive; a
    fraction above 1 counts as 1, all of them)."""
    count = math.ceil(min(fraction, 1.0) * len(sorted_distances))
    return float(sorted_distances[count - 1]) if count > 0 else 0.0


def outlier_fence(distances: np.ndarray, n_deviations: float) -> float:
    """
    The D above which ``distances`` are outliers of their bulk: ``n_deviations`` robust standard deviations
    (1.4826 times the median absolute deviation) above their median. Scaling every reward by ``c`` scales D, and
    so the fence, by ``c``: it has no unit. The median and its deviation are the bulk's even where a large
    minority of D lies far above it (the grid maps' doorway, 15-30% of the NSR phase's states), where the
    quartiles are not; on a log scale the many D near 0 would stretch the deviation past that minority.
    """
    distances = np.asarray(distances, dtype=np.float64)
    median = np.median(distances)
    return float(median + n_deviations * 1.4826 * np.median(np.abs(distances - median)))


def runs_alone(slot: int, fraction: float) -> bool:
    """
    Whether the team runs episode slot ``slot`` without the router (``nsr_team_fraction``). Slots are numbered
    across the envs first, ``slot = episode * n_envs + env``, and one slot in every ``1 / fraction`` goes to the
    team: slot ``j`` does when ``floor((j + 1) * fraction) > floor(j * fraction)``. So a fraction of the
    episodes that is exact after every few slots whatever ``n_envs`` is, without a random draw.
    """
    return math.floor((slot + 1) * fraction) > math.floor(slot * fraction)


def tau_now(nsr_tau: Any, progress_remaining: float, routed_fraction: Any = None, phase_distances: np.ndarray | None = None,
            auto_tau: float | None = None) -> float:  # fmt: skip
    """
    tau at this point of training: ``nsr_tau``'s schedule at ``progress_remaining`` (or the number it is); with
    ``"auto"``, ``auto_tau`` (the two-class split, NaN before the NSR phase has ended), or with ``routed_fraction``
    the D under which that fraction (its schedule's value now) of the NSR phase's sorted ``phase_distances`` lie.
    """
    if nsr_tau == AUTO and routed_fraction is not None and phase_distances is not None:
        fraction = routed_fraction(progress_remaining) if callable(routed_fraction) else routed_fraction
        return routed_fraction_threshold(phase_distances, fraction)
    if nsr_tau == AUTO:
        return math.nan if auto_tau is None else auto_tau
    return float(nsr_tau(progress_remaining) if callable(nsr_tau) else nsr_tau)


def check_handover(nsr_tau: Any, nsr_routed_fraction: Any, nsr_team_fraction: float, imitation_coef: Any,
                   expert_margin: float | str, nsr_handover: str, nsr_distil_steps: int, nsr_distil_target: str,
                   nsr_outlier_fence: float | None = None) -> None:  # fmt: skip
    """NSR-VFT's handover choices as :class:`sb3_nsr.transfer.NSRValueTransfer` takes them.

    :raises ValueError: naming the choice that is out of range, or two that do not go together
    """
    if isinstance(nsr_tau, str) and nsr_tau != AUTO:
        raise ValueError(f"nsr_tau must be a number, a schedule or {AUTO!r}, got {nsr_tau!r}")
    if isinstance(expert_margin, str) and expert_margin != AUTO:
        raise ValueError(f"expert_margin must be a positive number or {AUTO!r}, got {expert_margin!r}")
    if nsr_handover not in HANDOVERS:
        raise ValueError(f"nsr_handover must be one of {HANDOVERS}, got {nsr_handover!r}")
    check_ranges(nsr_distil_steps=nsr_distil_steps)
    if nsr_distil_target not in DISTIL_TARGETS:
        raise ValueError(f"nsr_distil_target must be one of {DISTIL_TARGETS}, got {nsr_distil_target!r}")
    check_ranges(nsr_tau=nsr_tau, imitation_coef=imitation_coef, expert_margin=expert_margin, nsr_team_fraction=nsr_team_fraction)
    if nsr_routed_fraction is not None:
        check_ranges(nsr_routed_fraction=nsr_routed_fraction)
    if nsr_outlier_fence is not None:
        check_ranges(nsr_outlier_fence=nsr_outlier_fence)


@dataclass
class Handover:
    """
    NSR-VFT's handover choices and what they have chosen so far, saved with the model. Each field is a keyword
    argument of :class:`sb3_nsr.transfer.NSRValueTransfer` and an attribute of the learner, under the name in
    brackets below (:class:`sb3_nsr.common.delegated.Delegated`). The fields' defaults are the paper's NSR-VFT,
    which is what a model saved before a choice existed did; the learner's keyword arguments default to the
    library's one recipe (``docs/design.md``, "One default handover").

    :param tau: (``nsr_tau``) the paper's similarity threshold tau: the experts act where ``D <= nsr_tau``; a
        number, or a schedule as SB3 takes one (a function of the remaining progress, from 1 to 0; the zoo's
        ``lin_<x>``), read at every env step (``current_nsr_tau``, logged as ``nsr/tau``), or ``"auto"``: at the end
        of the NSR phase, the split of D on the phase's own states into two classes on a log scale
        (:func:`sb3_nsr.transfer.nsr.two_class_threshold`), kept in ``auto_nsr_tau`` and saved with the model
    :param routed_fraction: (``nsr_routed_fraction``) with ``nsr_tau="auto"`` (a fixed tau or a schedule leaves it
        unused), tau is set so that this fraction of the NSR phase's states would be routed (a quantile of the routing rule's D there) instead of by the
        two-class split: a number or a schedule (``lin_0.9``: from 90% of the states down to none), a scale of tau
        that fits any task. A value above 1 counts as 1, so that ``lin_1.2`` routes every such state for the first
        sixth of training and then hands them over linearly
    :param team_fraction: (``nsr_team_fraction``) the fraction of the training episodes after the NSR phase that run
        without the router, an extension: there the team acts, and explores, as its plain learner does, beside the
        routed episodes, so that it learns the values of its own actions in the states the experts take over
        elsewhere; 0 (the paper's) routes every episode. Episodes are handed out by :func:`runs_alone`, so with
        ``n_envs`` a multiple of ``1 / nsr_team_fraction`` the same envs always run alone (0.5 of 4 envs: envs 1 and
        3), and with one env its episodes alternate. The routed fraction counts their steps as the team's
    :param imitation_coef: (``imitation_coef``) weight of DQfD's large-margin loss (:func:`large_margin_loss`) on
        the routed steps, an extension: the team learns to choose its experts' actions where they acted, so that
        when tau hands a state to the team (a decaying ``nsr_tau`` schedule), or the team is deployed without its
        experts, its greedy action there is the expert's (without it the team alone solved none of the grid maps
        measured, ``BENCHMARKS.md``); 0 is the paper's NSR-VFT. A number or a schedule (``lin_1.0``: from 1 down to
        0, so that the TD loss alone decides the team's actions by the end, also in the states the experts acted
        in). Needs :class:`sb3_nsr.transfer.buffers.RoutedDictReplayBuffer` (the default then)
    :param expert_margin: (``expert_margin``) the margin by which the expert's action must lead the others: a number
        in the task's reward units (DQfD's 0.8), or ``"auto"``, at each routed state the lead of that expert's greedy
        action over its next best in the expert's own values (:func:`wrappers.nsr_router.action_lead`), which has no
        unit of its own: the team prefers the expert's action as firmly as the expert does, on any reward scale
    :param q_filter: (``imitation_q_filter``) apply the margin only where the team's own critic (the target network)
        values the expert's action at least as high as every other (:func:`q_filter`, Nair et al. 2018), an
        extension: the team takes a state over, as far as the margin goes, once its own values say another action
        does better there, so that the margin cannot hold it at its experts' level where they are wrong
    :param mode: (``nsr_handover``) ``"tau"`` (the paper's: the experts act wherever ``D <= nsr_tau``) or
        ``"critic"`` (an extension, :mod:`sb3_nsr.transfer.handover`): besides ``D <= nsr_tau``, the team's own
        critic (its target network, given to the routers at every target update) must agree with the expert there,
        so that the team takes a state over, agent by agent, once its values say another action does better; meant
        with ``nsr_distil_steps``, without which the untrained critic disagrees nearly everywhere and nothing is
        routed at first
    :param distil_steps: (``nsr_distil_steps``) at the NSR phase's end, this many gradient steps fit the team's
        agent networks to the experts' q-values of the phase's states
        (:class:`sb3_nsr.transfer.handover.ExpertValueDistillation`), and the target network is synchronised, an
        extension; 0 for none
    :param distil_target: (``nsr_distil_target``) what the team's agent networks are fitted to: ``"values"``, the
        experts' q-values of every action, or ``"lead"``, only their greedy actions' lead by ``expert_margin``
        (DQfD's margin; with ``"auto"``, the experts' own lead at each state), so that the team's greedy actions are
        the experts' while its values stay its own
    :param outlier_fence: (``nsr_outlier_fence``) with ``nsr_tau="auto"`` (unused otherwise), an extension: the NSR phase's states
        whose D lies above :func:`outlier_fence` of this many robust standard deviations of D are never routed, those
        where the experts interfere most (the grid maps' doorway, where they deadlock); tau is the fence, or with
        ``routed_fraction`` that fraction of the states under it. ``None``: no fence
    """

    tau: Any = 1.0
    routed_fraction: Any = None
    team_fraction: float = 0.0
    imitation_coef: Any = 1.0
    expert_margin: float | str = 0.8
    q_filter: bool = False
    mode: str = TAU
    distil_steps: int = 0
    distil_target: str = VALUES
    outlier_fence: float | None = None
    #: (``auto_nsr_tau``) with tau ``"auto"``: the tau chosen at the NSR phase's end
    auto_tau: float | None = None
    #: (``nsr_phase_distances``) with ``routed_fraction``: the routing rule's D on the NSR phase's states, sorted
    phase_distances: np.ndarray | None = None
    #: (``nsr_team_episodes``) with ``team_fraction``: each training env's episodes finished since the NSR phase
    team_episodes: np.ndarray | None = None

    def check(self) -> None:
        """:func:`check_handover` of the choices."""
        check_handover(self.tau, self.routed_fraction, self.team_fraction, self.imitation_coef, self.expert_margin,
                       self.mode, self.distil_steps, self.distil_target, self.outlier_fence)  # fmt: skip

    @property
    def imitates(self) -> bool:
        """Whether the margin is on at some point of training."""
        return callable(self.imitation_coef) or self.imitation_coef > 0

    def tau_now(self, progress_remaining: float) -> float:
        """:func:`tau_now` of these choices."""
        return tau_now(self.tau, progress_remaining, self.routed_fraction, self.phase_distances, self.auto_tau)

    def imitation_coef_now(self, progress_remaining: float) -> float:
        """``imitation_coef``'s schedule at ``progress_remaining``, or the number it is."""
        coef = self.imitation_coef
        return float(coef(progress_remaining) if callable(coef) else coef)

    def choose_tau(self, distances: np.ndarray, rule: str, progress_remaining: float) -> float:
        """
        At the NSR phase's end, with tau ``"auto"``: choose tau from D on the phase's states, (states, n_agents),
        by the two-class split of its positive values (D of exactly 0 has no log), or with ``routed_fraction``
        from the routing rule's D there; with ``outlier_fence``, the fence of the routing rule's D, or that
        fraction of the states under it.

        :return: the tau chosen, ``auto_tau``
        """
        statistic = np.sort(routing_statistic(distances, rule))
        fence = None if self.outlier_fence is None else outlier_fence(statistic, self.outlier_fence)
        if self.routed_fraction is not None:
            self.phase_distances = statistic if fence is None else statistic[statistic <= fence]
            self.auto_tau = self.tau_now(progress_remaining)
        elif fence is not None:
            self.auto_tau = fence
        else:
            self.auto_tau = two_class_threshold(distances[distances > 0].ravel())
        return self.auto_tau

    def team_runs_alone(self, env_index: int, n_envs: int) -> bool:
        """Whether env ``env_index``'s next episode runs without the router (:func:`runs_alone`), counting
        ``team_episodes`` from 0 for every env first."""
        if self.team_episodes is None or len(self.team_episodes) != n_envs:
            self.team_episodes = np.zeros(n_envs, dtype=np.int64)
        return runs_alone(int(self.team_episodes[env_index]) * n_envs + env_index, self.team_fraction)

    def margin_loss(self, agent_values: th.Tensor, actions: th.Tensor, routed: th.Tensor,
                    critic_values: th.Tensor | None = None, expert_leads: th.Tensor | None = None,
                    n_seeds: int = 1) -> tuple[th.Tensor, th.Tensor | None]:  # fmt: skip
        """
        DQfD's margin (:func:`large_margin_loss`) on the routed pairs, those the critic disagrees on left out with
        ``q_filter`` (:func:`q_filter` of ``critic_values``, the target network's).

        :param expert_leads: with ``expert_margin="auto"``, each expert's lead at each pair's state, (batch, n_agents)
        :param n_seeds: the minibatch is that many runs' minibatches, concatenated (a seed batch's)
        :return: the loss, and with ``q_filter`` the fraction of the routed pairs kept (one per run with ``n_seeds``)
        """
        kept = None
        if self.q_filter:
            filtered = q_filter(critic_values, actions, routed)
            kept = per_run_share(filtered, routed, n_seeds)
            routed = filtered
        margin = expert_leads if self.expert_margin == AUTO else self.expert_margin
        return large_margin_loss(agent_values, actions, routed, margin, n_seeds), kept


def q_filter(critic_values: th.Tensor, actions: th.Tensor, routed: th.Tensor) -> th.Tensor:
    """
    The Q-filter (Nair et al., "Overcoming Exploration in Reinforcement Learning with Demonstrations", ICRA 2018)
    on the routed pairs: keep an (agent, transition) pair for the margin only where the team's own critic values
    the expert's action there at least as high as any other action. Where the critic has learned that another
    action does better, the margin lets go and the team's values decide: the team takes that state over.

    :param critic_values: the critic's ``q_i(o_i, .)`` (the target network's), (batch, n_agents, n_actions)
    :param actions: the executed (the experts') actions, (batch, n_agents)
    :param routed: 1.0 where the agent's expert chose the action, (batch, n_agents)
    :return: ``routed`` with the pairs the critic disagrees on set to 0
    """
    expert_value = critic_values.gather(2, actions.long().unsqueeze(2)).squeeze(2)
    return routed * (expert_value >= critic_values.max(dim=2).values).to(routed.dtype)


def per_run_share(values: th.Tensor, weights: th.Tensor, n_seeds: int = 1) -> th.Tensor:
    """``sum(values) / sum(weights)`` (0 where the weights sum to 0): of the whole minibatch, or one per run of the
    ``n_seeds`` runs whose minibatches it concatenates, shape (n_seeds,)."""
    if n_seeds == 1:
        return values.sum() / weights.sum().clamp(min=1.0)
    return values.reshape(n_seeds, -1).sum(dim=1) / weights.reshape(n_seeds, -1).sum(dim=1).clamp(min=1.0)


def large_margin_loss(agent_values: th.Tensor, actions: th.Tensor, routed: th.Tensor, margin: float | th.Tensor,
                      n_seeds: int = 1) -> th.Tensor:  # fmt: skip
    """
    DQfD's supervised large-margin loss (Hester et al., AAAI 2018, eq. 2) on each agent's own values, over the
    routed (agent, transition) pairs only: ``max_a [q_i(o_i, a) + margin * (a != a_E)] - q_i(o_i, a_E)``, where
    ``a_E`` is the expert's action, the one stored. It is 0 once the expert's action leads every other by at least
    ``margin``, so that the team's greedy action is the expert's where the experts acted.

    :param agent_values: ``q_i(o_i, .)``, (batch, n_agents, n_actions)
    :param actions: the executed actions, (batch, n_agents)
    :param routed: 1.0 where the agent's expert chose the action, (batch, n_agents)
    :param margin: one number, or one per pair, (batch, n_agents)
    :param n_seeds: the minibatch is that many runs' minibatches, concatenated (a seed batch's)
    :return: the mean over the routed pairs (0 where there are none); one per run with ``n_seeds``
    """
    expert = actions.long().unsqueeze(2)
    margin = th.as_tensor(margin, dtype=agent_values.dtype, device=agent_values.device)
    margins = (margin.unsqueeze(-1) if margin.dim() else margin).expand_as(agent_values).scatter(2, expert, 0.0)
    gaps = (agent_values + margins).max(dim=2).values - agent_values.gather(2, expert).squeeze(2)
    return per_run_share(gaps * routed, routed, n_seeds)


class TeamCritic:
    """
    A snapshot of the team's agent networks, on the CPU, as :class:`wrappers.NSRRouter` reads them: the team's
    per-agent observations, (batch, n_agents, *obs), -> q-values, (batch, n_agents, n_actions). It pickles, so it
    reaches the routers of a ``SubprocVecEnv`` too.

    :param agents: the agent networks (the target network's: they change only at its updates)
    """

    def __init__(self, agents: AgentQNetworks) -> None:
        self.agents = copy.deepcopy(agents).cpu()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.agents.evaluates_with_numpy:  # one observation per env step: numpy's products cost less than torch's dispatch
            return self.agents.numpy_q_values(obs)
        with th.no_grad():
            return self.agents(th.as_tensor(obs)).numpy()


class ExpertValueDistillation:
    """
    The NSR phase's states as the team sees them, each with its experts' q-values there, and the fit of the
    team's agent networks to them, over the agents whose own episode is on:

    * ``"values"``: least squares on every action (DVFT's distillation, on the states the experts visit rather
      than on the executed actions), so the team starts with the source tasks' values;
    * ``"lead"``: DQfD's margin (:func:`large_margin_loss`) on the experts' greedy actions, so the team's greedy
      actions are the experts' while its values stay its own, not the source tasks' (optimistic where the team
      task differs).
    """

    def __init__(self) -> None:
        self.team_obs: list[np.ndarray] = []
        self.expert_q_values: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self.team_obs)

    def add(self, team_obs: np.ndarray, expert_q_values: np.ndarray) -> None:
        """One state: the team's per-agent observations and the experts' q-values, (n_agents, n_actions), NaN for
        an agent whose own episode is over."""
        self.team_obs.append(np.array(team_obs))
        self.expert_q_values.append(np.array(expert_q_values, dtype=np.float32))

    def fit(
        self,
        agents: AgentQNetworks,
        gradient_step: Callable[[th.Tensor], None],
        n_steps: int,
        batch_size: int,
        target: str = VALUES,
        margin: float | str = 0.8,
        seed: int | None = None,
    ) -> float:
        """
        ``n_steps`` steps of ``gradient_step`` (the learner's optimizer) on minibatches of the states.

        :param target: ``"values"`` or ``"lead"``
        :param margin: with ``"lead"``, by how much the expert's action must lead the others, or ``"auto"``: by as much as
            the expert's does (:func:`wrappers.nsr_router.action_lead`)
        :return: the mean loss of the last 100 steps
        """
        if target not in DISTIL_TARGETS:
            raise ValueError(f"target must be one of {DISTIL_TARGETS}, got {target!r}")
        device = next(agents.parameters()).device
        obs = th.as_tensor(np.stack(self.team_obs), device=device)
        targets = th.as_tensor(np.stack(self.expert_q_values), device=device)
        known = ~th.isnan(targets)
        targets = targets.nan_to_num()
        greedy, active = targets.argmax(dim=2), known.all(dim=2).float()
        margins = (th.as_tensor(action_lead(targets.cpu().numpy()), device=device) if margin == AUTO
                   else th.full(greedy.shape, float(margin), device=device))  # fmt: skip
        generator = th.Generator(device=device)
        if seed is not None:
            generator.manual_seed(seed)
        losses = []
        for _ in range(n_steps):
            batch = th.randint(len(obs), (batch_size,), generator=generator, device=device)
            values = agents(obs[batch])
            if target == VALUES:
                loss = (((values - targets[batch]) * known[batch]) ** 2).sum() / known[batch].sum().clamp(min=1)
            else:
                loss = large_margin_loss(values, greedy[batch], active[batch], margins[batch])
            gradient_step(loss)
            losses.append(loss.item())
        return float(np.mean(losses[-100:])) if losses else float("nan")
