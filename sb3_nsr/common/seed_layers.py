"""Layers with a leading seed dimension: K copies of a team network evaluated as one, for K runs in one process.

A seed-batched network takes the K runs' minibatches concatenated along the batch axis, seed-major (rows
``k * batch : (k + 1) * batch`` are run ``k``'s), and returns its outputs in the same layout. Only the layers that
hold weights need to know about the seeds: every other operation of the team networks (activations, ``view`` by
agents, sums over agents, ``gather``, ``argmax``) works row by row, so the networks' own ``forward`` code runs
unchanged on the concatenated batch. Each weighted layer reads its K runs' weights as one tensor with a leading
seed dimension and does one batched product where the K networks would do K.
"""

from __future__ import annotations

import copy

import torch as th
from torch import nn
from torch.nn import functional as F

from sb3_nsr.common.torch_layers import StackedMLP


class SeedLinear(nn.Module):
    """``nn.Linear`` of K runs: ``weight`` (K, out, in) and ``bias`` (K, out), one ``baddbmm``."""

    def __init__(self, n_seeds: int) -> None:
        super().__init__()
        self.n_seeds = n_seeds
        self.weight: th.Tensor
        self.bias: th.Tensor

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        by_seed = inputs.reshape(self.n_seeds, -1, inputs.shape[-1])
        outputs = th.baddbmm(self.bias.unsqueeze(1), by_seed, self.weight.transpose(1, 2))
        return outputs.reshape(*inputs.shape[:-1], outputs.shape[-1])


class SeedConv2d(nn.Module):
    """``nn.Conv2d`` of K runs as one grouped convolution: the runs' channels side by side, ``groups`` times K."""

    def __init__(self, conv: nn.Conv2d, n_seeds: int) -> None:
        super().__init__()
        if conv.padding_mode != "zeros" or conv.bias is None:
            raise ValueError("A seed batch takes convolutions with zero padding and a bias")
        self.n_seeds = n_seeds
        self.stride, self.padding, self.dilation, self.groups = conv.stride, conv.padding, conv.dilation, conv.groups
        self.weight: th.Tensor
        self.bias: th.Tensor

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        n_seeds = self.n_seeds
        batch = inputs.shape[0] // n_seeds
        side_by_side = inputs.reshape(n_seeds, batch, *inputs.shape[1:]).transpose(0, 1).reshape(batch, -1, *inputs.shape[2:])
        weight = self.weight.reshape(-1, *self.weight.shape[2:])
        outputs = F.conv2d(side_by_side, weight, self.bias.reshape(-1), self.stride, self.padding, self.dilation, self.groups * n_seeds)
        return outputs.reshape(batch, n_seeds, -1, *outputs.shape[2:]).transpose(0, 1).reshape(n_seeds * batch, -1, *outputs.shape[2:])


class SeedStackedMLP(nn.Module):
    """
    :class:`StackedMLP` of K runs. Its input is laid out by network first, (n_networks, K * batch, in), as the
    agents' networks call it; layer ``j``'s weights are ``weights[j]``, (K, n_networks, out, in).
    """

    def __init__(self, stacked: StackedMLP, n_seeds: int) -> None:
        super().__init__()
        self.n_seeds = n_seeds
        self.activation = stacked.activation
        self.weights: list[th.Tensor | None] = [None] * len(stacked.weights)
        self.biases: list[th.Tensor | None] = [None] * len(stacked.biases)

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        n_networks, rows, _ = inputs.shape
        # (n_networks * K, batch, in): network i's rows of seed k are matrix i * K + k, without a copy.
        x = inputs.reshape(n_networks * self.n_seeds, rows // self.n_seeds, -1)
        last = len(self.weights) - 1
        for j, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            weight = weight.transpose(0, 1).reshape(n_networks * self.n_seeds, *weight.shape[2:])
            bias = bias.transpose(0, 1).reshape(n_networks * self.n_seeds, 1, -1)
            x = th.baddbmm(bias, x, weight.transpose(1, 2))
            if j < last:
                x = self.activation(x)
        return x.reshape(n_networks, rows, -1)


def seed_batched_copy(network: nn.Module, n_seeds: int) -> nn.Module:
    """
    A copy of ``network`` whose weighted layers take K runs' weights (:class:`SeedLinear`, :class:`SeedConv2d`,
    :class:`SeedStackedMLP`). It holds no weights of its own: :func:`bind_seed_weights` gives them.
    """
    batched = copy.deepcopy(network)
    modules = list(batched.named_modules())
    inside_stacked = tuple(f"{name}." for name, module in modules if isinstance(module, StackedMLP))
    for name, module in modules:
        if isinstance(module, nn.Linear):
            replacement: nn.Module = SeedLinear(n_seeds)
        elif isinstance(module, nn.Conv2d):
            replacement = SeedConv2d(module, n_seeds)
        elif isinstance(module, StackedMLP):
            replacement = SeedStackedMLP(module, n_seeds)
        else:
            if module._parameters and not (inside_stacked and name.startswith(inside_stacked)):
                raise ValueError(f"A seed batch cannot batch the weights of {type(module).__name__} ({name or 'the network'})")
            continue
        parent_name, _, child = name.rpartition(".")
        batched.get_submodule(parent_name)._modules[child] = replacement
    return batched


def bind_seed_weights(batched: nn.Module, network: nn.Module, seed_weights: list[th.Tensor]) -> None:
    """
    Give ``batched`` (a :func:`seed_batched_copy` of ``network``) its weights: ``seed_weights[i]`` holds the K runs'
    values of ``network``'s ``i``-th parameter, (K, *shape), in the order of ``network.parameters()``.
    """
    for (name, _), weights in zip(network.named_parameters(), seed_weights, strict=True):
        owner_name, _, attribute = name.rpartition(".")
        stacked_name, _, kind = owner_name.rpartition(".")
        if kind in ("weights", "biases") and isinstance(network.get_submodule(stacked_name), StackedMLP):
            getattr(batched.get_submodule(stacked_name), kind)[int(attribute)] = weights
        else:
            setattr(batched.get_submodule(owner_name), attribute, weights)
