"""Feature extractors for the small channel-per-feature images of the grid tasks."""

from __future__ import annotations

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
