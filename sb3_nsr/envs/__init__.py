"""The multi-agent tasks of the paper's Section 4, and their single-agent source tasks.

Each task is a versioned PettingZoo ``ParallelEnv`` module (``gridworld_v0``, ``predator_prey_v0``,
``pacman_v0``). Importing this package registers two kinds of Gymnasium ids:

* team ids (``GridWorldMap1-v0``, ``GridWorldMap2-v0``, ``PredatorPrey-v0``, ``PacMan-v0``): the task behind
  :class:`wrappers.JointEnv`, one ``gymnasium.Env`` for the whole team, ready for ``VDN`` and ``QMIX``;
* source ids (``GridWorldMap1Robot1-v0``, ..., ``PredatorPreySingle-v0``, ``PacManSingleGhost-v0``): the
  paper's single-agent MDP ``M_i``, the same world with one learner alone, behind
  :class:`wrappers.SingleAgentEnv`. Their observation is that agent's local view, so an expert trained on
  a source id reads ``info["local_obs"]`` of the team task unchanged;
* opponent ids (``PredatorPreyEscape-v0``, ``PacManPlayer-v0``): the tasks of the agents that do not learn in
  the team tasks, the prey fleeing scripted chasers and Pac-Man eating pellets among scripted ghosts. The DQN
  policies trained there drive the prey and Pac-Man of the team and source tasks by default.

Keyword arguments given to ``gymnasium.make`` go to the task's ``parallel_env``.
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym


def make_parallel_env(task: str, **task_kwargs: Any):
    """Build a task's PettingZoo ``ParallelEnv`` from its module name (for example ``"gridworld_v0"``)."""
    return importlib.import_module(f"sb3_nsr.envs.{task}").parallel_env(**task_kwargs)


def make_team_env(task: str, **task_kwargs: Any) -> gym.Env:
    """Entry point of the team ids: the task behind the joint adapter."""
    from wrappers import JointEnv

    return JointEnv(make_parallel_env(task, **task_kwargs))


def make_source_env(task: str, **task_kwargs: Any) -> gym.Env:
    """Entry point of the source ids: the task with one learner, seen through its local view."""
    from wrappers import SingleAgentEnv

    return SingleAgentEnv(make_parallel_env(task, **task_kwargs))


TEAM_IDS: dict[str, tuple[str, dict[str, Any]]] = {
    "GridWorldMap1-v0": ("gridworld_v0", {"map_name": "map1"}),
    "GridWorldMap2-v0": ("gridworld_v0", {"map_name": "map2"}),
    "PredatorPrey-v0": ("predator_prey_v0", {}),
    "PacMan-v0": ("pacman_v0", {}),
}

SOURCE_IDS: dict[str, tuple[str, dict[str, Any]]] = {
    "GridWorldMap1Robot1-v0": ("gridworld_v0", {"map_name": "map1", "robots": ("robot_1",)}),
    "GridWorldMap1Robot2-v0": ("gridworld_v0", {"map_name": "map1", "robots": ("robot_2",)}),
    "GridWorldMap2Robot1-v0": ("gridworld_v0", {"map_name": "map2", "robots": ("robot_1",)}),
    "GridWorldMap2Robot2-v0": ("gridworld_v0", {"map_name": "map2", "robots": ("robot_2",)}),
    # A randomly moving prey: a lone adversary never learns to catch the fleeing DQN prey (BENCHMARKS.md).
    "PredatorPreySingle-v0": ("predator_prey_v0", {"num_adversaries": 1, "prey_policy": "random"}),
    "PacManSingleGhost-v0": ("pacman_v0", {"num_ghosts": 1}),
}

# The source id whose expert each learning agent of a team id starts from (the paper's M_i). The three
# adversaries see the same one-adversary world; ghost 1 uses ghost 0's expert (its local view has the same
# meaning; the ghosts differ only in where they start).
EXPERT_SOURCE_IDS: dict[str, dict[str, str]] = {
    "GridWorldMap1-v0": {"robot_1": "GridWorldMap1Robot1-v0", "robot_2": "GridWorldMap1Robot2-v0"},
    "GridWorldMap2-v0": {"robot_1": "GridWorldMap2Robot1-v0", "robot_2": "GridWorldMap2Robot2-v0"},
    "PredatorPrey-v0": {f"adversary_{i}": "PredatorPreySingle-v0" for i in range(3)},
    "PacMan-v0": {f"ghost_{i}": "PacManSingleGhost-v0" for i in range(2)},
}

OPPONENT_IDS: dict[str, str] = {
    "PredatorPreyEscape-v0": "sb3_nsr.envs.predator_prey_v0:PreyEscapeEnv",
    "PacManPlayer-v0": "sb3_nsr.envs.pacman_v0:PacManPlayerEnv",
}

for _env_id, (_task, _kwargs) in TEAM_IDS.items():
    if _env_id not in gym.registry:
        gym.register(_env_id, entry_point=make_team_env, kwargs={"task": _task, **_kwargs})
for _env_id, (_task, _kwargs) in SOURCE_IDS.items():
    if _env_id not in gym.registry:
        gym.register(_env_id, entry_point=make_source_env, kwargs={"task": _task, **_kwargs})
for _env_id, _entry_point in OPPONENT_IDS.items():
    if _env_id not in gym.registry:
        gym.register(_env_id, entry_point=_entry_point)
