"""Direct value function transfer (the paper's Section 3.1, Algorithm 1) on VDN and QMIX."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_nsr.common.policies import TeamQPolicy
from sb3_nsr.common.ranges import check_ranges
from sb3_nsr.qmix import QMIX
from sb3_nsr.qmix.policies import QMIXPolicy
from sb3_nsr.transfer.buffers import ExpertQDictReplayBuffer, ExpertQReplayBufferSamples
from sb3_nsr.transfer.routed import RoutedTeam
from sb3_nsr.vdn import VDN
from sb3_nsr.vdn.policies import VDNPolicy
from wrappers.info_keys import EXPERTS, TEAM


class DirectValueTransfer(RoutedTeam):
    """
    DVFT: the team first acts with its experts and distils their q-values into its agent networks, then goes on
    as plain VDN / QMIX.

    For the first ``pretrain_steps`` env steps each agent executes its expert's epsilon-greedy action
    (``pretrain_epsilon``), each transition keeps the experts' q-values ``q_i(s_i, a_i)`` of the executed
    actions, and each update minimises ``alpha * sum_i (q_i(s_i, a_i) - Q_i(s_i, a_i))^2 + (1 - alpha) * TD``.
    Afterwards the team acts on its own and the loss is the TD loss alone. The pre-training steps count toward
    ``total_timesteps``, as in the paper.

    Constructor arguments are VDN's and QMIX's (DQN's order, see
    :class:`sb3_nsr.common.value_decomposition.ValueDecomposition`), with DVFT's after ``loss``:

    :param pretrain_steps: env steps of the expert-driven pre-training phase
    :param alpha: weight of the distillation term during pre-training
    :param pretrain_epsilon: probability that an agent takes a random action instead of its expert's
    """

    phase_modes: ClassVar[dict[str, str]] = {"pretrain": EXPERTS, "learn": TEAM}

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
        pretrain_steps: int = 10_000,
        alpha: float = 0.5,
        pretrain_epsilon: float = 0.1,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        check_ranges(pretrain_steps=pretrain_steps, alpha=alpha, pretrain_epsilon=pretrain_epsilon)
        self.pretrain_steps = pretrain_steps
        self.alpha = alpha
        self.pretrain_epsilon = pretrain_epsilon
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
            replay_buffer_class=replay_buffer_class or ExpertQDictReplayBuffer,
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

    def _phase(self, num_timesteps: int) -> str:
        return "pretrain" if num_timesteps < self.pretrain_steps else "learn"

    def _expert_probability(self, phase: str) -> float | None:
        return 1.0 - self.pretrain_epsilon if phase == "pretrain" else None

    def compute_loss(self, replay_data: ExpertQReplayBufferSamples) -> th.Tensor:
        if self._current_phase != "pretrain":
            return super().compute_loss(replay_data)
        target = self.td_target(replay_data.rewards, replay_data.next_observations, replay_data.dones)
        chosen = self.chosen_agent_values(replay_data.observations, replay_data.actions)
        td_loss = self.regression_loss(self.q_net.mix(chosen, replay_data.observations["state"]), target)
        # NaN marks an agent whose own episode was over (a robot on its goal): nothing to distil there.
        known = ~th.isnan(replay_data.expert_q_values)
        squared_errors = (((replay_data.expert_q_values.nan_to_num() - chosen) * known) ** 2).sum(dim=1)
        distillation = self.minibatch_mean(squared_errors)
        self.record_loss_term("train/distillation_loss", distillation.detach())
        return self.alpha * distillation + (1 - self.alpha) * td_loss

    def update_signature(self) -> dict[str, Any]:
        return {**super().update_signature(), "alpha": self.alpha}


class DVFTVDN(DirectValueTransfer):
    """DVFT on VDN (:class:`DirectValueTransfer` with VDN's policies)."""

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = VDN.policy_aliases
    policy: VDNPolicy


class DVFTQMIX(DirectValueTransfer):
    """DVFT on QMIX (:class:`DirectValueTransfer` with QMIX's policies)."""

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = QMIX.policy_aliases
    policy: QMIXPolicy
