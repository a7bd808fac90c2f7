"""Small torch networks evaluated with numpy, for the per-step work inside envs and wrappers.

A task steps its opponent and the NSR router asks every agent's expert and NSR network on every env step, one
observation at a time. At that size a torch forward costs tens of microseconds of dispatch; the same matrix
products in numpy cost a few. :class:`NumpyNetwork` reads the weights of SB3-style networks (an optional
:class:`sb3_nsr.common.torch_layers.SmallCNN` extractor, then linear layers with ReLU between them).
"""

from __future__ import annotations

import re

import numpy as np
import torch as th
from gymnasium import spaces
from torch.nn import functional as F


class NumpyNetwork:
    """
    ``obs -> [SmallCNN] -> Linear -> ReLU -> ... -> Linear``, evaluated with numpy (convolutions with torch).

    :param weights: a state dict
    :param prefix: the network's key prefix in ``weights``: ``<prefix>features_extractor.cnn.<i>`` and
        ``<prefix>features_extractor.linear.<i>`` (a SmallCNN, optional), then ``<prefix>q_net.<i>`` or
        ``<prefix><i>`` (the linear layers)
    :param normalize_images: divide observations by 255 (what SB3 does for ``uint8`` image spaces)
    :param copy: copy the weights (a snapshot), or read them in place, so that the network follows later
        in-place updates of the tensors (an optimizer's steps, ``load_state_dict``); in place needs CPU tensors
    """

    def __init__(self, weights: dict[str, th.Tensor], prefix: str, normalize_images: bool, copy: bool = True) -> None:
        p = re.escape(prefix)
        self.scale = 255.0 if normalize_images else 1.0
        self.convs = [(w.detach().cpu(), b.detach().cpu()) for w, b in _layers(weights, rf"{p}features_extractor\.cnn\.(\d+)\.weight")]
        linears = _layers(weights, rf"{p}features_extractor\.linear\.(\d+)\.weight")
        linears += _layers(weights, rf"{p}q_net\.(\d+)\.weight") or _layers(weights, rf"{p}(\d+)\.weight")
        if copy:
            self.linears = [(w.detach().cpu().numpy().T.copy(), b.detach().cpu().numpy().copy()) for w, b in linears]
        else:
            self.linears = [(w.detach().numpy().T, b.detach().numpy()) for w, b in linears]
        if not self.linears:
            raise ValueError(f"no network under the prefix {prefix!r} (keys: {sorted(weights)[:6]} ...)")

    @property
    def n_outputs(self) -> int:
        return self.linears[-1][0].shape[1]

    def fits(self, space: spaces.Box) -> bool:
        """Whether observations of ``space`` fit the network's input."""
        if self.convs:  # padded convolutions keep the image size; the first linear layer fixes it
            n_inputs = self.convs[-1][0].shape[0] * int(np.prod(space.shape[1:]))
            return space.shape[0] == self.convs[0][0].shape[1] and n_inputs == self.linears[0][0].shape[0]
        return int(np.prod(space.shape)) == self.linears[0][0].shape[0]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Outputs, shape ``(batch, n_outputs)``, of a batch of observations."""
        x = np.asarray(obs, dtype=np.float32) / self.scale
        if self.convs:
            with th.inference_mode():
                image = th.from_numpy(x)
                for weight, bias in self.convs:
                    image = F.relu(F.conv2d(image, weight, bias, padding=weight.shape[-1] // 2))
                x = image.flatten(start_dim=1).numpy()
        x = x.reshape(len(x), -1)
        for i, (weight, bias) in enumerate(self.linears):
            x = x @ weight + bias
            if i < len(self.linears) - 1:
                np.maximum(x, 0.0, out=x)
        return x


def _layers(weights: dict[str, th.Tensor], pattern: str) -> list[tuple[th.Tensor, th.Tensor]]:
    """The (weight, bias) pairs whose weight key matches ``pattern``, in layer order."""
    found = sorted((int(m.group(1)), key) for key in weights if (m := re.fullmatch(pattern, key)))
    return [(weights[key], weights[key[: -len("weight")] + "bias"]) for _, key in found]
