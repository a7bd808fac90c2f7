"""Off-policy learning of a team value that decomposes over agents: the part VDN and QMIX share."""

from __future__ import annotations

import contextlib
import io
import pathlib
import warnings
from collections.abc import Iterator
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import LinearSchedule, polyak_update
from torch.nn import functional as F

from sb3_nsr.common.buffers import SeededDictReplayBuffer
from sb3_nsr.common.policies import TeamQNetwork, TeamQPolicy, check_team_spaces
from sb3_nsr.common.ranges import check_ranges
from wrappers.info_keys import EXECUTED_ACTION

SelfValueDecomposition = TypeVar("SelfValueDecomposition", bound="ValueDecomposition")

LOSSES = {"mse": F.mse_loss, "huber": F.smooth_l1_loss}



class ValueDecomposition(OffPolicyAlgorithm):
    """
    Q-learning of a team value ``Q_tot(s, a) = f(Q_1(o_1, a_1), ..., Q_n(o_n, a_n); s)`` from one team reward.
    Each agent acts greedily on its own ``Q_i``; the mixer ``f`` (a sum for VDN, a monotonic network for
    QMIX) is chosen by the policy. The learning loop is DQN's, on the joint adapter's ``Dict`` observation
    and ``MultiDiscrete`` joint action.

    The arguments are DQN's, in DQN's order. The defaults are those of the zoo's ``default`` entries
    (``hyperparams/<algo>.yml``), which solve a small grid map nobody tuned for (``BENCHMARKS.md``, "A map
    of your own"): where they differ from DQN's, ``learning_starts=1000``, ``batch_size=64``, ``gamma=0.95``,
    ``train_freq=1``, ``target_update_interval=1000`` and ``exploration_fraction=0.3``.

    :param policy: the policy model to use (``MlpPolicy``, ``CnnPolicy``, ...)
    :param env: the environment to learn from (a :class:`wrappers.JointEnv`; if registered, can be str)
    :param learning_rate: the learning rate, it can be a function of the current progress remaining (from 1 to 0)
    :param buffer_size: size of the replay buffer, in joint transitions
    :param learning_starts: how many steps of the model to collect transitions for before learning starts
    :param batch_size: minibatch size for each gradient update, in joint transitions
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1), default 1 for hard update
    :param gamma: the discount factor
    :param train_freq: update the model every ``train_freq`` steps. Alternatively pass a tuple of frequency and
        unit like ``(5, "step")`` or ``(2, "episode")``.
    :param gradient_steps: how many gradient steps to do after each rollout (see ``train_freq``).
        Set to ``-1`` means to do as many gradient steps as steps done in the environment during the rollout.
    :param replay_buffer_class: replay buffer class to use; ``None`` selects :class:`sb3_nsr.common.buffers.SeededDictReplayBuffer`,
        SB3's ``DictReplayBuffer`` sampling from the learner's own generator
    :param replay_buffer_kwargs: keyword arguments to pass to the replay buffer on creation
    :param optimize_memory_usage: not available with ``Dict`` observations (SB3's ``DictReplayBuffer``)
    :param target_update_interval: update the target network every ``target_update_interval`` environment steps
    :param exploration_fraction: fraction of entire training period over which the exploration rate is reduced
    :param exploration_initial_eps: initial value of random action probability
    :param exploration_final_eps: final value of random action probability; each agent explores on its own
    :param max_grad_norm: the maximum value for the gradient clipping
    :param double_q: choose the next action with the online network and value it with the target network
        (van Hasselt et al. 2016), as EPyMARL does
    :param loss: ``"mse"`` (EPyMARL) or ``"huber"`` (SB3's DQN) between ``Q_tot`` and its TD target
    :param stats_window_size: window size for the rollout logging, specifying the number of episodes to average
        the reported success rate, mean episode length, and mean reward over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation (network sizes,
        ``share_parameters``, ``mixer_kwargs``)
    :param verbose: verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: seed for the pseudo random generators
    :param device: device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {}
    #: How many runs' minibatches a loss evaluates at once (more than 1 only within seed_batched).
    seeds_in_minibatch: int = 1
    exploration_schedule: Schedule
    q_net: TeamQNetwork
    q_net_target: TeamQNetwork
    policy: TeamQPolicy

    def __init__(
        self,
        policy: str | type[TeamQPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 5e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 1000,
        batch_size: int = 64,
        tau: float = 1.0,
        gamma: float = 0.95,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        target_update_interval: int = 1000,
        exploration_fraction: float = 0.3,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
        max_grad_norm: float = 10,
        double_q: bool = True,
        loss: str = "mse",
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if loss not in LOSSES:
            raise ValueError(f"Unknown loss {loss!r}, expected one of {sorted(LOSSES)}")
        check_ranges(
            learning_rate=learning_rate, buffer_size=buffer_size, learning_starts=learning_starts, batch_size=batch_size,
            tau=tau, gamma=gamma, train_freq=train_freq, gradient_steps=gradient_steps,
            target_update_interval=target_update_interval, exploration_fraction=exploration_fraction,
            exploration_initial_eps=exploration_initial_eps, exploration_final_eps=exploration_final_eps,
            max_grad_norm=max_grad_norm,
        )
        if isinstance(policy, str):
            # Resolved here because SB3 reserves the names "MlpPolicy"/"CnnPolicy" for non-Dict observations,
            # while every team policy reads the joint adapter's Dict.
            policy = self._get_policy_from_name(policy)
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=None,
            replay_buffer_class=replay_buffer_class or SeededDictReplayBuffer,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.MultiDiscrete,),
            support_multi_env=True,
        )
        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.exploration_fraction = exploration_fraction
        self.target_update_interval = target_update_interval
        # Counts calls to env.step() to update the target network with several envs.
        self._n_calls = 0
        self.max_grad_norm = max_grad_norm
        self.double_q = double_q
        self.loss = loss
        self.exploration_rate = 0.0
        self.np_random = np.random.RandomState(seed)

        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        check_team_spaces(self.observation_space, self.action_space)
        super()._setup_model()
        self._share_own_stream()
        self._create_aliases()
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps,
            self.exploration_final_eps,
            self.exploration_fraction,
        )
        if self.n_envs > self.target_update_interval:
            warnings.warn(
                "The number of environments used is greater than the target network "
                f"update interval ({self.n_envs} > {self.target_update_interval}), "
                "therefore the target network will be updated after each call to env.step() "
                f"which corresponds to {self.n_envs} steps."
            )

    def set_random_seed(self, seed: int | None = None) -> None:
        """SB3's seeding (the global generators, which the networks' initialisation reads, the action space and the
        envs), and the run's own stream, from which exploration and the replay buffer's minibatches draw."""
        super().set_random_seed(seed)
        self._seed_own_stream(seed)

    def _seed_own_stream(self, seed: int | None) -> None:
        # Learning never reads numpy's global generator, so that runs sharing a process (issue 32's seed batch) do
        # not depend on one another. The stream is the legacy one that np.random.seed(seed) seeded before, shared by
        # exploration and sampling in the order they drew from it then: a run learns exactly as it did.
        self.np_random = np.random.RandomState(seed)
        self._share_own_stream()

    def _share_own_stream(self) -> None:
        # A buffer of another class than ours samples from the global generator still.
        if isinstance(self.replay_buffer, SeededDictReplayBuffer):
            self.replay_buffer.rng = self.np_random

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        super().load_replay_buffer(path, truncate_last_traj)
        self._share_own_stream()

    def _create_aliases(self) -> None:
        self.q_net = self.policy.q_net
        self.q_net_target = self.policy.q_net_target

    def _on_step(self) -> None:
        """Update the exploration rate and the target network; called after each ``env.step()``."""
        self._n_calls += 1
        if self._n_calls % max(self.target_update_interval // self.n_envs, 1) == 0:
            self._update_target()
        self.exploration_rate = self.exploration_schedule(self._exploration_progress_remaining())
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def _update_target(self) -> None:
        """Move the target network towards the online one (SB3's ``tau``), every ``target_update_interval`` steps."""
        polyak_update(self.q_net.parameters(), self.q_net_target.parameters(), self.tau)

    def _exploration_progress_remaining(self) -> float:
        """The progress (from 1 to 0) the exploration schedule reads: the whole run's, as DQN's."""
        return self._current_progress_remaining

    @th.no_grad()
    def td_target(
        self,
        rewards: th.Tensor,
        next_observations: dict[str, th.Tensor],
        dones: th.Tensor,
        imposed: th.Tensor | None = None,
        imposed_actions: th.Tensor | None = None,
    ) -> th.Tensor:
        """
        The one-step target ``r + gamma * (1 - done) * Q_tot^-(s', a')`` for a batch, with the greedy
        ``a'_i = argmax_a Q_i(o'_i, a)`` (of the online network with ``double_q``).

        ``dones`` must be true terminations only: SB3's replay buffer already clears it on time-limit
        truncations (``handle_timeout_termination``), so a truncated episode is bootstrapped.

        :param imposed: (batch, n_agents), 1 where the agent's next action is not its own greedy one but
            ``imposed_actions`` (batch, n_agents): the action a wrapper will execute there (NSR-VFT's router)
        :return: tensor of shape (batch, 1)
        """
        next_agent_values = self.q_net_target(next_observations["obs"])
        greedy_net_values = self.q_net(next_observations["obs"]) if self.double_q else next_agent_values
        next_actions = greedy_net_values.argmax(dim=2)
        if imposed is not None:
            next_actions = th.where(imposed.bool(), imposed_actions.long(), next_actions)
        next_chosen = next_agent_values.gather(2, next_actions.unsqueeze(2)).squeeze(2)
        next_team_value = self.q_net_target.mix(next_chosen, next_observations["state"])
        return rewards + (1 - dones) * self.gamma * next_team_value

    def chosen_agent_values(self, observations: dict[str, th.Tensor], actions: th.Tensor) -> th.Tensor:
        """``Q_i(o_i, a_i)`` (batch, n_agents) of the joint actions (batch, n_agents)."""
        return self.q_net(observations["obs"]).gather(2, actions.long().unsqueeze(2)).squeeze(2)

    def team_value(self, observations: dict[str, th.Tensor], actions: th.Tensor) -> th.Tensor:
        """``Q_tot(s, a)`` (batch, 1) of the joint actions (batch, n_agents) in a batch of observations."""
        return self.q_net.mix(self.chosen_agent_values(observations, actions), observations["state"])

    def compute_loss(self, replay_data: Any) -> th.Tensor:
        """The loss of one minibatch: ``Q_tot`` against its TD target (subclasses add terms)."""
        target = self.td_target(replay_data.rewards, replay_data.next_observations, replay_data.dones)
        return self.regression_loss(self.team_value(replay_data.observations, replay_data.actions), target)

    def regression_loss(self, prediction: th.Tensor, target: th.Tensor) -> th.Tensor:
        """``loss`` between ``prediction`` and ``target``, averaged over a minibatch: a number, or one per run while
        :meth:`seed_batched` evaluates the K minibatches of a seed batch together, shape (K,)."""
        if self.seeds_in_minibatch == 1:
            return LOSSES[self.loss](prediction, target)
        return self.minibatch_mean(LOSSES[self.loss](prediction, target, reduction="none"))

    def minibatch_mean(self, values: th.Tensor) -> th.Tensor:
        """The mean of ``values`` (one per transition) over the minibatch, or over each run's part of it while
        :meth:`seed_batched`, shape (K,)."""
        if self.seeds_in_minibatch == 1:
            return values.mean()
        return values.view(self.seeds_in_minibatch, -1).mean(dim=1)

    def record_loss_term(self, key: str, value: th.Tensor | float) -> None:
        """Log a term of the loss as its mean over the updates since the last dump: this run's, or while
        :meth:`seed_batched`, each run's own value (shape (K,)) to that run's logger."""
        if self.seeds_in_minibatch == 1:
            self.logger.record_mean(key, float(value))
            return
        for logger, run_value in zip(self._seed_loggers, th.as_tensor(value).expand(self.seeds_in_minibatch).tolist()):
            if logger is not None:
                logger.record_mean(key, run_value)

    @contextlib.contextmanager
    def seed_batched(self, q_net: TeamQNetwork, q_net_target: TeamQNetwork, loggers: list[Any]) -> Iterator[None]:
        """
        Within the block, this learner's loss (:meth:`compute_loss`) is that of K runs of it at once: ``q_net`` and
        ``q_net_target`` are seed-batched networks (:mod:`sb3_nsr.common.seed_layers`) and a minibatch is the K runs'
        minibatches concatenated, so the loss is one per run, shape (K,), and every mean in it is a mean per run.
        :class:`sb3_nsr.common.seed_batch.SeedBatch` trains K runs this way.

        :param loggers: each run's logger, for the loss's terms (:meth:`record_loss_term`); ``None`` for a run whose
            loss is left out of this update
        """
        saved = self.q_net, self.q_net_target
        self.q_net, self.q_net_target = q_net, q_net_target
        self.seeds_in_minibatch, self._seed_loggers = len(loggers), loggers
        try:
            yield
        finally:
            self.q_net, self.q_net_target = saved
            del self.seeds_in_minibatch, self._seed_loggers  # the class's 1 again, and nothing more to save

    def update_signature(self) -> dict[str, Any]:
        """What the update reads of this learner's settings: the runs of a seed batch must agree on all of it
        (subclasses add what their loss reads)."""
        return {
            "class": type(self), "policy": type(self.policy), "device": self.device,
            "weights": [tuple(p.shape) for p in self.q_net.parameters()],
            "batch_size": self.batch_size, "gamma": self.gamma, "loss": self.loss, "double_q": self.double_q,
            "train_freq": self.train_freq, "optimizer": (self.policy.optimizer_class, self.policy.optimizer_kwargs),
        }  # fmt: skip

    def loss_state(self) -> tuple[Any, ...]:
        """What the loss reads that changes during a run (a transfer phase): the runs updated together must agree."""
        return ()

    def ready_to_update(self) -> bool:
        """Whether :meth:`train` updates now, once SB3's ``learning_starts`` has passed."""
        return True

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        if not self.ready_to_update():
            return
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)

        losses = []
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            loss = self.compute_loss(replay_data)
            losses.append(loss.item())

            self.gradient_step(loss)

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))

    def gradient_step(self, loss: th.Tensor) -> None:
        """One optimizer step of the team's networks on ``loss``, its gradient clipped to ``max_grad_norm``."""
        self.policy.optimizer.zero_grad()
        loss.backward()
        self.policy.flat_parameters.gather_gradients()
        th.nn.utils.clip_grad_norm_(self.policy.flat_parameters.flat, self.max_grad_norm)
        self.policy.optimizer.step()

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Greedy joint action, with each agent independently taking a random action with probability
        ``exploration_rate`` unless ``deterministic``.
        """
        actions, state = self.policy.predict(observation, state, episode_start, deterministic)
        if deterministic or self.exploration_rate == 0:
            return actions, state
        explore = self.np_random.random_sample(actions.shape) < self.exploration_rate
        if explore.any():
            random_actions = (self.np_random.random_sample(actions.shape) * self.action_space.nvec).astype(actions.dtype)
            actions = np.where(explore, random_actions, actions)
        return actions, state

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        # A wrapper that replaced the team's action (the NSR router, an expert-driven phase) reports the
        # action it executed; the buffer must hold that one (docs/design.md, contract 6).
        for i, info in enumerate(infos):
            if EXECUTED_ACTION in info:
                buffer_action[i] = info[EXECUTED_ACTION]
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def learn(
        self: SelfValueDecomposition,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfValueDecomposition:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def set_parameters(self, load_path_or_dict: str | dict[str, Any], exact_match: bool = True, device: th.device | str = "auto") -> None:
        params = load_path_or_dict
        if not isinstance(params, dict):
            _, params, _ = load_from_zip_file(load_path_or_dict, device=device, load_data=False)
        # Models saved before a change of the networks' layout load as they were.
        self.policy.upgrade_saved_parameters(params)
        super().set_parameters(params, exact_match, device)

    def _excluded_save_params(self) -> list[str]:
        # The run's own stream starts again from its seed on load, as SB3's global ones do.
        return [*super()._excluded_save_params(), "q_net", "q_net_target", "np_random"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer"], []
