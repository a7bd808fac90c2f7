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

    The four functions of the state (the hypernetworks of ``W_1``, ``w_2`` and ``b_1``, and ``V``) each begin
    with a linear layer of the state. ``state_in`` holds those four layers side by side, the columns that a
    ReLU follows first, so that the state, the widest input of an update on image tasks, goes through one
    matrix product instead of four, forward and backward (``BENCHMARKS.md``, "Speed"). ``w_1_out``,
    ``w_final_out`` (two-layer hypernetworks) and ``value_out`` are the second layers. Models saved with one
    module per function, before this layout, load as they were.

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
        self.two_layer_hypernets = hypernet_layers == 2
        # One module per function first, built in the order of the layout before state_in, so that a seed
        # gives the initial weights it gave then; their first layers are then packed into state_in.
        separate = {
            "hyper_w_1": _hypernetwork(state_dim, n_agents * embed_dim, hypernet_layers, hypernet_embed_dim),
            "hyper_w_final": _hypernetwork(state_dim, embed_dim, hypernet_layers, hypernet_embed_dim),
            "hyper_b_1": nn.Linear(state_dim, embed_dim),
            "state_value": nn.Sequential(nn.Linear(state_dim, embed_dim), nn.ReLU(), nn.Linear(embed_dim, 1)),
        }
        self.layout = state_in_layout(self.two_layer_hypernets)
        first = [_first_layer(separate[name]) for name in self.layout]
        self.widths = [layer.out_features for layer in first]
        self.n_relu_columns = sum(self.widths[:3] if self.two_layer_hypernets else self.widths[:1])
        self.state_in = nn.Linear(state_dim, sum(self.widths))
        with th.no_grad():
            self.state_in.weight.copy_(th.cat([layer.weight for layer in first]))
            self.state_in.bias.copy_(th.cat([layer.bias for layer in first]))
        if self.two_layer_hypernets:
            self.w_1_out, self.w_final_out = separate["hyper_w_1"][2], separate["hyper_w_final"][2]
        self.value_out = separate["state_value"][2]

    def forward(self, agent_values: th.Tensor, state: th.Tensor) -> th.Tensor:
        features = self.state_in(state)
        activated = F.relu(features[:, : self.n_relu_columns])
        if self.two_layer_hypernets:
            w_1, w_final, value = activated.split(self.widths[:3], dim=1)
            w_1, w_final, b_1 = self.w_1_out(w_1), self.w_final_out(w_final), features[:, self.n_relu_columns :]
        else:
            value = activated
            w_1, w_final, b_1 = features[:, self.n_relu_columns :].split(self.widths[1:], dim=1)
        # Products of a few agents by a few weights: broadcasting beats ``bmm`` on such tiny matrices.
        w_1 = w_1.abs().view(-1, self.n_agents, self.embed_dim)
        hidden = F.elu((agent_values.unsqueeze(2) * w_1).sum(dim=1) + b_1)
        return (hidden * w_final.abs()).sum(dim=1, keepdim=True) + self.value_out(value)

    @staticmethod
    def upgrade_state_dict(state_dict: dict[str, th.Tensor], prefix: str = "") -> bool:
        """Rewrite, in place, weights saved with one module per function of the state; whether there were any."""
        if f"{prefix}hyper_b_1.weight" not in state_dict:
            return False
        pack_separate_layout(state_dict, prefix)
        return True

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        self.upgrade_state_dict(state_dict, prefix)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)


def state_in_layout(two_layer_hypernets: bool) -> tuple[str, ...]:
    """The functions of the state in the column order of ``QMixer.state_in``: those a ReLU follows first."""
    if two_layer_hypernets:
        return ("hyper_w_1", "hyper_w_final", "state_value", "hyper_b_1")
    return ("state_value", "hyper_w_1", "hyper_w_final", "hyper_b_1")


def _first_layer(module: nn.Module) -> nn.Linear:
    return module if isinstance(module, nn.Linear) else module[0]


def pack_separate_layout(state_dict: dict[str, th.Tensor], prefix: str = "") -> None:
    """Rewrite, in place, the weights of a :class:`QMixer` saved with one module per function of the state."""
    two_layers = f"{prefix}hyper_w_1.0.weight" in state_dict
    hypernet_first = "0." if two_layers else ""
    first = {"hyper_w_1": f"hyper_w_1.{hypernet_first}", "hyper_w_final": f"hyper_w_final.{hypernet_first}",
             "hyper_b_1": "hyper_b_1.", "state_value": "state_value.0."}  # fmt: skip
    second = {"state_value.2": "value_out", **({"hyper_w_1.2": "w_1_out", "hyper_w_final.2": "w_final_out"} if two_layers else {})}
    for kind in ("weight", "bias"):
        layers = [state_dict.pop(f"{prefix}{first[name]}{kind}") for name in state_in_layout(two_layers)]
        state_dict[f"{prefix}state_in.{kind}"] = th.cat(layers)
        for old, new in second.items():
            state_dict[f"{prefix}{new}.{kind}"] = state_dict.pop(f"{prefix}{old}.{kind}")


class QMIXPolicy(TeamQPolicy):
    """Team policy with QMIX's mixer; agent networks on flattened observations.
    Mixer options (``embed_dim``, ``hypernet_layers``, ``hypernet_embed_dim``) go in ``mixer_kwargs``."""

    mixer_class = QMixer


MlpPolicy = QMIXPolicy


class CnnPolicy(QMIXPolicy):
    """QMIX's policy with agent networks that read small images through :class:`SmallCNN`."""

    default_features_extractor_class = SmallCNN
