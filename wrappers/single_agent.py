"""A one-learner PettingZoo task seen as a Gymnasium env: the paper's single-agent source MDP ``M_i``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv

from wrappers.info_keys import LOCAL_OBS


class SingleAgentEnv(gym.Env):
    """
    The source task of one agent: a task built with that agent as its only learner.

    The observation is the agent's local view (``infos[agent]["local_obs"]``, docs/design.md, contract 2), so a
    policy trained here reads the local views of the multi-agent task unchanged.

    :param parallel_env: a task whose ``possible_agents`` holds exactly one learner and which defines
        ``local_observation_space(agent)``
    """

    def __init__(self, parallel_env: ParallelEnv) -> None:
        if len(parallel_env.possible_agents) != 1:
            raise ValueError(
                f"SingleAgentEnv needs a task with exactly one learning agent, got {parallel_env.possible_agents}"
            )
        self.parallel_env = parallel_env
        self.agent = parallel_env.possible_agents[0]
        self.observation_space = parallel_env.local_observation_space(self.agent)
        self.action_space = parallel_env.action_space(self.agent)
        self.metadata = parallel_env.metadata
        self.render_mode = parallel_env.render_mode

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        _, infos = self.parallel_env.reset(seed=seed, options=options)
        return self._split_info(infos[self.agent])

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        _, rewards, terminations, truncations, infos = self.parallel_env.step({self.agent: int(action)})
        obs, info = self._split_info(infos[self.agent])
        return obs, float(rewards[self.agent]), bool(terminations[self.agent]), bool(truncations[self.agent]), info

    @staticmethod
    def _split_info(info: dict) -> tuple[np.ndarray, dict]:
        info = dict(info)
        return info.pop(LOCAL_OBS), info

    def render(self):
        return self.parallel_env.render()

    def close(self) -> None:
        self.parallel_env.close()
