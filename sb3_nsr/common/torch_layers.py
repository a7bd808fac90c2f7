"""Torch layers of the team networks: a feature extractor for the grid tasks' small images, and stacked MLPs."""

from __future__ import annotations

import re

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class SmallCNN(BaseFeaturesExtractor):
    """
    A CNN for small images (a few cells a side), where SB3's ``NatureCNN`` cannot go: its 8x8 stride-4
    first layer needs at least 36x36 pixels. Padded 3x3 convolutions keep every cell, so one pixel (one
    robot, one pellet) is never averaged away.

    Works as ``features_extractor_class`` of SB3's own policies too, so experts trained with ``DQN`` on a
    source task and the team's agent networks use the same extractor.

    :param observation_space: a channels-first image space (C, H, W)
    :param features_dim: number of features extracted (the width of the final linear layer)
    :param n_filters: output channels of each convolution
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        features_dim: int = 64,
        n_filters: tuple[int, ...] = (16, 32),
    ) -> None:
        super().__init__(observation_space, features_dim)
        n_channels, height, width = observation_space.shape
        layers: list[nn.Module] = []
        for n_out in n_filters:
            layers += [nn.Conv2d(n_channels, n_out, kernel_size=3, padding=1), nn.ReLU()]
            n_channels = n_out
        self.cnn = nn.Sequential(*layers, nn.Flatten())
        self.linear = nn.Sequential(nn.Linear(n_channels * height * width, features_dim), nn.ReLU())

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.linear(self.cnn(observations))


class StackedMLP(nn.Module):
    """
    Several MLPs of one shape (SB3's ``create_mlp``: linear layers with an activation between them), one per
    agent, evaluated together: one batched matrix product per layer instead of one product per agent, forward
    and backward. Layer ``j``'s weights are ``weights[j]``, shape ``(n_networks, out, in)``: network ``i``'s
    is ``weights[j][i]``, laid out as ``nn.Linear``'s.

    :param mlps: the networks, ``nn.Sequential`` of ``nn.Linear`` and activation modules, all of the same
        shapes; their current weights become the stacked ones
    """

    def __init__(self, mlps: list[nn.Sequential]) -> None:
        super().__init__()
        linears = [[module for module in mlp if isinstance(module, nn.Linear)] for mlp in mlps]
        activations = [module for module in mlps[0] if not isinstance(module, nn.Linear)]
        self.activation = activations[0] if activations else nn.Identity()
        n_layers = len(linears[0])
        self.weights = nn.ParameterList(nn.Parameter(th.stack([net[j].weight.detach() for net in linears])) for j in range(n_layers))
        self.biases = nn.ParameterList(nn.Parameter(th.stack([net[j].bias.detach() for net in linears])) for j in range(n_layers))

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        """
        :param inputs: shape (n_networks, batch, in)
        :return: shape (n_networks, batch, out)
        """
        x = inputs
        last = len(self.weights) - 1
        for j, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            x = th.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))
            if j < last:
                x = self.activation(x)
        return x

    def network_weights(self, index: int) -> dict[str, th.Tensor]:
        """Network ``index``'s weights as the state dict of a ``Sequential`` of its linear layers (views, not copies)."""
        weights = {}
        for j, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            weights[f"{j}.weight"], weights[f"{j}.bias"] = weight[index], bias[index]
        return weights


def stack_saved_mlps(state_dict: dict[str, th.Tensor], prefix: str) -> bool:
    """
    Rewrite, in place, the weights of per-network ``nn.Sequential`` MLPs saved under ``<prefix><i>.<k>.`` into
    the layout of a :class:`StackedMLP` at ``prefix``; whether there were any.
    """
    pattern = re.compile(rf"{re.escape(prefix)}(\d+)\.(\d+)\.weight")
    found = sorted((int(m.group(1)), int(m.group(2))) for key in state_dict if (m := pattern.fullmatch(key)))
    if not found:
        return False
    networks, layers = sorted({i for i, _ in found}), sorted({k for _, k in found})
    for j, k in enumerate(layers):
        for kind, stacked in (("weight", "weights"), ("bias", "biases")):
            state_dict[f"{prefix}{stacked}.{j}"] = th.stack([state_dict.pop(f"{prefix}{i}.{k}.{kind}") for i in networks])
    return True
