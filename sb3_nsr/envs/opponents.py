"""
The shipped policies that drive the agents which do not learn (the prey, Pac-Man), read straight from SB3 zips.

The paper fixes these opponents to DQN-trained policies (Sections 4.2 and 4.3). The project trains them with
``python -m zoo.train_experts`` and ships them as package data, ``sb3_nsr/pretrained/<env-id>/<env-id>.zip``
(found through :mod:`importlib.resources`, so an installed wheel has them too); another folder can be chosen
with the environment variable ``SB3_NSR_EXPERT_DIR`` (the zoo's ``--expert-dir`` sets it, so that
``SubprocVecEnv`` workers see it too).

A task steps its opponent on every env step, so :class:`GreedyQPolicy` evaluates the saved q-network
directly from the zip's ``policy.pth`` (SB3's save format) with numpy, without building an SB3 model: tasks
never import an algorithm, and one greedy action costs a few microseconds instead of the ~80 us of
``DQN.predict``. It reads what the zoo trains: ``MlpPolicy`` and ``CnnPolicy`` with
:class:`sb3_nsr.common.torch_layers.SmallCNN`, ReLU activations.
"""

from __future__ import annotations

import functools
import io
import os
import zipfile
from importlib import resources
from pathlib import Path

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_nsr.common.numpy_networks import NumpyNetwork

EXPERT_DIR_VARIABLE = "SB3_NSR_EXPERT_DIR"


def shipped_expert_dir() -> Path:
    """The folder of the shipped policies: the package data ``sb3_nsr/pretrained``."""
    # The wheel installs the package as plain files (zip-safe is off), so the resource is a real folder.
    return Path(str(resources.files("sb3_nsr.pretrained")))


def expert_dir() -> Path:
    """The folder policies are read from: ``$SB3_NSR_EXPERT_DIR``, else the shipped ones."""
    return Path(os.environ.get(EXPERT_DIR_VARIABLE) or shipped_expert_dir())


def use_expert_dir(folder: str | Path) -> None:
    """Read experts and opponents from ``folder`` from now on, in this process and the ones it starts."""
    os.environ[EXPERT_DIR_VARIABLE] = str(folder)


def model_path(env_id: str, folder: str | Path | None = None) -> Path:
    """Where the policy trained on ``env_id`` lives: ``<folder>/<env_id>/<env_id>.zip``."""
    return Path(folder or expert_dir()) / env_id / f"{env_id}.zip"


class GreedyQPolicy:
    """
    The greedy policy ``argmax_a q(obs, a)`` of an SB3 ``DQN`` zip, evaluated with numpy.

    :param path: the zip written by ``DQN.save``
    :param normalize_images: divide observations by 255 (what SB3 does for ``uint8`` image spaces)
    """

    def __init__(self, path: str | Path, normalize_images: bool) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(
                f"No policy at {self.path}: train the shipped policies with `python -m zoo.train_experts`, "
                f"or point {EXPERT_DIR_VARIABLE} at a folder that has them"
            )
        try:
            with zipfile.ZipFile(self.path) as archive:
                weights = th.load(io.BytesIO(archive.read("policy.pth")), map_location="cpu", weights_only=True)
        except (zipfile.BadZipFile, KeyError, RuntimeError, EOFError) as error:
            raise ValueError(f"{self.path} is not a readable SB3 zip with a policy.pth: {error}") from error
        try:
            self.q_net = NumpyNetwork(weights, "q_net.", normalize_images)
        except ValueError as error:
            raise ValueError(f"{self.path} holds no DQN q-network: {error}") from error

    def check_observation_space(self, space: spaces.Box, user: str) -> None:
        """Raise a ``ValueError`` naming ``user`` unless observations of ``space`` fit the network's input."""
        if not self.q_net.fits(space):
            raise ValueError(
                f"{user}: the policy at {self.path} was trained on other observations than this task's "
                f"{space.shape}; pass another policy (for example 'scripted')"
            )

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """q-values, shape ``(batch, n_actions)``, of a batch of observations."""
        return self.q_net(obs)

    def __call__(self, obs: np.ndarray, rng: np.random.Generator | None = None) -> int:
        """The greedy action for one observation (``rng`` is unused: the policy is deterministic)."""
        return int(self.q_net(obs[None]).argmax())


@functools.lru_cache(maxsize=None)
def _cached_policy(path: Path, mtime: float, normalize_images: bool) -> GreedyQPolicy:
    return GreedyQPolicy(path, normalize_images)


def shipped_policy(env_id: str, normalize_images: bool) -> GreedyQPolicy:
    """The greedy policy trained on ``env_id``, read once per file (every env of a vec env shares it)."""
    path = model_path(env_id)
    mtime = path.stat().st_mtime if path.is_file() else 0.0
    return _cached_policy(path, mtime, normalize_images) if mtime else GreedyQPolicy(path, normalize_images)

