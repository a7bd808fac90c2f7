"""
Pac-Man's own task (id ``PacManPlayer-v0``): the roles of :mod:`sb3_nsr.envs.pacman_v0` turned round. Pac-Man
learns (``+1`` a pellet, ``-10`` when caught) among scripted chasing ghosts (:func:`scripted_ghost_action`),
under the team task's rules, slowness included. The DQN trained here is the default ``pacman_policy`` of the
ghosts' tasks.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from sb3_nsr.envs.grid_layout import STOP
from sb3_nsr.envs.pacman_v0 import PacManEnv

CAUGHT_REWARD = -10.0
PELLET_REWARD = 1.0


def scripted_ghost_action(
    maze: Any, ghost: int, pacman: int, epsilon: float, uniform: Callable[[], float]
) -> int:
    """
    The scripted ghost of :class:`PacManPlayerEnv`: with probability ``epsilon`` a uniformly random action
    (``Stop`` included), otherwise a move along a shortest maze path towards Pac-Man (BFS distances), ties
    between equally short moves broken at random.

    :param maze: the maze of an env (``env.maze``)
    :param ghost: the ghost's cell, as a floor index (``env.maze.index[row, col]``)
    :param pacman: Pac-Man's cell, as a floor index
    :param epsilon: probability of a random action
    :param uniform: source of uniforms in ``[0, 1)``, for example ``np.random.default_rng(0).random``
    :return: an action in ``[0, 5)``
    """
    if uniform() < epsilon:
        return min(int(uniform() * 5), 4)
    dist = maze.dist_list
    scores = [dist[o][pacman] for o in maze.next_list[ghost][:4]]
    best = min(scores)
    candidates = [a for a in range(4) if scores[a] == best]
    if len(candidates) == 1:
        return candidates[0]
    return candidates[min(int(uniform() * len(candidates)), len(candidates) - 1)]


def pellets_eaten(rewards: Sequence[float]) -> float:
    """The pellets Pac-Man ate in an episode of this task, from its rewards (one ``PELLET_REWARD`` each)."""
    return sum(r for r in rewards if r > 0) / PELLET_REWARD


class PacManPlayerEnv(gymnasium.Env):
    """
    Pac-Man's own task: Pac-Man is the single learner and eats pellets while ``num_ghosts`` scripted ghosts
    chase it. The DQN trained here (id ``PacManPlayer-v0``) is meant to drive Pac-Man in the ghosts' tasks
    (the paper's Section 4.3 uses "a pre-trained pacman controller by Deep Q-Network").

    The world is a :class:`PacManEnv` inside, so the rules are exactly those of the team task (maze, moves,
    capture, pellets coming back when the maze is cleared, ``max_cycles`` truncation). In particular Pac-Man's
    slowness stays: on each step it moves only with probability ``pacman_speed`` (default 0.9, as in the team
    task), whatever action it chose, so that the DQN Pac-Man is trained under the same dynamics it will face
    among the learning ghosts.

    What Pac-Man is trained against: every ghost follows :func:`scripted_ghost_action`, i.e. with probability
    ``ghost_epsilon`` a uniformly random action, otherwise a move along a shortest maze path towards Pac-Man
    (ties at random). Measured on ``"maze1"`` with two ghosts (100 seeded episodes, at most 100 steps each):
    ghosts that always chase (``ghost_epsilon = 0``) catch even the scripted Pac-Man of the team task in every
    episode (mean length 19 steps), so little could be learned but dying late; at the default
    ``ghost_epsilon = 0.5`` a uniformly random Pac-Man is caught in every episode (mean 4.9 pellets, mean
    length 23 steps), the scripted Pac-Man in 83% (mean 35 pellets, mean length 54), and an SB3 ``DQN``
    trained for 200,000 steps survives 21% of the episodes with 42 pellets on average.

    Rewards, every step:

    ==========================  ==========================================
    situation after a step      reward
    ==========================  ==========================================
    each pellet eaten           ``+1``
    caught by a ghost           ``-10`` (added; the episode terminates)
    otherwise                   ``0``
    ==========================  ==========================================

    An episode without capture is truncated (not terminated) after ``max_cycles`` steps. At the end of an episode
    ``info["is_success"]`` says whether Pac-Man was not caught (SB3's success key).

    Spaces: observation :meth:`PacManEnv.pacman_observation` (``Box(0, 255, (4, H, W), uint8)``: walls,
    pellets, Pac-Man, all ghosts), action ``Discrete(5)`` (``0 North, 1 South, 2 East, 3 West, 4 Stop``).
    ``info["pellets_eaten"]`` counts the pellets eaten so far in the episode. ``reset(options=...)`` takes the
    options of :meth:`PacManEnv.reset` (``"pacman"``, ``"ghosts"``, ``"pellets"``) to build situations.

    :param maze: name of a built-in maze (``"maze1"``, ``"maze2"``), used when ``layout`` is ``None``
    :param layout: a maze as text (see the module docstring); overrides ``maze``
    :param num_ghosts: number of scripted ghosts
    :param ghost_epsilon: probability that a ghost takes a uniformly random action on a step
    :param max_cycles: step limit (default 100); reaching it truncates the episode
    :param pacman_speed: probability that Pac-Man moves on a step (otherwise it stays)
    :param ghost_starts: start of each ghost among the layout's ``G`` cells (see :class:`PacManEnv`)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"ansi"``
    :param max_steps: alias of ``max_cycles``
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 8}

    def __init__(
        self,
        maze: str = "maze1",
        layout: str | None = None,
        num_ghosts: int = 2,
        ghost_epsilon: float = 0.5,
        max_cycles: int | None = None,
        pacman_speed: float = 0.9,
        ghost_starts: Sequence[int] | None = None,
        render_mode: str | None = None,
        *,
        max_steps: int | None = None,
    ) -> None:
        if not 0.0 <= ghost_epsilon <= 1.0:
            raise ValueError(f"ghost_epsilon must be in [0, 1], got {ghost_epsilon}")
        self._action = STOP
        self.world = PacManEnv(
            maze=maze,
            layout=layout,
            num_ghosts=num_ghosts,
            max_cycles=max_cycles,
            pacman_policy=self._pacman_action,
            pacman_speed=pacman_speed,
            ghost_starts=ghost_starts,
            render_mode=render_mode,
            max_steps=max_steps,
        )
        self.ghost_epsilon = float(ghost_epsilon)
        self.render_mode = render_mode
        self.observation_space = self.world.pacman_observation_space
        self.action_space = spaces.Discrete(5)

    def _pacman_action(self, observation: np.ndarray, rng: np.random.Generator) -> int:
        return self._action

    def ghost_actions(self) -> dict[str, int]:
        """The scripted ghosts' actions in the current situation (draws from the env's seeded generator)."""
        world = self.world
        maze, pac, eps, uniform = world.maze, world._pac, self.ghost_epsilon, world._uniform
        return {
            agent: scripted_ghost_action(maze, g, pac, eps, uniform)
            for agent, g in zip(world.possible_agents, world._ghosts)
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.world.reset(seed=seed, options=options)
        return self.world.pacman_observation(), {"pellets_eaten": 0}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        world = self.world
        if not world.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        if not 0 <= action < 5 or action != int(action):
            raise ValueError(f"Pac-Man's action must be an int in [0, 5), got {action!r}")
        self._action = int(action)
        eaten = world.pellets_eaten
        _, _, terminations, truncations, _ = world.step(self.ghost_actions())
        agent = world.possible_agents[0]
        captured, truncated = bool(terminations[agent]), bool(truncations[agent])
        eaten = world.pellets_eaten - eaten
        reward = PELLET_REWARD * eaten + (CAUGHT_REWARD if captured else 0.0)
        info: dict[str, Any] = {"pellets_eaten": world.pellets_eaten}
        if captured or truncated:
            info["is_success"] = not captured  # Pac-Man wins by lasting to the step limit (SB3's success key)
        return world.pacman_observation(), float(reward), captured, truncated, info

    def render(self) -> np.ndarray | str | None:
        return self.world.render()

    def close(self) -> None:
        self.world.close()
