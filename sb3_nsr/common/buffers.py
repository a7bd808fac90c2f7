"""SB3's ``DictReplayBuffer`` drawing its minibatches from a generator of its own, at indices its subclasses can read."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize


class SeededDictReplayBuffer(DictReplayBuffer):
    """
    SB3's ``DictReplayBuffer`` whose minibatches come from ``self.rng`` instead of numpy's global generator, so that
    a run's sampling does not depend on what else draws from that generator in its process (several seeds side by
    side, issue 32); the learner hands it its own stream. It draws what SB3's ``sample`` draws, in the same order, so
    a learner whose stream is seeded as ``np.random.seed`` seeded the global one samples the same minibatches as
    before. Its draw is split in two, the indices (:meth:`draw_indices`) and the samples there (:meth:`samples_at`),
    so that a subclass reads its own per-transition arrays at the same draw.
    """

    def __init__(self, buffer_size: int, observation_space, action_space, *args: Any, **kwargs: Any) -> None:
        super().__init__(buffer_size, observation_space, action_space, *args, **kwargs)
        self.rng = np.random.RandomState()

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if "rng" not in state:  # a buffer pickled before it had a generator of its own
            self.rng = np.random.RandomState()

    def draw_indices(self, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        """A minibatch's (transition, env) pairs, uniformly over what the buffer holds, as SB3's ``sample`` draws them."""
        upper_bound = self.buffer_size if self.full else self.pos
        return self.rng.randint(0, upper_bound, size=batch_size), self.rng.randint(0, self.n_envs, size=batch_size)

    def samples_at(self, batch_indices: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None) -> DictReplayBufferSamples:
        def observations(storage: dict[str, np.ndarray]) -> dict[str, th.Tensor]:
            raw = {key: value[batch_indices, env_indices] for key, value in storage.items()}
            return {key: self.to_torch(value) for key, value in self._normalize_obs(raw, env).items()}

        # SB3's convention: a time-limit truncation is not a termination (the target bootstraps through it).
        dones = self.dones[batch_indices, env_indices] * (1 - self.timeouts[batch_indices, env_indices])
        return DictReplayBufferSamples(
            observations=observations(self.observations),
            actions=self.to_torch(self.actions[batch_indices, env_indices].reshape(len(batch_indices), -1)),
            next_observations=observations(self.next_observations),
            dones=self.to_torch(dones.reshape(-1, 1)),
            rewards=self.to_torch(self._normalize_reward(self.rewards[batch_indices, env_indices].reshape(-1, 1), env)),
        )

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DictReplayBufferSamples:  # type: ignore[override]
        return self.samples_at(*self.draw_indices(batch_size), env)
