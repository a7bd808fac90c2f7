"""The team's networks: per-agent q-networks ``Q_i(o_i, .)``, a mixer, and the policy that holds both.

The observation is the joint adapter's ``Dict`` (``"obs"``: the agents' observations stacked on axis 1,
``"state"``: the global state), the action a ``MultiDiscrete`` with one entry per agent.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.common.utils import is_vectorized_observation
from torch import nn

from sb3_nsr.common.flat_parameters import FlatParameters
from sb3_nsr.common.numpy_networks import NumpyNetwork
from sb3_nsr.common.torch_layers import StackedMLP, stack_saved_mlps


def check_team_spaces(observation_space: spaces.Space, action_space: spaces.Space) -> None:
    """Raise a ``ValueError`` that says what is wrong unless the spaces are those of a :class:`wrappers.JointEnv`."""
    if not isinstance(observation_space, spaces.Dict) or {"obs", "state"} - set(observation_space.spaces):
        raise ValueError(
            "Team algorithms need the joint adapter's Dict observation space with keys 'obs' and 'state' "
            f"(wrap the task in wrappers.JointEnv), got {observation_space}"
        )
    if not isinstance(action_space, spaces.MultiDiscrete) or action_space.nvec.ndim != 1:
        raise ValueError(f"Team algorithms need a one-dimensional MultiDiscrete joint action space, got {action_space}")
    if observation_space["obs"].shape[0] != len(action_space.nvec):
        raise ValueError(
            f"The joint observation stacks {observation_space['obs'].shape[0]} agents "
            f"but the joint action has {len(action_space.nvec)}"
        )


def agent_observation_space(observation_space: spaces.Dict) -> spaces.Box:
    """One agent's slice of the joint observation space."""
    joint = observation_space["obs"]
    return spaces.Box(joint.low[0], joint.high[0], dtype=joint.dtype)


class AgentQNetworks(nn.Module):
    """
    The agents' q-networks. With ``share_parameters`` one network serves every agent and sees the agent's
    id as a one-hot appended to its features (homogeneous agents, as in EPyMARL); otherwise each agent has
    a network of its own (heterogeneous agents, such as the paper's two robots).

    Agents with fewer actions than the largest action set get ``-inf`` on the actions they do not have,
    so a greedy choice never picks them.

    MLP agents (flattened observations, ReLU) on the CPU can also be evaluated with numpy, reading the live
    weights in place (:meth:`numpy_q_values`): what acting does, one joint observation per env step.

    :param observation_space: one agent's observation space
    :param action_nvec: number of actions of each agent
    :param features_extractor_class: feature extractor applied to one agent's observation
    :param features_extractor_kwargs: its keyword arguments
    :param net_arch: hidden layer sizes after the features
    :param activation_fn: activation function
    :param share_parameters: one network for all agents (with agent id) or one per agent
    :param normalize_images: divide image observations by 255
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_nvec: np.ndarray,
        features_extractor_class: type[BaseFeaturesExtractor],
        features_extractor_kwargs: dict[str, Any],
        net_arch: list[int],
        activation_fn: type[nn.Module],
        share_parameters: bool,
        normalize_images: bool,
    ) -> None:
        super().__init__()
        self.observation_space = observation_space
        self.n_agents = len(action_nvec)
        self.n_actions = int(max(action_nvec))
        self.share_parameters = share_parameters
        # Decided once: this runs at every env step.
        self.scale = 255.0 if normalize_images and is_image_space(observation_space) else 1.0
        n_networks = 1 if share_parameters else self.n_agents
        id_dim = self.n_agents if share_parameters else 0
        self.extractors = nn.ModuleList(
            features_extractor_class(observation_space, **features_extractor_kwargs) for _ in range(n_networks)
        )
        heads = [
            nn.Sequential(*create_mlp(extractor.features_dim + id_dim, self.n_actions, net_arch, activation_fn))
            for extractor in self.extractors
        ]
        # Agents of their own with flattened observations: their MLPs run as one batched product per layer.
        self.stacked = not share_parameters and all(isinstance(e, FlattenExtractor) for e in self.extractors)
        self.heads = StackedMLP(heads) if self.stacked else nn.ModuleList(heads)
        self.register_buffer("agent_ids", th.eye(self.n_agents), persistent=False)
        missing = th.arange(self.n_actions)[None, :] >= th.as_tensor(action_nvec)[:, None]
        self.register_buffer("missing_actions", missing if missing.any() else None, persistent=False)
        self._is_relu_mlp = activation_fn is nn.ReLU and all(isinstance(e, FlattenExtractor) for e in self.extractors)
        self._numpy_heads: list[NumpyNetwork] | None = None

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """
        :param obs: the agents' observations, shape (batch, n_agents, *agent_obs_shape)
        :return: q-values, shape (batch, n_agents, n_actions)
        """
        batch_size = obs.shape[0]
        obs = obs.float() / self.scale
        if self.stacked:
            q_values = self.heads(obs.reshape(batch_size, self.n_agents, -1).transpose(0, 1)).transpose(0, 1)
        elif self.share_parameters:
            features = self.extractors[0](obs.reshape(batch_size * self.n_agents, *obs.shape[2:]))
            agent_ids = self.agent_ids.expand(batch_size, -1, -1).reshape(batch_size * self.n_agents, -1)
            q_values = self.heads[0](th.cat([features, agent_ids], dim=1)).view(batch_size, self.n_agents, -1)
        else:
            networks = zip(self.extractors, self.heads)
            q_values = th.stack([head(extractor(obs[:, i])) for i, (extractor, head) in enumerate(networks)], dim=1)
        if self.missing_actions is not None:
            q_values = q_values.masked_fill(self.missing_actions, -th.inf)
        return q_values

    @property
    def evaluates_with_numpy(self) -> bool:
        """Whether :meth:`numpy_q_values` can stand in for :meth:`forward` (MLP agents with ReLU, on the CPU)."""
        return self._is_relu_mlp and self.agent_ids.device.type == "cpu"

    def numpy_q_values(self, obs: np.ndarray) -> np.ndarray:
        """
        :meth:`forward` evaluated with numpy. For one observation a torch forward costs tens of microseconds of
        dispatch, the same products in numpy a few (:mod:`sb3_nsr.common.numpy_networks`). The weights are read
        in place, so every optimizer step shows at once; only where :attr:`evaluates_with_numpy`.

        :param obs: the agents' observations, shape (batch, n_agents, *agent_obs_shape)
        :return: q-values, shape (batch, n_agents, n_actions)
        """
        if self._numpy_heads is None:
            weights = [self.heads.network_weights(i) for i in range(self.n_agents)] if self.stacked else [head.state_dict() for head in self.heads]
            self._numpy_heads = [NumpyNetwork(w, "", normalize_images=False, copy=False) for w in weights]
        batch_size = len(obs)
        features = np.asarray(obs, dtype=np.float32).reshape(batch_size, self.n_agents, -1) / self.scale
        if self.share_parameters:
            inputs = np.empty((batch_size, self.n_agents, features.shape[2] + self.n_agents), dtype=np.float32)
            inputs[:, :, : features.shape[2]] = features
            inputs[:, :, features.shape[2] :] = np.eye(self.n_agents, dtype=np.float32)
            q_values = self._numpy_heads[0](inputs.reshape(batch_size * self.n_agents, -1)).reshape(batch_size, self.n_agents, -1)
        else:
            q_values = np.stack([head(features[:, i]) for i, head in enumerate(self._numpy_heads)], axis=1)
        if self.missing_actions is not None:
            q_values[:, self.missing_actions.numpy()] = -np.inf
        return q_values

    def reset_numpy_heads(self) -> None:
        """Read the weights anew at the next :meth:`numpy_q_values`: after they were moved to other tensors."""
        self._numpy_heads = None

    def upgrade_state_dict(self, state_dict: dict[str, th.Tensor], prefix: str = "") -> bool:
        """Rewrite, in place, weights saved with one ``Sequential`` per agent (before :class:`StackedMLP`); whether there were any."""
        return self.stacked and stack_saved_mlps(state_dict, f"{prefix}heads.")

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs) -> None:
        self.upgrade_state_dict(state_dict, prefix)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def _apply(self, fn, recurse=True):
        # Moving or casting the module gives it new tensors: the numpy heads would read the old ones.
        self.reset_numpy_heads()
        return super()._apply(fn, recurse)

    def __getstate__(self) -> dict[str, Any]:
        # A copy (the target network is a deep copy) must read its own weights, not the original's.
        return {**super().__getstate__(), "_numpy_heads": None}


class TeamQNetwork(nn.Module):
    """
    Agent q-networks plus a mixer ``Q_tot = f(Q_1(o_1, a_1), ..., Q_n(o_n, a_n); s)``.

    :param agents: the agents' q-networks
    :param mixer: maps chosen agent values (batch, n_agents) and the state (batch, state_dim) to (batch, 1)
    :param state_space: the global state space (an image state is divided by 255; states are flattened)
    :param normalize_images: divide image states by 255
    """

    def __init__(self, agents: AgentQNetworks, mixer: nn.Module, state_space: spaces.Box, normalize_images: bool) -> None:
        super().__init__()
        self.agents = agents
        self.mixer = mixer
        self.state_scale = 255.0 if normalize_images and is_image_space(state_space) else 1.0

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """Per-agent q-values, shape (batch, n_agents, n_actions)."""
        return self.agents(obs)

    def mix(self, agent_values: th.Tensor, state: th.Tensor) -> th.Tensor:
        """The team value ``Q_tot`` (batch, 1) of the agents' chosen values (batch, n_agents) in ``state``."""
        return self.mixer(agent_values, state.flatten(start_dim=1).float() / self.state_scale)

    def upgrade_state_dict(self, state_dict: dict[str, th.Tensor], prefix: str = "") -> bool:
        """Rewrite, in place, weights saved in an older layout of the agents' networks or the mixer; whether there were any."""
        upgraded = self.agents.upgrade_state_dict(state_dict, f"{prefix}agents.")
        upgrade_mixer = getattr(self.mixer, "upgrade_state_dict", None)
        return bool(upgrade_mixer and upgrade_mixer(state_dict, f"{prefix}mixer.")) or upgraded


class TeamQPolicy(BasePolicy):
    """
    Policy of a value-decomposition team: the online and the target :class:`TeamQNetwork`.
    Subclasses choose the mixer with ``mixer_class``; its options come in ``mixer_kwargs``.

    :param observation_space: the joint adapter's ``Dict`` space with keys ``"obs"`` and ``"state"``
    :param action_space: the joint ``MultiDiscrete`` action space
    :param lr_schedule: learning rate schedule (could be constant)
    :param net_arch: hidden layer sizes of each agent network after its features
    :param activation_fn: activation function
    :param features_extractor_class: feature extractor of one agent's observation
        (``None``: the policy's default, ``FlattenExtractor`` for ``MlpPolicy``, :class:`SmallCNN` for ``CnnPolicy``)
    :param features_extractor_kwargs: keyword arguments to pass to the features extractor
    :param share_parameters: one agent network for all agents (agent id appended) or one network per agent
    :param mixer_kwargs: keyword arguments of the mixer
    :param normalize_images: whether to divide image observations and states by 255
    :param optimizer_class: the optimizer to use, ``th.optim.Adam`` by default
    :param optimizer_kwargs: additional keyword arguments, excluding the learning rate, to pass to the optimizer
    """

    mixer_class: type[nn.Module]
    default_features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor
    q_net: TeamQNetwork
    q_net_target: TeamQNetwork

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.MultiDiscrete,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] | None = None,
        features_extractor_kwargs: dict[str, Any] | None = None,
        share_parameters: bool = True,
        mixer_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        check_team_spaces(observation_space, action_space)
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class or self.default_features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
        )
        self.net_arch = [64, 64] if net_arch is None else net_arch
        self.activation_fn = activation_fn
        self.share_parameters = share_parameters
        self.mixer_kwargs = {} if mixer_kwargs is None else mixer_kwargs
        if optimizer_kwargs is None and optimizer_class is th.optim.Adam:
            # The fused kernel updates all parameters at once: several times faster for small networks.
            self.optimizer_kwargs = {"fused": True}
        self._build(lr_schedule)

    @property
    def n_agents(self) -> int:
        return len(self.action_space.nvec)

    def _build(self, lr_schedule: Schedule) -> None:
        self.q_net = self.make_q_net()
        self.q_net_target = copy.deepcopy(self.q_net)
        self.q_net_target.train(False)
        self._flag_only_modules: list[nn.Module] | None = None
        self.flat_parameters = FlatParameters(self.q_net)
        self.optimizer = self.optimizer_class([self.flat_parameters.flat], lr=lr_schedule(1), **self.optimizer_kwargs)

    def _apply(self, fn, recurse=True):
        module = super()._apply(fn, recurse)
        if hasattr(self, "optimizer") and not self.flat_parameters.is_intact:
            self.flat_parameters.rebuild(self.optimizer)
        return module

    def make_q_net(self) -> TeamQNetwork:
        state_space = self.observation_space["state"]
        agents = AgentQNetworks(
            agent_observation_space(self.observation_space),
            self.action_space.nvec,
            self.features_extractor_class,
            self.features_extractor_kwargs,
            self.net_arch,
            self.activation_fn,
            self.share_parameters,
            self.normalize_images,
        )
        mixer = self.mixer_class(n_agents=self.n_agents, state_dim=int(np.prod(state_space.shape)), **self.mixer_kwargs)
        return TeamQNetwork(agents, mixer, state_space, self.normalize_images).to(self.device)

    def obs_to_tensor(self, observation: dict[str, np.ndarray]) -> tuple[PyTorchObs, bool]:
        """
        The joint observation as batched tensors, and whether it was already batched.

        SB3's version deep-copies the dict and inspects every key for image layouts; a team observation is
        channel-first by construction, and acting only reads ``"obs"``, so this one converts without copies
        (SB3's checks still raise their messages on wrong shapes).
        """
        if not isinstance(observation, dict):
            raise ValueError(f"Team policies take the joint adapter's Dict observation, got {type(observation).__name__}")
        vectorized = is_vectorized_observation(np.asarray(observation["obs"]), self.observation_space["obs"])
        device = self.device
        return {
            key: th.as_tensor(np.asarray(observation[key]), device=device).reshape(-1, *space.shape)
            for key, space in self.observation_space.spaces.items()
        }, vectorized

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict``; MLP agents on the CPU act through numpy (:meth:`AgentQNetworks.numpy_q_values`)."""
        agents = self.q_net.agents
        if not agents.evaluates_with_numpy:
            return super().predict(observation, state, episode_start, deterministic)
        self.set_training_mode(False)
        if not isinstance(observation, dict):
            raise ValueError(f"Team policies take the joint adapter's Dict observation, got {type(observation).__name__}")
        obs = np.asarray(observation["obs"])
        obs_space = self.observation_space["obs"]
        vectorized = is_vectorized_observation(obs, obs_space)
        actions = agents.numpy_q_values(obs.reshape(-1, *obs_space.shape)).argmax(axis=2)
        return (actions if vectorized else actions[0]), state

    def forward(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, obs: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        return self.q_net(obs["obs"]).argmax(dim=2)

    def set_training_mode(self, mode: bool) -> None:
        # SB3 switches modes twice per env step (acting, then updating). ``nn.Module.train`` walks the tree
        # through ``__setattr__`` each time, a third of a millisecond for a QMIX team; setting the flags of a
        # list made once does the same (for modules that keep nn.Module's ``train``) in a few microseconds.
        if mode == self.training:
            return
        if self._flag_only_modules is None:
            modules = list(self.q_net.modules())
            self._flag_only_modules = modules if all(type(m).train is nn.Module.train for m in modules) else []
        if self._flag_only_modules:
            for module in self._flag_only_modules:
                module.training = mode
        else:
            self.q_net.train(mode)
        self.training = mode

    def upgrade_saved_parameters(self, params: dict[str, Any]) -> None:
        """
        Rewrite, in place, saved parameters (SB3's ``get_parameters``: ``"policy"``, ``"policy.optimizer"``) of
        a model whose networks had an older layout (:meth:`TeamQNetwork.upgrade_state_dict`): the online and
        target networks, and the optimizer's state of each online parameter, rewritten the way the parameters are
        and concatenated into the state of :attr:`flat_parameters` (saved before it, one state per parameter).
        """
        policy = params.get("policy", {})
        # A saved state dict lists the parameters in the order of parameters(), which the optimizer's state follows.
        old_names = [name for name in policy if name.startswith("q_net.")]
        upgraded = self.q_net.upgrade_state_dict(policy, "q_net.")
        self.q_net_target.upgrade_state_dict(policy, "q_net_target.")
        optimizer = params.get("policy.optimizer")
        if optimizer is None or len(optimizer["param_groups"][0]["params"]) == 1:
            return
        # Saved before FlatParameters: one optimizer state per parameter, now one for the flat tensor.
        indices = optimizer["param_groups"][0]["params"]
        optimizer["param_groups"][0]["params"] = [0]
        old_state = [optimizer["state"].get(index, {}) for index in indices]
        optimizer["state"] = {}
        if not old_state[0]:
            return
        new_names = [f"q_net.{name}" for name, _ in self.q_net.named_parameters()]
        flat_state: dict[str, Any] = {}
        for key, value in old_state[0].items():
            if isinstance(value, th.Tensor) and value.ndim > 0:  # per element (Adam's moments): laid out as the weights
                per_element = {name: state[key] for name, state in zip(old_names, old_state)}
                if upgraded:
                    self.q_net.upgrade_state_dict(per_element, "q_net.")
                flat_state[key] = th.cat([per_element[name].reshape(-1) for name in new_names])
            else:  # per parameter (Adam's step count): the same for all
                flat_state[key] = value
        optimizer["state"] = {0: flat_state}

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                net_arch=self.net_arch,
                activation_fn=self.activation_fn,
                share_parameters=self.share_parameters,
                mixer_kwargs=self.mixer_kwargs,
                lr_schedule=self._dummy_schedule,
                optimizer_class=self.optimizer_class,
                optimizer_kwargs=self.optimizer_kwargs,
                features_extractor_class=self.features_extractor_class,
                features_extractor_kwargs=self.features_extractor_kwargs,
            )
        )
        return data

