"""VDN's policies: agent q-networks whose values add up to the team value (Sunehag et al. 2018)."""

from __future__ import annotations

import torch as th
from torch import nn

from sb3_nsr.common.policies import TeamQPolicy
from sb3_nsr.common.torch_layers import SmallCNN


class VDNMixer(nn.Module):
    """``Q_tot = sum_i Q_i(o_i, a_i)``: the state is not used.

    :param n_agents: number of agents
    :param state_dim: size of the flattened state (unused, kept for the common mixer signature)
    """

    def __init__(self, n_agents: int, state_dim: int) -> None:
        super().__init__()

    def forward(self, agent_values: th.Tensor, state: th.Tensor) -> th.Tensor:
        return agent_values.sum(dim=1, keepdim=True)


class VDNPolicy(TeamQPolicy):
    """Team policy whose mixer is VDN's sum; agent networks on flattened observations."""

    mixer_class = VDNMixer


MlpPolicy = VDNPolicy


class CnnPolicy(VDNPolicy):
    """VDN's policy with agent networks that read small images through :class:`SmallCNN`."""

    default_features_extractor_class = SmallCNN
