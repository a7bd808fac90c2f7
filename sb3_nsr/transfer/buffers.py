"""Replay buffers that also keep what the router reported: the experts' q-values of the executed actions (DVFT's
distillation targets), or what the router will execute at the next state (NSR-VFT's executed-action target) and
how far each expert's action led (NSR-VFT's margin of ``expert_margin="auto"``)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_nsr.common.buffers import SeededDictReplayBuffer
from wrappers.info_keys import EXPERT_LEAD, EXPERT_Q_EXECUTED, NEXT_EXPERT_ACTION, NEXT_ROUTED, ROUTED


class ExpertQReplayBufferSamples(NamedTuple):
    observations: dict[str, th.Tensor]
    actions: th.Tensor
    next_observations: dict[str, th.Tensor]
    dones: th.Tensor
    rewards: th.Tensor
    expert_q_values: th.Tensor  # (batch, n_agents), NaN where no expert acted


class ExpertQDictReplayBuffer(SeededDictReplayBuffer):
    """
    SB3's ``DictReplayBuffer`` plus, per transition, the experts' q-values of the executed joint action
    (``info["expert_q_executed"]``; NaN when the info has none).
    """

    def __init__(self, buffer_size: int, observation_space, action_space, *args: Any, **kwargs: Any) -> None:
        super().__init__(buffer_size, observation_space, action_space, *args, **kwargs)
        self.expert_q_values = np.full((self.buffer_size, self.n_envs, self.action_dim), np.nan, dtype=np.float32)

    def add(self, obs, next_obs, action, reward, done, infos: list[dict[str, Any]]) -> None:
        for env_index, info in enumerate(infos):
            self.expert_q_values[self.pos, env_index] = info.get(EXPERT_Q_EXECUTED, np.nan)
        super().add(obs, next_obs, action, reward, done, infos)

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ExpertQReplayBufferSamples:  # type: ignore[override]
        # One draw of (transition, env) pairs serves both SB3's fields and the expert q-values.
        batch_indices, env_indices = self.draw_indices(batch_size)
        samples: DictReplayBufferSamples = self.samples_at(batch_indices, env_indices, env)
        expert_q = self.to_torch(self.expert_q_values[batch_indices, env_indices])
        return ExpertQReplayBufferSamples(
            samples.observations, samples.actions, samples.next_observations, samples.dones, samples.rewards, expert_q
        )


class RoutedReplayBufferSamples(NamedTuple):
    observations: dict[str, th.Tensor]
    actions: th.Tensor
    next_observations: dict[str, th.Tensor]
    dones: th.Tensor
    rewards: th.Tensor
    routed: th.Tensor  # (batch, n_agents), 1.0 where the agent's expert chose the stored action
    next_routed: th.Tensor  # (batch, n_agents), 1.0 where the router will hand the agent to its expert
    next_expert_actions: th.Tensor  # (batch, n_agents), the experts' greedy actions at the next state
    expert_leads: th.Tensor  # (batch, n_agents), how far each expert's greedy action led its next best; 0 if unknown


class RoutedDictReplayBuffer(SeededDictReplayBuffer):
    """
    SB3's ``DictReplayBuffer`` plus, per transition, the router's decisions: at the state the action was taken
    in (``info["routed"]``, and ``info["expert_lead"]``: by how much each expert preferred its action) and at the
    next state (``info["next_routed"]``, ``info["next_expert_action"]``); not routed when the info has none.
    """

    def __init__(self, buffer_size: int, observation_space, action_space, *args: Any, **kwargs: Any) -> None:
        super().__init__(buffer_size, observation_space, action_space, *args, **kwargs)
        self.routed = np.zeros((self.buffer_size, self.n_envs, self.action_dim), dtype=bool)
        self.next_routed = np.zeros((self.buffer_size, self.n_envs, self.action_dim), dtype=bool)
        self.next_expert_actions = np.zeros((self.buffer_size, self.n_envs, self.action_dim), dtype=np.int64)
        self.expert_leads = np.zeros((self.buffer_size, self.n_envs, self.action_dim), dtype=np.float32)

    def add(self, obs, next_obs, action, reward, done, infos: list[dict[str, Any]]) -> None:
        for env_index, info in enumerate(infos):
            self.routed[self.pos, env_index] = info.get(ROUTED, False)
            self.next_routed[self.pos, env_index] = info.get(NEXT_ROUTED, False)
            self.next_expert_actions[self.pos, env_index] = info.get(NEXT_EXPERT_ACTION, 0)
            self.expert_leads[self.pos, env_index] = np.nan_to_num(info.get(EXPERT_LEAD, 0.0))  # NaN: no expert acted
        super().add(obs, next_obs, action, reward, done, infos)

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        if "routed" not in state:  # a buffer saved before the routed flags were kept: none of its steps counts as routed
            self.routed = np.zeros_like(self.next_routed)
        if "expert_leads" not in state:  # nor the experts' leads: a margin of "auto" is 0 on its steps
            self.expert_leads = np.zeros(self.next_routed.shape, dtype=np.float32)

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> RoutedReplayBufferSamples:  # type: ignore[override]
        batch_indices, env_indices = self.draw_indices(batch_size)
        samples: DictReplayBufferSamples = self.samples_at(batch_indices, env_indices, env)
        routed = self.to_torch(self.routed[batch_indices, env_indices].astype(np.float32))
        next_routed = self.to_torch(self.next_routed[batch_indices, env_indices].astype(np.float32))
        actions = self.to_torch(self.next_expert_actions[batch_indices, env_indices])
        leads = self.to_torch(self.expert_leads[batch_indices, env_indices])
        return RoutedReplayBufferSamples(samples.observations, samples.actions, samples.next_observations, samples.dones,
                                         samples.rewards, routed, next_routed, actions, leads)  # fmt: skip
