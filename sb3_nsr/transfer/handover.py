"""
The state-by-state handover of NSR-VFT (an extension, ``NSRVDN(nsr_handover="critic")``): the router hands an
agent to its expert only where the team's own critic agrees with the expert (:meth:`wrappers.NSRRouter.taken_over`),
so a state the team has learned to do better in is the team's, whatever ``tau`` says. For that the critic must
start from the experts' values, or it would disagree everywhere and route nothing from the start: at the NSR
phase's end the team's agent networks are fitted to the experts' q-values of the phase's states
(:class:`ExpertValueDistillation`, as DVFT distils them, but before the team acts).
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np
import torch as th

from sb3_nsr.common.policies import AgentQNetworks

#: ``nsr_handover``: by ``tau`` alone (the paper's), or also by the team's own critic.
TAU, CRITIC = "tau", "critic"
HANDOVERS = (TAU, CRITIC)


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
    team's agent networks to them: least squares on every action of every agent whose own episode is on (DVFT's
    distillation, on the states the experts visit rather than on the executed actions).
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
        seed: int | None = None,
    ) -> float:
        """
        ``n_steps`` steps of ``gradient_step`` (the learner's optimizer) on minibatches of the states.

        :return: the mean loss of the last 100 steps
        """
        device = next(agents.parameters()).device
        obs = th.as_tensor(np.stack(self.team_obs), device=device)
        targets = th.as_tensor(np.stack(self.expert_q_values), device=device)
        known = ~th.isnan(targets)
        targets = targets.nan_to_num()
        generator = th.Generator(device=device)
        if seed is not None:
            generator.manual_seed(seed)
        losses = []
        for _ in range(n_steps):
            batch = th.randint(len(obs), (batch_size,), generator=generator, device=device)
            errors = (agents(obs[batch]) - targets[batch]) * known[batch]
            loss = (errors**2).sum() / known[batch].sum().clamp(min=1)
            gradient_step(loss)
            losses.append(loss.item())
        return float(np.mean(losses[-100:])) if losses else float("nan")
