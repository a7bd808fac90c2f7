"""
Team tasks of a user's, from a third-party package: mpe2's ``simple_spread`` with one-agent sources, two agents
and two landmarks (``Spread-v0``) or three of each (``Spread3-v0``). They are issue 30's held-out tasks: declared
here, their expert trained by the zoo, and never used to choose a default.

Each agent is given a landmark, ``agent_i`` the ``i``-th, and its local view is what the one-agent
``simple_spread`` (one agent, one landmark) shows: its velocity, its position, and where its landmark lies from it.
Its expert goes there. The team is rewarded, as mpe2 rewards it, for how close the nearest agent is to each
landmark (all agents share it), and each agent is penalised for its collisions, ``local_ratio`` weighing the two.
The experts cannot see each other, so they collide where their ways cross, and they never swap landmarks when the
other one is nearer. Rewards are mpe2's scale: about -1 a step each, -50 a random team's episode.

    python -m zoo.train_experts --team Spread-v0 --out spread_experts --gym-packages docs.examples.spread_task
    python -m zoo.train --algo nsr_qmix --env Spread-v0 --expert-dir spread_experts --gym-packages docs.examples.spread_task
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from mpe2 import simple_spread_v3
from pettingzoo.utils.wrappers import BaseParallelWrapper

import sb3_nsr

N_AGENTS = 2
#: The one-agent source task's view: velocity (2), position (2), the landmark's relative position (2).
VIEW = slice(0, 4)


class SpreadTask(BaseParallelWrapper):
    """mpe2's ``simple_spread`` with the task contract's local views (``infos[agent]["local_obs"]``)."""

    def __init__(self, n_agents: int = N_AGENTS, max_cycles: int = 25, local_ratio: float = 0.5, render_mode: str | None = None) -> None:
        super().__init__(simple_spread_v3.parallel_env(N=n_agents, max_cycles=max_cycles, local_ratio=local_ratio,
                                                       render_mode=render_mode))  # fmt: skip
        self.landmark = {agent: i for i, agent in enumerate(self.possible_agents)}
        self._view_space = spaces.Box(-np.inf, np.inf, (6,), np.float32)

    def local_observation_space(self, agent: str) -> spaces.Box:
        return self._view_space

    @property
    def state_space(self) -> spaces.Box:
        return self.env.state_space

    def state(self) -> np.ndarray:
        return self.env.state()

    def _with_views(self, observations: dict, infos: dict) -> dict:
        for agent, obs in observations.items():
            # After velocity and position come the landmarks' relative positions, in landmark order.
            start = 4 + 2 * self.landmark[agent]
            view = np.concatenate([obs[VIEW], obs[start : start + 2]]).astype(np.float32)
            infos[agent] = {**infos.get(agent, {}), "local_obs": view}
        return infos

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        return observations, self._with_views(observations, dict(infos))

    def step(self, actions: dict):
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        return observations, rewards, terminations, truncations, self._with_views(observations, dict(infos))


def team_task(n_agents: int = N_AGENTS, max_cycles: int = 25, local_ratio: float = 0.5, render_mode: str | None = None) -> SpreadTask:
    return SpreadTask(n_agents, max_cycles, local_ratio, render_mode)


def source_task(max_cycles: int = 25, render_mode: str | None = None) -> SpreadTask:
    """One agent, one landmark: its observation is the team task's local view."""
    return SpreadTask(1, max_cycles, local_ratio=0.5, render_mode=render_mode)


sb3_nsr.register_team_task(
    "Spread-v0",
    team_task,
    sources={f"agent_{i}": "SpreadSource-v0" for i in range(N_AGENTS)},  # every agent's expert is the one-agent task's
    source_envs={"SpreadSource-v0": functools.partial(source_task)},
)
sb3_nsr.register_team_task("Spread3-v0", functools.partial(team_task, n_agents=3),
                           sources={f"agent_{i}": "SpreadSource-v0" for i in range(3)})  # fmt: skip
