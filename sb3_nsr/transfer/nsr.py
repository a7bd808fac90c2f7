"""
The N-step-return (NSR) model of a multi-agent task (the paper's Section 3.2, Algorithm 2 lines 1-12).

Each agent ``i`` gets a network ``R(s_i; psi_i)`` on its local view, fitted in the team task, while the experts
act, to the N-step return of the agent's own reward. Where the team task behaves like the agent's source task,
``R`` matches the expert's own value ``q_i(s_i, pi_i(s_i))``; where the other agents change what happens, they
differ. ``D(s_i) = |R(s_i) - q_i(s_i, pi_i(s_i))|`` measures that difference
(:func:`wrappers.nsr_router.nsr_distance`, beside the router that acts on it).

Two targets (``target=``), a measured decision (``BENCHMARKS.md``):

* ``"literal"``: Algorithm 2's plain sum ``sum_{k<N} gamma^k r_{t+k}``;
* ``"bootstrapped"``: ``sum_{k<N} gamma^k r_{t+k} + gamma^N max_a q_i(s_{t+N}, a)``, the expert's value closing
  the window, so that far from any interaction both sides of ``D`` count the same future.

Neither bootstraps past the episode's end: a window that reaches the last step just sums what is left, and the
value of the state after the last step is used only when the episode was truncated (not terminated) exactly
at ``t + N``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor, create_mlp
from torch import nn

from sb3_nsr.common.numpy_networks import NumpyNetwork
from wrappers import info_keys as keys

TARGETS = ("bootstrapped", "literal")


def n_step_returns(
    rewards: np.ndarray,
    gamma: float,
    n_steps: int,
    expert_values: np.ndarray | None = None,
    terminated: bool = True,
) -> np.ndarray:
    """
    N-step returns of one episode, for every step.

    :param rewards: the agent's rewards ``r_0 .. r_{T-1}``, shape ``(T,)``
    :param gamma: discount factor
    :param n_steps: N, the window
    :param expert_values: ``max_a q_i(s_t, a)`` for ``t = 0 .. T`` (shape ``(T + 1,)``; index ``T`` is the state
        after the last step) for the bootstrapped target, ``None`` for the literal one
    :param terminated: whether the episode ended in a terminal state (no value after it) rather than a time limit
    :return: the targets, shape ``(T,)``
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    length = len(rewards)
    discounts = gamma ** np.arange(n_steps)
    padded = np.concatenate([rewards, np.zeros(n_steps)])
    returns = np.array([padded[t : t + n_steps] @ discounts for t in range(length)])
    if expert_values is not None:
        values = np.asarray(expert_values, dtype=np.float64)
        if len(values) != length + 1:
            raise ValueError(f"expert_values needs T + 1 = {length + 1} values (the last after the final step), got {len(values)}")
        t = np.arange(length)
        inside = t + n_steps < length
        returns[inside] += gamma**n_steps * values[t[inside] + n_steps]
        if not terminated and length >= n_steps:  # the window ends exactly at a truncation
            returns[length - n_steps] += gamma**n_steps * values[length]
    return returns


class NSRCollector:
    """
    Turns the router's per-step ``info`` (``"start_local_obs"``, ``"rewards"``, ``"expert_values"``, and
    ``"final_expert_values"`` at the end) into NSR training samples, one episode at a time per env.

    :param gamma: discount factor
    :param n_step: N
    :param target: ``"bootstrapped"`` or ``"literal"``
    """

    def __init__(self, gamma: float, n_step: int, target: str) -> None:
        if target not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
        self.gamma, self.n_step, self.target = gamma, n_step, target
        self._episodes: list[dict[str, list]] = []
        self._views: list[np.ndarray] = []
        self._targets: list[np.ndarray] = []
        self._expert_values: list[np.ndarray] = []

    @property
    def n_episodes(self) -> int:
        return len(self._views)

    def add(self, dones: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """One VecEnv step: the ``dones`` and ``infos`` of every env."""
        if not self._episodes:
            self._episodes = [{"views": [], "rewards": [], "values": [], "done": [], "terminated": []} for _ in infos]
        for episode, done, info in zip(self._episodes, dones, infos):
            n_agents = len(info[keys.REWARDS])
            episode["views"].append(info[keys.START_LOCAL_OBS])
            episode["rewards"].append(info[keys.REWARDS])
            episode["values"].append(info[keys.EXPERT_VALUES])
            episode["done"].append(info.get(keys.AGENTS_DONE, np.zeros(n_agents, dtype=bool)))
            episode["terminated"].append(info.get(keys.AGENTS_TERMINATED, np.zeros(n_agents, dtype=bool)))
            if done:
                self._finish(episode, info)

    def _finish(self, episode: dict[str, list], info: dict[str, Any]) -> None:
        """Each agent's own episode ends at the step it finished (a robot on its goal), or with the team's."""
        rewards = np.array(episode["rewards"])
        values = np.array([*episode["values"], info[keys.FINAL_EXPERT_VALUES]])
        agent_done, agent_terminated = np.array(episode["done"]), np.array(episode["terminated"])
        team_terminated = not info.get("TimeLimit.truncated", False)
        length = len(rewards)
        targets = np.full(rewards.shape, np.nan, dtype=np.float32)
        for i in range(rewards.shape[1]):
            finished = np.flatnonzero(agent_done[:, i])
            end = finished[0] + 1 if len(finished) and finished[0] + 1 < length else length
            terminated = bool(agent_terminated[end - 1, i]) if end < length else team_terminated
            bootstrap = values[: end + 1, i] if self.target == "bootstrapped" else None
            targets[:end, i] = n_step_returns(rewards[:end, i], self.gamma, self.n_step, bootstrap, terminated)
        self._views.append(np.array(episode["views"]))
        self._targets.append(targets)
        self._expert_values.append(values[:length])
        for key in episode:
            episode[key] = []

    def __getstate__(self) -> dict[str, Any]:
        # Saved with the model: the finished episodes. An episode under way is dropped, since the env that was
        # playing it is reset when the model is loaded.
        return {**self.__dict__, "_episodes": []}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # Collectors saved before the expert values were kept: theirs are unknown (NaN).
        state.setdefault("_expert_values", [np.full(targets.shape, np.nan, dtype=np.float32) for targets in state["_targets"]])
        self.__dict__.update(state)

    def samples(self, episodes: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The finished episodes' views (n, n_agents, *view) and targets (n, n_agents); NaN where an agent had
        already finished (its view no longer belongs to its episode). ``episodes``: only these, by finishing order."""
        chosen = range(self.n_episodes) if episodes is None else episodes
        return np.concatenate([self._views[i] for i in chosen]), np.concatenate([self._targets[i] for i in chosen])

    def expert_values(self) -> np.ndarray:
        """``q_i(s_i, pi_i(s_i))`` of each agent's expert at the views of :meth:`samples`, shape (n, n_agents)."""
        return np.concatenate(self._expert_values)


def two_class_threshold(distances: np.ndarray) -> float:
    """
    The threshold that splits ``distances`` (positive) into two classes best on a log scale (Otsu's method on
    ``log D``: the split that maximises the variance between the classes), as the geometric mean of the
    largest value below it and the smallest above it. D is small where an agent's team task agrees with its
    source task and large where the others interfere; on a log scale the two form two groups whatever the
    task's reward scale.
    """
    logs = np.sort(np.log(np.asarray(distances, dtype=np.float64)))
    if logs.size < 2 or logs[0] == logs[-1]:
        raise ValueError(f"need at least two different distances, got {logs.size}")
    n = np.arange(1, logs.size)  # the size of the lower class for each split
    sums = np.cumsum(logs)[:-1]
    low_mean, high_mean = sums / n, (logs.sum() - sums) / (logs.size - n)
    between = n * (logs.size - n) * (low_mean - high_mean) ** 2
    between[logs[1:] == logs[:-1]] = -1.0  # a split must fall between two different values
    k = int(np.argmax(between))
    return float(np.exp((logs[k] + logs[k + 1]) / 2))


class NSRModel(nn.Module):
    """
    One network ``R(s_i; psi_i)`` per agent, each reading that agent's local view (the paper's ``psi_i``).

    :param local_observation_space: one agent's local view (the joint adapter stacks them on axis 0; pass the
        space of one agent)
    :param n_agents: number of agents
    :param net_arch: hidden layers after the features
    :param features_extractor_class: ``FlattenExtractor`` (default) or an image extractor such as ``SmallCNN``
    :param features_extractor_kwargs: its keyword arguments
    :param normalize_images: divide ``uint8`` image views by 255
    """

    def __init__(
        self,
        local_observation_space: spaces.Box,
        n_agents: int,
        net_arch: list[int] | None = None,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
    ) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.normalize_images = normalize_images and is_image_space(local_observation_space)
        networks = []
        for _ in range(n_agents):
            extractor = features_extractor_class(local_observation_space, **(features_extractor_kwargs or {}))
            head = create_mlp(extractor.features_dim, 1, [64, 64] if net_arch is None else net_arch)
            networks.append(nn.ModuleDict({"features_extractor": extractor, "q_net": nn.Sequential(*head)}))
        self.networks = nn.ModuleList(networks)

    def forward(self, local_obs: th.Tensor) -> th.Tensor:
        """:param local_obs: (batch, n_agents, *view) -> (batch, n_agents) predicted N-step returns."""
        x = local_obs.float() / (255.0 if self.normalize_images else 1.0)
        return th.cat([net["q_net"](net["features_extractor"](x[:, i])) for i, net in enumerate(self.networks)], dim=1)

    def numpy_networks(self) -> list[NumpyNetwork]:
        """Each agent's network for numpy evaluation on single views (what the router calls every step)."""
        weights = self.state_dict()
        return [NumpyNetwork(weights, f"networks.{i}.", self.normalize_images) for i in range(self.n_agents)]

    def fit(
        self,
        local_obs: np.ndarray,
        targets: np.ndarray,
        n_epochs: int = 20,
        batch_size: int = 256,
        learning_rate: float = 1e-3,
        seed: int | None = None,
    ) -> list[float]:
        """
        Least-squares regression of every agent's network on its targets.

        :param local_obs: (n_samples, n_agents, *view)
        :param targets: (n_samples, n_agents) N-step returns; NaN entries are left out
        :return: the mean loss of each epoch
        """
        optimizer = th.optim.Adam(self.parameters(), lr=learning_rate)
        obs_tensor, target_tensor = th.as_tensor(local_obs), th.as_tensor(targets, dtype=th.float32)
        generator = th.Generator().manual_seed(seed) if seed is not None else None
        losses = []
        for _ in range(n_epochs):
            order = th.randperm(len(obs_tensor), generator=generator)
            epoch = []
            for start in range(0, len(order), batch_size):
                batch = order[start : start + batch_size]
                target = target_tensor[batch]
                known = ~th.isnan(target)
                loss = ((self(obs_tensor[batch]) - target.nan_to_num())[known] ** 2).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                epoch.append(loss.item())
            losses.append(float(np.mean(epoch)))
        return losses

    @th.no_grad()
    def loss(self, local_obs: np.ndarray, targets: np.ndarray, batch_size: int = 1024) -> float:
        """The mean squared error on samples as :meth:`fit` takes them (held-out ones), NaN targets left out."""
        obs_tensor, target_tensor = th.as_tensor(local_obs), th.as_tensor(targets, dtype=th.float32)
        squared, count = 0.0, 0
        for start in range(0, len(obs_tensor), batch_size):
            target = target_tensor[start : start + batch_size]
            known = ~th.isnan(target)
            squared += float(((self(obs_tensor[start : start + batch_size]) - target.nan_to_num())[known] ** 2).sum())
            count += int(known.sum())
        return squared / count if count else float("nan")
