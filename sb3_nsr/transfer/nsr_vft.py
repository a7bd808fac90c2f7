"""NSR-based value function transfer (the paper's Section 3.2, Algorithm 2) on VDN and QMIX."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update

from sb3_nsr.common.delegated import Delegated, adopt_flat_attributes
from sb3_nsr.common.policies import TeamQPolicy
from sb3_nsr.common.ranges import check_ranges
from sb3_nsr.qmix import QMIX
from sb3_nsr.qmix.policies import QMIXPolicy
from sb3_nsr.registration import team_tasks
from sb3_nsr.transfer.buffers import RoutedDictReplayBuffer
from sb3_nsr.transfer.handover import (
    AUTO,
    CRITIC,
    HELD_FRACTION,
    OUTLIER_FENCE,
    ExpertValueDistillation,
    Handover,
    TeamCritic,
)
from sb3_nsr.transfer.nsr import TARGETS, NSRModel
from sb3_nsr.transfer.nsr_phase import NSRPhase
from sb3_nsr.transfer.routed import RoutedTeam
from sb3_nsr.vdn import VDN
from sb3_nsr.vdn.policies import VDNPolicy
from wrappers import info_keys as keys
from wrappers.info_keys import EXPERTS, ROUTE, RULES, TEAM

#: How the TD target values the next state (``nsr_bootstrap``).
BOOTSTRAPS = ("greedy", "executed")


class NSRValueTransfer(RoutedTeam):
    """
    NSR-VFT: learn where the team task differs from the agents' source tasks, and let the experts act
    everywhere else.

    1. **NSR phase** (Algorithm 2, lines 1-12), the first ``nsr_steps`` env steps (or fewer, ``nsr_patience``):
       each agent executes its expert's greedy action with probability ``delta``, otherwise a random one; every
       finished episode gives each agent's N-step returns of its own reward (``nsr_target``, see
       :mod:`sb3_nsr.transfer.nsr`), and at the end of the phase the NSR networks ``R(s_i; psi_i)`` are fitted to
       them. The team does not learn yet.
    2. **Routed learning** (lines 13-21): :class:`wrappers.NSRRouter` computes
       ``D(s_i) = |R(s_i) - q_i(s_i, pi_i(s_i))|``; where ``max_i D(s_i) <= nsr_tau`` (``routing_rule="joint"``) the
       experts' greedy actions are executed, elsewhere the team's. The replay buffer holds the executed actions,
       so the team learns from the routed steps too (``nsr/routed_fraction``, ``nsr/distance_*`` are logged).

    The NSR steps count toward ``total_timesteps``, as in the paper; the NSR model is saved with the team.

    The team's exploration schedule (``exploration_fraction`` of its ``exploration_initial_eps`` down to
    ``exploration_final_eps``) runs over the steps after the NSR phase, where the team acts, not over the whole
    run: counted from step 0 it would be spent in the phase, where the experts act, and a team whose phase takes
    a quarter of the run would start at epsilon 0.2 (an extension, ``BENCHMARKS.md``); ``team_start_step``.

    Constructor arguments are VDN's and QMIX's (DQN's order, see
    :class:`sb3_nsr.common.value_decomposition.ValueDecomposition`; ``tau`` is SB3's soft-update coefficient
    there), with NSR-VFT's after ``loss``. Those of how the team takes states over are the fields of its
    :class:`sb3_nsr.transfer.handover.Handover`, documented in full there (``model.nsr_tau`` is
    ``model.handover.tau``). Their defaults are one recipe on every task, its tau in no unit (``docs/design.md``,
    "One default handover"): from the NSR phase's own D, every state under its outlier fence routed for the first
    sixth of training, then fewer, down to none; half the episodes the team's own; DQfD's margin on the routed
    steps. The paper's NSR-VFT is ``nsr_tau=1.0, imitation_coef=0.0, nsr_team_fraction=0.0, nsr_patience=None,
    nsr_bootstrap="greedy"``.

    :param nsr_tau: the paper's similarity threshold tau (the experts act where ``D <= nsr_tau``): a number, a
        schedule or ``"auto"`` (the default: from the NSR phase's D, by ``nsr_routed_fraction`` and
        ``nsr_outlier_fence``)
    :param n_step: N, the window of the N-step returns
    :param delta: probability that an agent follows its expert during the NSR phase
    :param nsr_steps: env steps of the NSR phase (with ``nsr_patience``, the most it may take)
    :param nsr_target: ``"bootstrapped"`` (default, measured in ``BENCHMARKS.md``) or ``"literal"``
    :param routing_rule: ``"joint"`` (the paper's) or ``"per_agent"`` (each agent routed by its own ``D``)
    :param nsr_kwargs: the NSR networks (on the team's features extractor) and their fit: ``net_arch`` ([64, 64]),
        ``n_epochs`` (20), ``batch_size`` (256), ``learning_rate`` (1e-3)
    :param nsr_reset_options: ``options`` of every reset during the NSR phase; ``None`` for those the team task
        declares (:func:`sb3_nsr.register_team_task`; the grid worlds' ``{"random_starts": True}``)
    :param nsr_bootstrap: how the TD target values the next state: ``"executed"`` (the default, an extension:
        where the router will hand an agent to its expert, that expert's action; needs a
        :class:`sb3_nsr.transfer.buffers.RoutedDictReplayBuffer`, the default then) or ``"greedy"`` (the paper's:
        the team's own greedy action), which on the grid worlds learns a loop between routed and learned cells
    :param imitation_coef: weight of DQfD's margin on the routed steps (an extension; 0 is the paper's)
    :param expert_margin: the margin by which the expert's action must lead the others: ``"auto"`` (the default, an
        extension), each expert's own lead at the state, which scales with the task's rewards, or a number in reward
        units (DQfD's 0.8)
    :param imitation_q_filter: the margin only where the team's own critic agrees with the expert (Nair et al. 2018)
    :param nsr_patience: the NSR phase ends once its held-out loss has not improved for this many checks in a
        row (an extension, :class:`sb3_nsr.transfer.nsr_phase.NSRPhase`; ``None`` for the paper's fixed phase of
        ``nsr_steps``): every ``nsr_check_freq`` env steps the NSR networks are fitted further on the phase's
        finished episodes but every fifth and scored on those (``nsr/holdout_loss``)
    :param nsr_check_freq: env steps between those checks
    :param nsr_routed_fraction: with ``nsr_tau="auto"``, tau such that this fraction of the NSR phase's states
        under the fence is routed, a number or a schedule (``lin_1.2``: ``HELD_FRACTION``); ``None``: the fence
        itself, or without one the two-class split
    :param nsr_outlier_fence: with ``nsr_tau="auto"``, never route the NSR phase's states whose D lies this many
        robust standard deviations above its median (default 3); ``None`` for no fence
    :param nsr_team_fraction: the fraction of the episodes after the NSR phase that run without the router
    :param nsr_handover: ``"tau"`` (the paper's) or ``"critic"`` (also the team's own critic must agree with the expert)
    :param nsr_distil_steps: gradient steps fitting the team to its experts on the NSR phase's states at its end
    :param nsr_distil_target: what that fit takes from the experts: ``"values"`` or ``"lead"``
    """

    phase_modes: ClassVar[dict[str, str]] = {"nsr": EXPERTS, "learn": ROUTE}
    nsr_model: NSRModel
    handover: Handover
    # SB3-style flat attributes of the parts: the handover's choices and state, the NSR phase's checks and end.
    nsr_tau = Delegated("handover", "tau")
    nsr_routed_fraction = Delegated("handover", "routed_fraction")
    nsr_outlier_fence = Delegated("handover", "outlier_fence")
    nsr_team_fraction = Delegated("handover", "team_fraction")
    imitation_coef = Delegated("handover", "imitation_coef")
    expert_margin = Delegated("handover", "expert_margin")
    imitation_q_filter = Delegated("handover", "q_filter")
    nsr_handover = Delegated("handover", "mode")
    nsr_distil_steps = Delegated("handover", "distil_steps")
    nsr_distil_target = Delegated("handover", "distil_target")
    auto_nsr_tau = Delegated("handover", "auto_tau")
    nsr_phase_distances = Delegated("handover", "phase_distances")
    nsr_team_episodes = Delegated("handover", "team_episodes")
    nsr_phase_end = Delegated("nsr_phase", "end", "With ``nsr_patience``: the env step the NSR phase ended at early.")
    nsr_check_steps = Delegated("nsr_phase", "check_steps", "With ``nsr_patience``: the NSR phase's checks' env steps.")
    nsr_holdout_losses = Delegated("nsr_phase", "holdout_losses", "With ``nsr_patience``: each check's held-out loss.")

    def __init__(
        self,
        policy: str | type[TeamQPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 5e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 1000,
        batch_size: int = 64,
        tau: float = 1.0,
        gamma: float = 0.95,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        target_update_interval: int = 1000,
        exploration_fraction: float = 0.3,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
        max_grad_norm: float = 10,
        double_q: bool = True,
        loss: str = "mse",
        nsr_tau: float | Schedule | str = AUTO,
        n_step: int = 1,
        delta: float = 0.8,
        nsr_steps: int = 10_000,
        nsr_patience: int | None = 2,
        nsr_check_freq: int = 1000,
        nsr_target: str = "bootstrapped",
        routing_rule: str = "joint",
        nsr_kwargs: dict[str, Any] | None = None,
        nsr_reset_options: dict[str, Any] | None = None,
        nsr_bootstrap: str = "executed",
        imitation_coef: float | Schedule = 1.0,
        expert_margin: float | str = "auto",
        imitation_q_filter: bool = False,
        nsr_routed_fraction: float | Schedule | None = HELD_FRACTION,
        nsr_outlier_fence: float | None = OUTLIER_FENCE,
        nsr_team_fraction: float = 0.5,
        nsr_handover: str = "tau",
        nsr_distil_steps: int = 0,
        nsr_distil_target: str = "values",
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if nsr_target not in TARGETS:
            raise ValueError(f"nsr_target must be one of {TARGETS}, got {nsr_target!r}")
        if routing_rule not in RULES:
            raise ValueError(f"routing_rule must be one of {RULES}, got {routing_rule!r}")
        if nsr_bootstrap not in BOOTSTRAPS:
            raise ValueError(f"nsr_bootstrap must be one of {BOOTSTRAPS}, got {nsr_bootstrap!r}")
        check_ranges(n_step=n_step, delta=delta, nsr_steps=nsr_steps)
        if nsr_patience is not None:
            check_ranges(nsr_patience=nsr_patience, nsr_check_freq=nsr_check_freq)
        #: how the team takes states over from its experts (saved with the model)
        self.handover = self._arguments_handover = Handover(
            nsr_tau, nsr_routed_fraction, nsr_team_fraction, imitation_coef, expert_margin, imitation_q_filter, nsr_handover,
            nsr_distil_steps, nsr_distil_target, nsr_outlier_fence)  # fmt: skip
        self.handover.check()
        if nsr_bootstrap == "executed" or self.handover.imitates:
            replay_buffer_class = replay_buffer_class or RoutedDictReplayBuffer
            if not issubclass(replay_buffer_class, RoutedDictReplayBuffer):
                needs = "nsr_bootstrap='executed'" if nsr_bootstrap == "executed" else "imitation_coef > 0"
                raise ValueError(f"{needs} needs a RoutedDictReplayBuffer, got {replay_buffer_class.__name__}")
        #: with nsr_distil_steps: the NSR phase's states and their experts' q-values, until the phase ends
        self.nsr_distillation = ExpertValueDistillation()
        self.nsr_bootstrap = nsr_bootstrap
        self.n_step = n_step
        self.delta = delta
        self.nsr_steps = nsr_steps
        self.nsr_patience = nsr_patience
        self.nsr_check_freq = nsr_check_freq
        self.nsr_target = nsr_target
        self.routing_rule = routing_rule
        self.nsr_kwargs = dict(nsr_kwargs or {})
        self.nsr_reset_options = None if nsr_reset_options is None else dict(nsr_reset_options)
        self.nsr_fitted = False
        # Saved with the model (unlike what _setup_model builds): a loaded model goes on counting and fitting.
        self.routed_agent_steps = 0
        self.learning_agent_steps = 0
        self.team_start_step: int | None = None  # the env step this run's team began to act at, the NSR phase's end
        #: the NSR phase's episodes, its fit's checks and its end (saved with the model)
        self.nsr_phase = NSRPhase(gamma, n_step, nsr_target)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            target_update_interval=target_update_interval,
            exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps,
            exploration_final_eps=exploration_final_eps,
            max_grad_norm=max_grad_norm,
            double_q=double_q,
            loss=loss,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )

    def _setup_model(self) -> None:
        super()._setup_model()
        if "_nsr_collector" in self.__dict__:  # a model saved before the NSR phase was one object
            self.nsr_phase = NSRPhase.restored(self.__dict__.pop("_nsr_collector"))
        if self.handover is self.__dict__.pop("_arguments_handover", None) and "nsr_tau" in self.__dict__:
            self.handover = Handover()  # a zip of flat attributes: what it lacks did what the paper's NSR-VFT does
        adopt_flat_attributes(self)  # a model saved before the handover was one object, or load(nsr_tau=0.5)
        team_envs = self.__dict__.pop("nsr_team_envs", None)  # a model saved before nsr_team_fraction
        if team_envs:
            self.nsr_team_fraction = team_envs / self.n_envs
        fit_keys = ("n_epochs", "batch_size", "learning_rate")
        # The NSR networks read views the way the team's agent networks read observations.
        extractor = self.policy_kwargs.get("features_extractor_class") or self.policy_class.default_features_extractor_class
        self.nsr_model = NSRModel(
            self.local_observation_space,
            len(self.action_space.nvec),
            net_arch=self.nsr_kwargs.get("net_arch"),
            features_extractor_class=extractor,
        ).to(self.device)
        self._nsr_fit_kwargs = {key: self.nsr_kwargs[key] for key in fit_keys if key in self.nsr_kwargs}
        self._routed: list[np.ndarray] = []
        self._distances: list[np.ndarray] = []
        self._routers_tau: float | None = None  # the tau the training env's routers hold

    @property
    def current_nsr_tau(self) -> float:
        """``nsr_tau`` now (:meth:`sb3_nsr.transfer.handover.Handover.tau_now`; NaN with ``"auto"`` before the NSR
        phase has ended)."""
        return self.handover.tau_now(self._current_progress_remaining)

    @property
    def current_imitation_coef(self) -> float:
        """``imitation_coef`` now: its schedule's value at the current progress, or the number it is."""
        return self.handover.imitation_coef_now(self._current_progress_remaining)

    def _setup_learn(self, total_timesteps: int, callback: Any = None, reset_num_timesteps: bool = True,
                     tb_log_name: str = "run", progress_bar: bool = False) -> tuple[int, Any]:  # fmt: skip
        if reset_num_timesteps:  # the step count starts again, and so does the team's exploration
            self.team_start_step = None
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def _exploration_progress_remaining(self) -> float:
        """The progress of the steps since the team began to act (1 before): its exploration starts there."""
        start = self.team_start_step
        if start is None:
            return 1.0
        return 1.0 - (self.num_timesteps - start) / max(self._total_timesteps - start, 1)

    def _on_step(self) -> None:
        if self._current_phase == "nsr" and self.nsr_patience is not None:
            self._check_nsr_phase()
        super()._on_step()
        if self._current_phase == "learn":
            tau = self.current_nsr_tau
            if tau != self._routers_tau:
                self.env.env_method("configure", tau=tau)
                self._routers_tau = tau
            self.logger.record("nsr/tau", tau)

    @property
    def nsr_phase_steps(self) -> int:
        """The env steps the NSR phase took (or takes, if it has not ended): ``nsr_steps``, or fewer with
        ``nsr_patience``."""
        return self.nsr_steps if self.nsr_phase_end is None else min(self.nsr_phase_end, self.nsr_steps)

    @property
    def routed_fraction(self) -> float:
        """Of the agents' steps since the NSR phase, the fraction the experts took (NaN before any)."""
        return self.routed_agent_steps / self.learning_agent_steps if self.learning_agent_steps else float("nan")

    # ------------------------------------------------------------------------------------------- phases
    def _phase(self, num_timesteps: int) -> str:
        ended = self.nsr_fitted or self.nsr_phase_end is not None
        return "nsr" if num_timesteps < self.nsr_steps and not ended else "learn"

    def _check_nsr_phase(self) -> None:
        """With ``nsr_patience``: the NSR phase's check (:meth:`NSRPhase.check`), which may end it."""
        loss = self.nsr_phase.check(self.nsr_model, self.num_timesteps, self.nsr_patience, self.nsr_check_freq, self.seed,
                                    **self._nsr_fit_kwargs)  # fmt: skip
        if loss is not None:
            self.logger.record("nsr/holdout_loss", loss)

    def _expert_probability(self, phase: str) -> float | None:
        return self.delta if phase == "nsr" else None

    def _enter_phase(self, phase: str) -> None:
        nsr = phase == "nsr"
        self.env.env_method("configure", report_start_views=nsr, reset_options=self._nsr_phase_reset_options() if nsr else {})
        if phase == "learn":
            if not self.nsr_fitted:
                self._fit_nsr()
                self._distil_experts()
            self.configure_router(self.env)
            if self.team_start_step is None:
                self.team_start_step = self.num_timesteps
        super()._enter_phase(phase)
        if phase == "learn" and self.nsr_team_fraction > 0:
            self._env_modes = [ROUTE] * self.n_envs
            self._hand_out_episodes(range(self.n_envs))

    def _hand_out_episodes(self, indices: Any) -> None:
        """Put each env of ``indices`` in the mode its next episode has (:meth:`Handover.team_runs_alone`)."""
        for i in indices:
            mode = TEAM if self.handover.team_runs_alone(i, self.n_envs) else ROUTE
            if mode != self._env_modes[i]:
                self.env.env_method("set_mode", mode, indices=[i])
                self._env_modes[i] = mode

    def _nsr_phase_reset_options(self) -> dict[str, Any]:
        if self.nsr_reset_options is not None:
            return self.nsr_reset_options
        spec = self.env.get_attr("spec", indices=[0])[0]
        return team_tasks()[spec.id].nsr_reset_options if spec is not None and spec.id in team_tasks() else {}

    def configure_router(self, env) -> None:
        """Give a VecEnv's routers this model's NSR networks, ``tau`` and rule (an evaluation env, for one)."""
        env.env_method("set_nsr_networks", self.nsr_model.numpy_networks())
        tau = self.current_nsr_tau
        env.env_method("configure", tau=tau, rule=self.routing_rule)
        if env is self.env:
            self._routers_tau = tau
        if self.nsr_handover == CRITIC:
            env.env_method("set_team_critic", TeamCritic(self.q_net_target.agents))
        if self.nsr_fitted:
            env.env_method("set_mode", ROUTE)

    def _update_target(self) -> None:
        super()._update_target()
        if self.nsr_handover == CRITIC and self._current_phase == "learn":  # the routers read the target network
            self.env.env_method("set_team_critic", TeamCritic(self.q_net_target.agents))

    def _fit_nsr(self) -> None:
        views, targets, losses = self.nsr_phase.fit(self.nsr_model, seed=self.seed, **self._nsr_fit_kwargs)
        self.logger.record("nsr/fit_loss", losses[-1])
        self.logger.record("nsr/fit_samples", len(views))
        self.logger.record("nsr/phase_steps", self.nsr_phase_steps)
        if self.nsr_tau == AUTO:
            distances = self.nsr_phase.distances(self.nsr_model, views, targets)
            self.logger.record("nsr/auto_tau", self.handover.choose_tau(distances, self.routing_rule,
                                                                        self._current_progress_remaining))  # fmt: skip
        self.nsr_fitted = True
        self.nsr_phase.forget_episodes()

    def _distil_experts(self) -> None:
        """With ``nsr_distil_steps``: fit the team's agent networks to the experts' q-values of the NSR phase's
        states, then synchronise the target network."""
        if self.nsr_distil_steps and len(self.nsr_distillation):
            loss = self.nsr_distillation.fit(self.q_net.agents, self.gradient_step, self.nsr_distil_steps, self.batch_size,
                                             self.nsr_distil_target, self.expert_margin, self.seed)  # fmt: skip
            polyak_update(self.q_net.parameters(), self.q_net_target.parameters(), 1.0)
            self.logger.record("nsr/distil_loss", loss)
            self.logger.record("nsr/distil_samples", len(self.nsr_distillation))
        self.nsr_distillation = ExpertValueDistillation()

    def compute_loss(self, replay_data: Any) -> th.Tensor:
        observations = replay_data.observations
        agent_values = self.q_net(observations["obs"])  # (batch, n_agents, n_actions)
        chosen = agent_values.gather(2, replay_data.actions.long().unsqueeze(2)).squeeze(2)
        if self.nsr_bootstrap == "greedy":
            target = self.td_target(replay_data.rewards, replay_data.next_observations, replay_data.dones)
        else:
            target = self.td_target(replay_data.rewards, replay_data.next_observations, replay_data.dones,
                                    imposed=replay_data.next_routed, imposed_actions=replay_data.next_expert_actions)  # fmt: skip
        loss = self.regression_loss(self.q_net.mix(chosen, observations["state"]), target)
        coef = self.current_imitation_coef
        if coef > 0:
            critic_values = None
            if self.imitation_q_filter:
                with th.no_grad():
                    critic_values = self.q_net_target(observations["obs"])
            margin, kept = self.handover.margin_loss(agent_values, replay_data.actions, replay_data.routed, critic_values,
                                                     replay_data.expert_leads, self.seeds_in_minibatch)  # fmt: skip
            if kept is not None:
                self.record_loss_term("train/imitation_kept_fraction", kept)
            self.record_loss_term("train/imitation_loss", margin.detach())
            self.record_loss_term("train/imitation_coef", coef)
            loss = loss + coef * margin
        return loss

    def ready_to_update(self) -> bool:
        # The NSR phase stores nothing: learning starts once the buffer holds learning_starts transitions.
        return self.replay_buffer.size() * self.n_envs > self.learning_starts

    def update_signature(self) -> dict[str, Any]:
        handover = self.handover
        return {**super().update_signature(), "nsr_bootstrap": self.nsr_bootstrap, "q_filter": handover.q_filter,
                "expert_margin": handover.expert_margin}  # fmt: skip

    def loss_state(self) -> tuple[Any, ...]:
        return (*super().loss_state(), self.current_imitation_coef)

    # ------------------------------------------------------------------------------------------- data
    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        if self._current_phase == "nsr":
            self.nsr_phase.add(dones, infos)
            if self.nsr_distil_steps:  # _last_obs is what each env's step started from, as the experts' q-values are
                for team_obs, info in zip(self._last_obs["obs"], infos):
                    self.nsr_distillation.add(team_obs, info[keys.START_EXPERT_Q_VALUES])
            self._last_obs = new_obs  # the team neither stores nor learns from the NSR phase
            return
        if self.nsr_team_fraction > 0 and dones.any():
            self.nsr_team_episodes += dones
            self._hand_out_episodes(np.flatnonzero(dones))
        for info in infos:
            self._routed.append(info[keys.ROUTED])
            self.routed_agent_steps += int(np.sum(info[keys.ROUTED]))
            self.learning_agent_steps += len(info[keys.ROUTED])
            if keys.NSR_DISTANCE in info:
                self._distances.append(info[keys.NSR_DISTANCE])
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def dump_logs(self) -> None:
        if self._routed:
            # Of the agents' steps: with the joint rule, the fraction of routed team steps.
            self.logger.record("nsr/routed_fraction", float(np.mean(self._routed)))
        distances = np.concatenate(self._distances) if self._distances else np.array([])
        distances = distances[~np.isnan(distances)]  # agents already finished have no D
        if distances.size:
            for q in (10, 50, 90):
                self.logger.record(f"nsr/distance_p{q}", float(np.percentile(distances, q)))
            self.logger.record("nsr/distance_mean", float(distances.mean()))
        self._routed, self._distances = [], []
        super().dump_logs()

    # ------------------------------------------------------------------------------------------- saving
    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "nsr_model", "_routed", "_distances", "_routers_tau", "_env_modes",
                "_arguments_handover"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "nsr_model"], variables


class NSRVDN(NSRValueTransfer):
    """NSR-VDN: :class:`NSRValueTransfer` on VDN's sum mixer."""

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = VDN.policy_aliases
    policy: VDNPolicy


class NSRQMIX(NSRValueTransfer):
    """NSR-QMIX: :class:`NSRValueTransfer` on QMIX's mixing network."""

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = QMIX.policy_aliases
    policy: QMIXPolicy
