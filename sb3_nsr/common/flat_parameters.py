"""A module's parameters as views of one tensor, so that clipping and the optimizer step work on one tensor."""

from __future__ import annotations

from typing import Any

import torch as th
from torch import nn


class FlatParameters:
    """
    The parameters of ``module`` become views of one flat tensor, :attr:`flat`, which the optimizer steps.

    A team update's parameters are a dozen or more small tensors, and for each of them gradient clipping and
    Adam pay their per-tensor cost (norms, grouping, the optimizer's bookkeeping) on every update; on one
    tensor they pay it once (``BENCHMARKS.md``, "Speed"). The module keeps its parameters, names and state
    dict: they are views, so the optimizer's in-place step shows in them at once, and ``load_state_dict``
    writes through them into :attr:`flat`. Autograd still fills each parameter's ``.grad``;
    :meth:`gather_gradients` concatenates them into ``flat.grad`` after the backward pass.

    :param module: the module whose parameters an optimizer steps
    """

    def __init__(self, module: nn.Module) -> None:
        self.parameters = list(module.parameters())
        self.flat = nn.Parameter(th.cat([p.detach().reshape(-1) for p in self.parameters]))
        self._point_into_flat()

    def _point_into_flat(self) -> None:
        offset = 0
        for parameter in self.parameters:
            parameter.data = self.flat.data[offset : offset + parameter.numel()].view_as(parameter)
            offset += parameter.numel()

    @property
    def is_intact(self) -> bool:
        """Whether every parameter is still a view of :attr:`flat` (moving the module to a device makes new tensors)."""
        storage = self.flat.untyped_storage().data_ptr()
        return all(p.untyped_storage().data_ptr() == storage for p in self.parameters)

    def rebuild(self, optimizer: th.optim.Optimizer) -> None:
        """After the module's parameters were replaced (``module.to(device)``): a new :attr:`flat` of them, in ``optimizer`` too."""
        old = self.flat
        self.flat = nn.Parameter(th.cat([p.detach().reshape(-1) for p in self.parameters]))
        self._point_into_flat()
        for group in optimizer.param_groups:
            group["params"] = [self.flat if p is old else p for p in group["params"]]
        if old in optimizer.state:
            state: dict[str, Any] = optimizer.state.pop(old)
            optimizer.state[self.flat] = {
                key: value.to(self.flat) if isinstance(value, th.Tensor) and value.ndim > 0 else value
                for key, value in state.items()
            }

    def move_into(self, row: th.Tensor, optimizer: th.optim.Optimizer | None = None) -> None:
        """
        Hold :attr:`flat` in ``row`` (a tensor of its size, a row of a seed batch's weights, :class:`sb3_nsr.common.
        seed_batch.SeedBatch`): the values are copied there, and the parameters and ``optimizer`` follow.
        """
        old = self.flat
        row.copy_(old.detach())
        self.flat = nn.Parameter(row)
        self._point_into_flat()
        if optimizer is None:
            return
        for group in optimizer.param_groups:
            group["params"] = [self.flat if p is old else p for p in group["params"]]
        if old in optimizer.state:
            optimizer.state[self.flat] = optimizer.state.pop(old)

    def gather_gradients(self) -> None:
        """``flat.grad`` from the parameters' gradients (zero where a parameter has none); theirs are cleared."""
        self.flat.grad = th.cat([p.new_zeros(p.numel()) if p.grad is None else p.grad.reshape(-1) for p in self.parameters])
        for parameter in self.parameters:
            parameter.grad = None
