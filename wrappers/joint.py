"""
The joint team adapter: a PettingZoo ``ParallelEnv`` seen as one Gymnasium env for the whole team
(docs/design.md, contract 3).

The team's observation is a ``Dict`` with the stacked per-agent observations (``"obs"``) and the global state
(``"state"``), so SB3's ``DictReplayBuffer`` stores state and next state for QMIX; the team's action is a
``MultiDiscrete`` joint action; the reward is the task's scalar team reward. Per-agent rewards and the agents'
stacked local views (docs/design.md, contract 2) travel in ``info``.

Decisions (they hold for any task, including ones this module has never seen):

- **Observation stacking.** Rows follow ``possible_agents`` order. When every agent has a ``Box`` observation
  space of the same shape and dtype, the observations are stacked as they are (dtype and per-agent bounds kept,
  so uint8 images stay uint8). Otherwise (heterogeneous shapes or dtypes, e.g. MPE's ``simple_tag``) each
  observation is flattened and zero-padded to the longest one, as float32; a padded entry has the bounds
  of that column over the agents that have it, widened to contain 0 (not ``[0, 0]``, a degenerate interval).
  Non-``Box`` observation spaces (``Discrete``, ``Dict``, ...) are refused with a ``TypeError``: wrap the
  task so it emits arrays (e.g. one-hot) first. Local views (``local_observation_space``) follow the same rule.
- **State.** With ``state=None`` the task's ``state()`` / ``state_space`` (a ``Box``) are used when the task
  provides them; otherwise, and always with ``state=False``, the state is the concatenation, in
  ``possible_agents`` order, of the flattened observations (unpadded; same dtype as ``"obs"``).
  ``state=True`` on a task without a ``Box`` ``state_space`` raises ``ValueError``.
- **Team reward.** ``parallel_env.team_reward(rewards)`` when the task defines it, else the sum of the agents'
  rewards.
- **Episode end.** The team episode ends when every agent is done (terminated, truncated or no longer in
  ``parallel_env.agents``). It is ``terminated`` iff every agent that finished on that last step terminated;
  otherwise it is ``truncated`` (a time limit: SB3 then bootstraps, and its VecEnvs add
  ``info["TimeLimit.truncated"]``). An agent that leaves without either flag counts as truncated.
- **Agents leaving early** (generic PettingZoo tasks): from the step after they finish, their observation and
  local-view rows are zeros, their reward is 0, and their part of the joint action is not sent to the task.
- **Agents finished but still present** (a robot parked on its goal, still blocking the cell): a task says that an
  agent's own episode is over while the agent stays in the task with ``infos[agent]["finished"] = True``. From
  that step on the agent counts as done and terminated (``info["agents_done"]``, ``info["agents_terminated"]``),
  so per-agent learners (the NSR model, the router) end its episode there. Everything else goes on as the task
  has it: its rows are the task's observation, local view and reward, and its action is still sent.
- **Actions.** Every agent needs a ``Discrete`` action space starting at 0 (``TypeError`` otherwise).
- **Action checks.** ``step`` accepts an integer array-like (numpy integers or Python ints) of shape
  ``(n_agents,)`` within ``action_space.nvec``; anything else, floats included even when integral, raises
  ``ValueError`` saying what was expected and what came.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from wrappers import info_keys as keys


class _Stacker:
    """
    Stacks one array per agent into one array, following the stacking rule of the module docstring.

    :param agents: the agents' names, in ``possible_agents`` order (for error messages)
    :param agent_spaces: the agents' ``Box`` spaces, in the same order
    :param what: what the spaces describe, for error messages (e.g. ``"observation"``)
    """

    def __init__(self, agents: list[str], agent_spaces: list[spaces.Space], what: str) -> None:
        for agent, space in zip(agents, agent_spaces):
            if not isinstance(space, spaces.Box):
                raise TypeError(
                    f"JointEnv supports Box {what} spaces only, agent {agent!r} has {space}; "
                    "wrap the task so that it emits arrays (e.g. one-hot encode Discrete observations)"
                )
        first = agent_spaces[0]
        self.homogeneous = all(s.shape == first.shape and s.dtype == first.dtype for s in agent_spaces)
        if self.homogeneous:
            self.dtype = first.dtype
            self.space = spaces.Box(
                low=np.stack([s.low for s in agent_spaces]),
                high=np.stack([s.high for s in agent_spaces]),
                dtype=first.dtype,
            )
            self._zero_row = np.zeros(first.shape, dtype=first.dtype)
            # Flattened concatenation is the stacked array read in C order.
            self.flat_space = spaces.Box(self.space.low.reshape(-1), self.space.high.reshape(-1), dtype=first.dtype)
        else:
            self.dtype = np.dtype(np.float32)
            self.sizes = [int(np.prod(s.shape)) for s in agent_spaces]
            width = max(self.sizes)
            low = np.full((len(agent_spaces), width), np.nan, dtype=np.float32)
            high = np.full((len(agent_spaces), width), np.nan, dtype=np.float32)
            for i, (s, size) in enumerate(zip(agent_spaces, self.sizes)):
                low[i, :size] = s.low.reshape(-1)
                high[i, :size] = s.high.reshape(-1)
            # A padded entry is always 0, but bounds [0, 0] would read as a degenerate space (gymnasium warns);
            # it gets the column's bounds over the agents that have that entry, widened to contain 0.
            pad = np.isnan(low)
            col_low = np.minimum(np.nanmin(low, axis=0), 0.0)
            col_high = np.maximum(np.nanmax(high, axis=0), 0.0)
            low[pad] = np.broadcast_to(col_low, low.shape)[pad]
            high[pad] = np.broadcast_to(col_high, high.shape)[pad]
            self.space = spaces.Box(low=low, high=high, dtype=np.float32)
            # Positions of the real (unpadded) entries in the flattened stacked array.
            self._unpadded = np.concatenate(
                [np.arange(size, dtype=np.intp) + i * width for i, size in enumerate(self.sizes)]
            )
            self.flat_space = spaces.Box(low.reshape(-1)[self._unpadded], high.reshape(-1)[self._unpadded])

    def stack(self, rows: list[Any]) -> np.ndarray:
        """
        :param rows: one array per agent, all present
        :return: a fresh stacked array of ``self.space``
        """
        if self.homogeneous:
            # np.array on a list of equal-shape arrays stacks them ~3x faster than np.stack; the declared dtype
            # keeps a task that returns float64 for a float32 space from leaking float64 out.
            return np.array(rows, dtype=self.dtype)
        out = np.zeros(self.space.shape, dtype=np.float32)
        for i, (row, size) in enumerate(zip(rows, self.sizes)):
            out[i, :size] = np.ravel(row)
        return out

    def stack_partial(self, rows: list[Any]) -> np.ndarray:
        """
        :param rows: one array per agent, ``None`` for an agent without one (it left), which gets a zero row
        :return: a fresh stacked array of ``self.space``
        """
        if self.homogeneous:
            return self.stack([self._zero_row if row is None else row for row in rows])
        out = np.zeros(self.space.shape, dtype=np.float32)
        for i, (row, size) in enumerate(zip(rows, self.sizes)):
            if row is not None:
                out[i, :size] = np.ravel(row)
        return out

    def flatten(self, stacked: np.ndarray) -> np.ndarray:
        """
        :param stacked: an array of ``self.space``
        :return: a fresh array of ``self.flat_space``: the agents' flattened rows, concatenated, without padding
        """
        if self.homogeneous:
            return stacked.reshape(-1).copy()
        return stacked.reshape(-1)[self._unpadded]


def _task_state_space(parallel_env: ParallelEnv) -> spaces.Box | None:
    # PettingZoo's base class has no ``state_space`` (AttributeError); some tasks raise NotImplementedError.
    try:
        space = parallel_env.state_space
    except (AttributeError, NotImplementedError):
        return None
    return space if isinstance(space, spaces.Box) else None


class JointEnv(gym.Env):
    """
    A cooperative PettingZoo task as one Gymnasium env for the team (see the module docstring for the rules).

    Observation: ``Dict({"obs": Box(n_agents, *obs_shape), "state": Box(state_shape)})``. Action:
    ``MultiDiscrete([action_space(a).n for a in possible_agents])``. Reward: the team reward. ``info`` holds
    ``"rewards"`` (float32 array of per-agent rewards) and, when the task has ``local_observation_space(agent)``,
    ``"local_obs"`` (the agents' local views stacked like the observations, of ``self.local_observation_space``).
    Once some agent has finished, every step's ``info`` also holds ``"agents_done"`` (bool per agent: its own
    episode is over, because it left the task or its info says ``"finished"``) and ``"agents_terminated"`` (it
    ended by termination, not truncation); steps without these keys have every agent still in.

    :param parallel_env: the task; its ``possible_agents`` are the learners, each with a ``Discrete`` action space
    :param state: ``None``: the task's ``state()`` if it has a ``state_space``, else the concatenated observations;
        ``True``: the task's state (``ValueError`` if it has none); ``False``: the concatenated observations
    """

    def __init__(self, parallel_env: ParallelEnv, state: bool | None = None) -> None:
        self.parallel_env = parallel_env
        self.agents: list[str] = list(parallel_env.possible_agents)
        self.n_agents = len(self.agents)
        if self.n_agents == 0:
            raise ValueError("JointEnv needs a task with at least one agent in possible_agents")

        action_spaces = [parallel_env.action_space(a) for a in self.agents]
        for agent, space in zip(self.agents, action_spaces):
            if not isinstance(space, spaces.Discrete):
                raise TypeError(f"JointEnv needs Discrete action spaces, agent {agent!r} has {space}")
            if int(space.start) != 0:
                raise TypeError(f"JointEnv needs Discrete action spaces starting at 0, agent {agent!r} has {space}")
        self.action_space = spaces.MultiDiscrete([int(s.n) for s in action_spaces])
        self._nvec = [int(s.n) for s in action_spaces]
        self._action_shape = (self.n_agents,)

        self._obs = _Stacker(self.agents, [parallel_env.observation_space(a) for a in self.agents], "observation")

        state_space = _task_state_space(parallel_env)
        if state is True and state_space is None:
            raise ValueError(
                f"state=True but the task {type(parallel_env).__name__} has no Box state_space / state(); "
                "use state=None or state=False to use the concatenated agent observations"
            )
        self.uses_task_state = state_space is not None and state is not False
        if not self.uses_task_state:
            state_space = self._obs.flat_space
        self._state_dtype = state_space.dtype
        self.observation_space = spaces.Dict({"obs": self._obs.space, "state": state_space})

        self._local: _Stacker | None = None
        if callable(getattr(parallel_env, "local_observation_space", None)):
            self._local = _Stacker(
                self.agents, [parallel_env.local_observation_space(a) for a in self.agents], "local observation"
            )
        self.local_observation_space: spaces.Box | None = None if self._local is None else self._local.space

        team_reward = getattr(parallel_env, "team_reward", None)
        self._team_reward = team_reward if callable(team_reward) else None

        self.render_mode = getattr(parallel_env, "render_mode", None)
        self.metadata = dict(getattr(parallel_env, "metadata", {}) or {})
        self.metadata.setdefault("render_modes", [])

        # Per-episode bookkeeping: ``_done[i]`` once agent i has finished, ``_left[i]`` once it is no longer in the
        # task (a finished agent may stay); the fast path runs while nobody has finished.
        self._done = np.zeros(self.n_agents, dtype=bool)
        self._left = np.zeros(self.n_agents, dtype=bool)
        self._terminated = np.zeros(self.n_agents, dtype=bool)
        self._all_live = True
        self._episode_over = True

    # ------------------------------------------------------------------ helpers
    def _state(self, stacked_obs: np.ndarray) -> np.ndarray:
        if self.uses_task_state:
            return np.asarray(self.parallel_env.state(), dtype=self._state_dtype)
        return self._obs.flatten(stacked_obs)

    def _bad_action(self, action: Any, problem: str) -> ValueError:
        return ValueError(
            f"Invalid joint action {action!r}: {problem}. Expected integers of shape {self._action_shape} "
            f"with 0 <= action[i] < {self._nvec}[i] (possible_agents {self.agents})"
        )

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        observations, infos = self.parallel_env.reset(seed=seed, options=options)
        live = set(self.parallel_env.agents)
        self._done[:] = [agent not in live for agent in self.agents]
        self._left[:] = self._done
        self._terminated[:] = False
        self._all_live = not self._done.any()
        self._episode_over = False
        if self._all_live:
            obs = self._obs.stack([observations[a] for a in self.agents])
        else:
            obs = self._obs.stack_partial([observations.get(a) for a in self.agents])
        info: dict[str, Any] = {keys.REWARDS: np.zeros(self.n_agents, dtype=np.float32)}
        if self._local is not None:
            info[keys.LOCAL_OBS] = self._local.stack_partial(
                [infos[a][keys.LOCAL_OBS] if a in infos else None for a in self.agents]
            )
        try:
            state = self._state(obs)
        except NotImplementedError as error:
            raise ValueError(
                f"The task {type(self.parallel_env).__name__} declares a state_space but state() is not implemented; "
                "build JointEnv with state=False to use the concatenated agent observations"
            ) from error
        return {"obs": obs, "state": state}, info

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._episode_over:
            raise RuntimeError("JointEnv.step() called after the team episode ended (or before reset()); call reset()")
        arr = np.asarray(action)
        if arr.dtype.kind not in "iu":
            raise self._bad_action(action, f"dtype {arr.dtype} is not an integer dtype")
        if arr.shape != self._action_shape:
            raise self._bad_action(action, f"shape {arr.shape} != {self._action_shape}")
        acts = arr.tolist()
        # Python-level range check: on the short lists of a team it is faster than numpy ufuncs (~0.5 us).
        if min(acts) < 0 or not all(map(int.__lt__, acts, self._nvec)):
            raise self._bad_action(action, "out of range")

        agents = self.agents
        if self._all_live:
            return self._step_all_live(dict(zip(agents, acts)))
        return self._step_partial({a: act for a, act, left in zip(agents, acts, self._left) if not left})

    def _step_all_live(self, actions: dict[str, int]):
        agents = self.agents
        observations, rewards, terminations, truncations, infos = self.parallel_env.step(actions)
        if (
            any(terminations.values())
            or any(truncations.values())
            or len(self.parallel_env.agents) != self.n_agents
            or any(info.get(keys.FINISHED, False) for info in infos.values())
        ):
            # Someone finished: let the general path do the bookkeeping (its observations are still all present).
            return self._finish_step(observations, rewards, terminations, truncations, infos)
        obs = self._obs.stack([observations[a] for a in agents])
        reward_list = [rewards[a] for a in agents]
        info: dict[str, Any] = {keys.REWARDS: np.array(reward_list, dtype=np.float32)}
        if self._local is not None:
            info[keys.LOCAL_OBS] = self._local.stack([infos[a][keys.LOCAL_OBS] for a in agents])
        team = self._team_reward(rewards) if self._team_reward is not None else sum(reward_list)
        return {"obs": obs, "state": self._state(obs)}, float(team), False, False, info

    def _step_partial(self, actions: dict[str, int]):
        return self._finish_step(*self.parallel_env.step(actions))

    def _finish_step(self, observations, rewards, terminations, truncations, infos):
        agents = self.agents
        was_done, was_left = self._done.copy(), self._left.copy()
        still_in = set(self.parallel_env.agents)
        all_terminated = True
        finished_any = False
        for i, agent in enumerate(agents):
            if was_left[i]:
                continue
            term = bool(terminations.get(agent, False))
            trunc = bool(truncations.get(agent, False))
            leaving = term or trunc or agent not in still_in
            self._left[i] = leaving
            finished = bool(infos.get(agent, {}).get(keys.FINISHED, False))
            if not was_done[i] and (leaving or finished):
                self._done[i] = True
                # An agent that terminated, or finished its task, in the step the time limit came counts as
                # terminated (gymnasium's precedence).
                self._terminated[i] = term or finished
                finished_any = True
                all_terminated = all_terminated and bool(self._terminated[i])
        self._all_live = not self._done.any()

        # Agents that left before this step show zeros; those leaving now still show their last observation.
        obs = self._obs.stack_partial([None if was_left[i] else observations.get(a) for i, a in enumerate(agents)])
        reward_list = [0.0 if was_left[i] else float(rewards.get(a, 0.0)) for i, a in enumerate(agents)]
        info: dict[str, Any] = {
            keys.REWARDS: np.array(reward_list, dtype=np.float32),
            keys.AGENTS_DONE: self._done.copy(),
            keys.AGENTS_TERMINATED: self._terminated.copy(),
        }
        if self._local is not None:
            info[keys.LOCAL_OBS] = self._local.stack_partial(
                [None if was_left[i] or a not in infos else infos[a].get(keys.LOCAL_OBS) for i, a in enumerate(agents)]
            )
        team = self._team_reward(rewards) if self._team_reward is not None else sum(reward_list)

        terminated = truncated = False
        if self._done.all() or not still_in:
            self._done[:] = True
            self._episode_over = True
            terminated = finished_any and all_terminated
            truncated = not terminated
        return {"obs": obs, "state": self._state(obs)}, float(team), terminated, truncated, info

    def render(self):
        return self.parallel_env.render()

    def close(self) -> None:
        self.parallel_env.close()
