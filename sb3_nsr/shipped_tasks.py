"""
The paper's team tasks (Section 4), declared with :func:`sb3_nsr.register_team_task` like any task of yours.

* ``GridWorldMap1-v0``, ``GridWorldMap2-v0``: two robots cross one doorway (:mod:`sb3_nsr.envs.gridworld_v0`);
  each robot's source task is its map with that robot alone (``GridWorldMap1Robot1-v0``, ...). A layout of your
  own gets the same three ids from :func:`register_layout`.
* ``PredatorPrey-v0``: three adversaries chase the shipped DQN prey (:mod:`sb3_nsr.envs.predator_prey_v0`);
  all share the source task ``PredatorPreySingle-v0``, one adversary and a randomly moving prey (a lone
  adversary never learns to catch the fleeing DQN prey, ``BENCHMARKS.md``). The prey's policy is trained on
  ``PredatorPreyEscape-v0``, among scripted chasers.
* ``PacMan-v0``: two ghosts chase the shipped DQN Pac-Man (:mod:`sb3_nsr.envs.pacman_v0`); both use the
  expert of ``PacManSingleGhost-v0`` (one ghost, random starts in training: the ghosts differ only in where
  they start). Pac-Man's policy is trained on ``PacManPlayer-v0``, among scripted ghosts.
"""

from __future__ import annotations

import functools

import numpy as np

from sb3_nsr.envs import gridworld_v0, pacman_player, pacman_v0, predator_prey_v0, prey_escape, scripted
from sb3_nsr.registration import TeamTask, ViewMeasure, register_team_task, team_tasks

#: Both robots home, no collision: +10 each.
GRID_SOLVED_RETURN = 20.0


def register_layout(name: str, layout: str, max_cycles: int | None = None) -> TeamTask:
    """
    Declare a grid world of your own: the team id ``<name>-v0`` and the source ids ``<name>Robot1-v0`` and
    ``<name>Robot2-v0``, whose experts are trained with ``python -m zoo.train_experts --team <name>-v0``.

    :param name: the ids' prefix, for example ``"Corridor"``
    :param layout: the map as text (:mod:`sb3_nsr.envs.gridworld_v0`: ``#`` wall, ``.`` floor, ``D`` doorway,
        ``1`` / ``2`` starts, ``a`` / ``b`` goals)
    :param max_cycles: the step limit; by default 4 times the longest way from a floor cell to a goal
    :raises ValueError: a layout the grid world refuses (the message says why)
    """
    gridworld_v0.parse_layout(layout)  # refuse a bad layout here, not at the first gym.make
    return _register_grid(name, {"layout": layout, **({} if max_cycles is None else {"max_cycles": max_cycles})})


def _register_grid(name: str, map_kwargs: dict) -> TeamTask:
    sources = {robot: f"{name}Robot{robot[-1]}-v0" for robot in gridworld_v0.ROBOTS}
    return register_team_task(
        f"{name}-v0",
        functools.partial(gridworld_v0.parallel_env, **map_kwargs),
        sources=sources,
        source_envs={
            source_id: functools.partial(gridworld_v0.parallel_env, robots=(robot,), **map_kwargs)
            for robot, source_id in sources.items()
        },
        solved_return=GRID_SOLVED_RETURN,
        scripted_policies=dict.fromkeys(sources.values(), scripted.shortest_path_to_goal),
        # From the fixed starts the experts deadlock at the doorway and never see the far room (BENCHMARKS.md).
        nsr_reset_options={"random_starts": True},
    )


_register_grid("GridWorldMap1", {"map_name": "map1"})
_register_grid("GridWorldMap2", {"map_name": "map2"})
register_team_task(
    "PredatorPrey-v0",
    predator_prey_v0.parallel_env,
    sources={f"adversary_{i}": "PredatorPreySingle-v0" for i in range(3)},
    source_envs={
        "PredatorPreySingle-v0": functools.partial(predator_prey_v0.parallel_env, num_adversaries=1, prey_policy="random")
    },
    opponents={predator_prey_v0.PREY_ENV_ID: prey_escape.PreyEscapeEnv},
    scripted_policies={"PredatorPreySingle-v0": scripted.chase_the_prey, predator_prey_v0.PREY_ENV_ID: scripted.flee_the_adversaries},
    view_measure=ViewMeasure("distance to the prey", predator_prey_v0.prey_distance, (0.0, 0.25, 0.5, 1.0, 1.5, np.inf)),
)
register_team_task(
    "PacMan-v0",
    pacman_v0.parallel_env,
    sources={f"ghost_{i}": "PacManSingleGhost-v0" for i in range(2)},
    source_envs={"PacManSingleGhost-v0": functools.partial(pacman_v0.parallel_env, num_ghosts=1)},
    opponents={pacman_v0.PACMAN_ENV_ID: pacman_player.PacManPlayerEnv},
    scripted_policies={"PacManSingleGhost-v0": scripted.chase_pacman, pacman_v0.PACMAN_ENV_ID: scripted.eat_pellets},
    policy_metrics={pacman_v0.PACMAN_ENV_ID: {"pellets": pacman_player.pellets_eaten}},
    # Both ghosts read one expert, trained from random starts; each of them starts from its own 'G'.
    source_kwargs={f"ghost_{i}": {"ghost_starts": (i,)} for i in range(2)},
)
#: The team ids declared here (a user's declarations come after them in :func:`sb3_nsr.team_tasks`).
SHIPPED_TEAM_IDS = tuple(team_tasks())
