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
import math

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
    agents' networks call it; network ``i``'s weights at layer ``j`` are ``weights[j][i]``, (K, out, in).
    """

    def __init__(self, stacked: StackedMLP, n_seeds: int) -> None:
        super().__init__()
        self.n_seeds = n_seeds
        self.activation = stacked.activation
        self.weights: list[list[th.Tensor]] = [[] for _ in stacked.weights]
        self.biases: list[list[th.Tensor]] = [[] for _ in stacked.biases]

    def forward(self, inputs: th.Tensor) -> th.Tensor:
        n_networks, rows, _ = inputs.shape
        # Network by network: network i's input, (K * batch, in), is a view (K, batch, in) with one stride per seed,
        # as a batched product takes it. The (n_networks x K) matrices at once would need a copy of the input and
        # of the weights at every layer, which costs more than the few extra calls (2 or 3 agents).
        outputs = []
        for i in range(n_networks):
            x = inputs[i].reshape(self.n_seeds, rows // self.n_seeds, -1)
            for j, (weight, bias) in enumerate(zip(self.weights, self.biases)):
                x = th.baddbmm(bias[i].unsqueeze(1), x, weight[i].transpose(1, 2))
                if j < len(self.weights) - 1:
                    x = self.activation(x)
            outputs.append(x.reshape(rows, -1))
        return th.stack(outputs)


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


def bind_seed_weights(batched: nn.Module, network: nn.Module, rows: th.Tensor, requires_grad: bool = False) -> list[th.Tensor]:
    """
    Give ``batched`` (a :func:`seed_batched_copy` of ``network``) the K runs' weights: row ``k`` of ``rows``,
    (K, n_weights), holds run ``k``'s parameters flattened in the order of ``network.parameters()``, as
    :class:`sb3_nsr.common.flat_parameters.FlatParameters` lays them out. The layers read views of the rows, so
    that a change of the rows shows at once; a :class:`StackedMLP`'s weights are one view per network, so that each
    network's gradient is its own tensor.

    :param requires_grad: make the views leaves of autograd (the online network's)
    :return: the views, in the order of the rows' layout: their gradients, each reshaped (K, -1), concatenated, are
        the rows' gradients
    """
    n_seeds, views, offset = rows.shape[0], [], 0

    def view(shape: tuple[int, ...]) -> th.Tensor:
        nonlocal offset
        size = math.prod(shape)
        weights = rows[:, offset : offset + size].view(n_seeds, *shape)
        offset += size
        views.append(weights.requires_grad_() if requires_grad else weights)
        return weights

    for name, parameter in network.named_parameters():
        owner_name, _, attribute = name.rpartition(".")
        stacked_name, _, kind = owner_name.rpartition(".")
        if kind in ("weights", "biases") and isinstance(network.get_submodule(stacked_name), StackedMLP):
            per_network = [view(tuple(parameter.shape[1:])) for _ in range(parameter.shape[0])]
            getattr(batched.get_submodule(stacked_name), kind)[int(attribute)] = per_network
        else:
            setattr(batched.get_submodule(owner_name), attribute, view(tuple(parameter.shape)))
    if offset != rows.shape[1]:
        raise ValueError(f"The rows hold {rows.shape[1]} weights, the network {offset}")
    return views
