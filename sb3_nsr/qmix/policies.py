"""QMIX's policies: a monotonic mixing network conditioned on the global state (Rashid et al. 2018)."""

from __future__ import annotations

import torch as th
from torch import nn
from torch.nn import functional as F

from sb3_nsr.common.policies import TeamQPolicy
from sb3_nsr.common.torch_layers import SmallCNN


def _hypernetwork(state_dim: int, output_dim: int, n_layers: int, hidden_dim: int) -> nn.Module:
    if n_layers == 1:
        return nn.Linear(state_dim, output_dim)
    if n_layers == 2:
        return nn.Sequential(nn.Linear(state_dim, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, output_dim))
    raise ValueError(f"hypernet_layers must be 1 or 2, got {n_layers}")


class QMixer(nn.Module):
    """
    ``Q_tot = w_2(s)^T elu(W_1(s)^T q + b_1(s)) + V(s)`` with ``W_1, w_2 >= 0`` (absolute values of the
    hypernetworks' outputs), so ``dQ_tot / dQ_i >= 0``: each agent's greedy action is the team's.

    :param n_agents: number of agents
    :param state_dim: size of the flattened global state
    :param embed_dim: width of the mixing layer (EPyMARL: 32)
    :param hypernet_layers: 1 (linear) or 2 layers in each weight hypernetwork (EPyMARL: 2)
    :param hypernet_embed_dim: hidden width of two-layer hypernetworks (EPyMARL: 64)
    """

    def __init__(
        self,
        n_agents: int,
        state_dim: int,
        embed_dim: int = 32,
        hypernet_layers: int = 2,
        hypernet_embed_dim: int = 64,
    ) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.embed_dim = embed_dim
        self.hyper_w_1 = _hypernetwork(state_dim, n_agents * embed_dim, hypernet_layers, hypernet_embed_dim)
        self.hyper_w_final = _hypernetwork(state_dim, embed_dim, hypernet_layers, hypernet_embed_dim)
        self.hyper_b_1 = nn.Linear(state_dim, embed_dim)
        self.state_value = nn.Sequential(nn.Linear(state_dim, embed_dim), nn.ReLU(), nn.Linear(embed_dim, 1))

    def forward(self, agent_values: th.Tensor, state: th.Tensor) -> th.Tensor:
        # Products of a few agents by a few weights: broadcasting beats ``bmm`` on such tiny matrices.
        w_1 = self.hyper_w_1(state).abs().view(-1, self.n_agents, self.embed_dim)
        hidden = F.elu((agent_values.unsqueeze(2) * w_1).sum(dim=1) + self.hyper_b_1(state))
        w_final = self.hyper_w_final(state).abs()
        return (hidden * w_final).sum(dim=1, keepdim=True) + self.state_value(state)


class QMIXPolicy(TeamQPolicy):
    """Team policy with QMIX's mixer; agent networks on flattened observations.
    Mixer options (``embed_dim``, ``hypernet_layers``, ``hypernet_embed_dim``) go in ``mixer_kwargs``."""

    mixer_class = QMixer


MlpPolicy = QMIXPolicy


class CnnPolicy(QMIXPolicy):
    """QMIX's policy with agent networks that read small images through :class:`SmallCNN`."""

    default_features_extractor_class = SmallCNN
