"""
Grid World: two robots cross one doorway in opposite directions (the paper's Section 4.1, Figure 4).

The world is a grid given as a text layout: two rooms joined by a one-cell doorway. Each robot starts in a
corner and must reach the opposite corner of the other room, so both must pass the doorway, in opposite
directions, and the only thing they can do wrong together is meet there.

**Layouts.** One character a cell, one line a row (leading and trailing blanks of each line are ignored, so an
indented triple-quoted string works):

=====  ==================================================================
``#``  wall
``.``  floor
``D``  doorway: floor, marks the passage between the rooms (shaded in renders, see :attr:`doorways`)
``1``  start of ``robot_1`` (floor)
``2``  start of ``robot_2`` (floor)
``a``  goal of ``robot_1`` (floor)
``b``  goal of ``robot_2`` (floor)
=====  ==================================================================

Everything outside the layout counts as wall, so a layout needs no outer border (the shipped maps have one).
Shipped maps (:data:`MAPS`), robot 1 goes top-left -> bottom-right, robot 2 top-right -> bottom-left:

* ``"map1"``: 7 x 11 cells with the border, two 5 x 4 rooms, doorway at (3, 5); shortest path 12 steps each;
* ``"map2"``: 9 x 15 cells with the border, two 7 x 6 rooms, doorway at (4, 7); shortest path 18 steps each;
* ``"corridor"``: 5 x 5 with the border, two one-cell-wide rooms of 3 cells, doorway at (2, 2); shortest path 4
  steps each, and the experts alone collide at the doorway at every step (a deadlock test, not a team id).

**Actions** (``Discrete(5)``, the same for both robots): 0 North (row - 1), 1 South (row + 1), 2 East
(column + 1), 3 West (column - 1), 4 Stop. A move into a wall (or off the layout) leaves the robot where it is.

**Rewards** (per robot, per step; there is no step penalty):

======================================================  ===========================================
event                                                   reward
======================================================  ===========================================
the robot enters its goal                               +10 (once)
collision: both robots would be in the doorway at once  -10 to each robot still under way; both
(both move in, or one moves in while the other stands   stay where they were (a finished robot's
there), or they would swap cells through the doorway    reward stays 0)
(one leaves it as the other enters)
bump: both would end in the same cell outside the       0; both stay where they were (two robots
doorway (also into a robot standing there), or they     never share a cell, nor pass through each
would swap two cells outside the doorway                other)
anything else, and every step after reaching the goal   0
======================================================  ===========================================

Collisions are the paper's (Section 4: "only one agent can pass the doorway at each step. If both the agents
reach the doorway at the same time, collision will occur"; Section 4.1: "the agents can walk freely in most
areas"): the robots interact at the doorway and nowhere else, except that they cannot pass through each other.
The first version of this task also charged a swap outside the doorway -10; the robots then interacted in any
cell, and the NSR distance could not show the paper's Figure 5a (BENCHMARKS.md, "Which NSR target").

A robot that reached its goal is finished: it stays on its goal for the rest of the episode, still occupies
that cell (the other robot bumps into it), its actions are ignored and its rewards are 0. It remains in
:attr:`agents` until the episode ends, because all agents end together; its ``infos[robot]["finished"]`` is
``True`` from the step it arrives (``wrappers.JointEnv`` then reports its own episode as over, so the transfer
methods' per-robot targets stop there, as its source task's episode does).

**Team reward** (:meth:`GridWorldEnv.team_reward`): the sum of the robots' rewards. The optimal team return is
20 (+10 each, no collision).

**Episode end.** Terminated (all agents) when every robot is on its goal; otherwise truncated (all agents,
terminations False) after ``max_cycles`` steps: 50 on ``map1``, 100 on ``map2`` (about 4 and 5.5 times the
shortest path), and on a custom layout 4 times the largest BFS distance from any floor cell to a robot's goal.

**Observations** (images, channel first, ``uint8``; a present feature is 255, so SB3's ``/ 255`` gives 1.0):

* team observation of a robot, ``Box(0, 255, (4, H, W))``: 0 walls, 1 own position, 2 own goal,
  3 the other robot's position (empty when the robot is alone);
* local view (``local_observation_space(agent)``, ``infos[agent]["local_obs"]``), ``Box(0, 255, (3, H, W))``:
  channels 0-2 of the team observation, which is exactly what the robot's one-robot source task shows;
* global state (``state()``, ``state_space``), ``Box(0, 255, (5, H, W))``: 0 walls, 1 robot 1, 2 robot 2,
  3 goal 1, 4 goal 2 (the channels of an absent robot are empty).

**Parameters** of :func:`parallel_env` (the task as a PettingZoo ``ParallelEnv``) and of :func:`env` (the same
task as an ``AECEnv``, the robots acting in turn): ``map_name`` (``"map1"`` or ``"map2"``), ``layout`` (your own
layout text, replaces ``map_name``), ``robots`` (which robots exist; one robot gives its source task),
``max_cycles`` (the step limit; ``max_steps`` is an alias), ``random_starts`` (each robot starts on a uniformly
drawn floor cell from which its goal is reachable, other than its goal and the other robot's start, drawn with
the env's seeded generator) and ``render_mode`` (``None``, ``"human"``: the ``"rgb_array"`` frame in a pygame
window, drawn on every reset and step, ``"rgb_array"``: ``(16 H, 16 W, 3)`` ``uint8``, ``"ansi"``: the board as
text).

``reset(options={"positions": {"robot_1": (row, col), ...}})`` puts the listed robots on the given floor cells
(not on their own goal, not two on one cell); robots not listed start as usual. ``options={"random_starts": True}``
draws the unlisted robots' starts as ``random_starts`` does, for this episode only (the NSR phase of the transfer
methods uses it to see every cell). Other option keys are ignored.

BFS distances to a goal, which ignore the other robot: :meth:`GridWorldEnv.distance`,
:meth:`GridWorldEnv.goal_distances`, and the module-level :func:`shortest_path_length` and :func:`bfs_distances`.
The maps, the layout format's parser and what a map alone tells live in :mod:`sb3_nsr.envs.gridworld_maps`,
and are imported here too.
"""

from __future__ import annotations

import functools
import operator
from typing import Any

import numpy as np
from gymnasium import logger, spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec
from pettingzoo.utils.wrappers import AssertOutOfBoundsWrapper

from sb3_nsr.envs.grid_layout import Cell, max_cycles_alias, move_table
from sb3_nsr.envs.grid_layout import EAST, MOVES, NORTH, SOUTH, STOP, WEST  # noqa: F401  (part of this API)
from sb3_nsr.envs.gridworld_maps import (  # noqa: F401  (part of this API)
    DEFAULT_MAX_CYCLES,
    GOAL_CHARS,
    LAYOUT_CHARS,
    MAPS,
    ROBOTS,
    START_CHARS,
    Layout,
    OptimalExpert,
    bfs_distances,
    parse_layout,
    shortest_path_length,
)
from sb3_nsr.envs.rendering import HumanWindow

ACTION_NAMES = ("North", "South", "East", "West", "Stop")

GOAL_REWARD = 10.0
COLLISION_REWARD = -10.0

CELL_PIXELS = 16
# Longest side of the "human" window, at most: the frame is scaled up by a whole factor, so cells stay sharp.
WINDOW_SIZE = 800
_COLOURS = {
    "floor": (235, 235, 235),
    "wall": (40, 40, 40),
    "doorway": (175, 175, 175),
    "robot_1": (220, 40, 40),
    "robot_2": (30, 160, 60),
    "goal_robot_1": (250, 165, 165),
    "goal_robot_2": (160, 225, 170),
}


class GridWorldEnv(ParallelEnv):
    """
    The two-robot doorway grid world as a PettingZoo ``ParallelEnv`` (rules in the module docstring).

    :param map_name: a shipped map, ``"map1"`` or ``"map2"``
    :param layout: your own layout text; when given it replaces ``map_name``
    :param robots: the robots that exist, a subset of ``("robot_1", "robot_2")`` (default both); with one robot
        the env is that robot's single-agent source task
    :param max_cycles: step limit (truncation); default 50 on ``map1``, 100 on ``map2``, and 4 times the
        largest BFS distance from a floor cell to a goal on a custom layout
    :param random_starts: draw each robot's start uniformly from the floor cells that reach its goal, other
        than its goal and the other robot's start (with the generator seeded by ``reset(seed=...)``)
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"ansi"``
    :param max_steps: alias of ``max_cycles``
    """

    metadata = {"name": "gridworld_v0", "render_modes": ["human", "rgb_array", "ansi"], "render_fps": 4}

    def __init__(
        self,
        map_name: str = "map1",
        layout: str | None = None,
        robots: tuple[str, ...] | None = None,
        max_cycles: int | None = None,
        random_starts: bool = False,
        render_mode: str | None = None,
        *,
        max_steps: int | None = None,
    ) -> None:
        robots = ROBOTS if robots is None else (robots,) if isinstance(robots, str) else tuple(robots)
        unknown = [robot for robot in robots if robot not in ROBOTS]
        if unknown or not robots or len(set(robots)) != len(robots):
            raise ValueError(f"robots must be distinct names among {ROBOTS}, got {robots}")
        named_map = layout is None
        if named_map:
            if map_name not in MAPS:
                raise ValueError(f"Unknown map_name {map_name!r}, expected one of {sorted(MAPS)} (or pass layout=)")
            layout = MAPS[map_name]
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")

        # Keep the canonical order, so that robot_1 always comes first.
        self.possible_agents = [robot for robot in ROBOTS if robot in robots]
        self.agents: list[str] = []
        self.map_name = map_name if named_map else None
        self.layout = parse_layout(layout, robots=tuple(self.possible_agents))
        self.render_mode = render_mode
        self.random_starts = bool(random_starts)

        height, width = self.layout.shape
        self._height, self._width = height, width
        self._goal_distances = {
            robot: bfs_distances(self.layout.walls, self.layout.goals[robot]) for robot in self.possible_agents
        }
        for dist in self._goal_distances.values():
            dist.setflags(write=False)
        max_cycles = max_cycles_alias(max_cycles, max_steps)
        if max_cycles is None:
            if self.map_name is not None:
                max_cycles = DEFAULT_MAX_CYCLES[self.map_name]
            else:
                max_cycles = 4 * max(int(dist.max()) for dist in self._goal_distances.values())
        if operator.index(max_cycles) < 1:
            raise ValueError(f"max_cycles must be a positive integer, got {max_cycles}")
        self.max_cycles = int(max_cycles)

        # Cells are flat indices row * W + col on the hot path (walls included, so that no lookup from a cell
        # to its index is needed); _next[cell][action] is the cell after the move, as python ints because
        # numpy scalars are slower in the step loop.
        self._cells = [divmod(cell, width) for cell in range(height * width)]
        flat_index = np.arange(height * width).reshape(height, width)
        self._next = move_table(~self.layout.walls, flat_index).tolist()
        self._goal_cell = {robot: self._flat(self.layout.goals[robot]) for robot in self.possible_agents}
        self._doorway_cells = frozenset(self._flat(cell) for cell in self.layout.doorways)
        self._start_cell = {robot: self._flat(self.layout.starts[robot]) for robot in self.possible_agents}
        # Cells random starts are drawn from: floor that reaches the goal, not the goal itself.
        self._start_candidates = {
            robot: np.flatnonzero((dist > 0).ravel()) for robot, dist in self._goal_distances.items()
        }
        self._other = {robot: [r for r in self.possible_agents if r != robot] for robot in self.possible_agents}

        # Observation templates hold what never changes (walls, own goal); a step copies them and sets a few pixels.
        wall_layer = self.layout.walls.astype(np.uint8) * 255
        self._obs_template = {}
        for robot in self.possible_agents:
            template = np.zeros((4, height, width), dtype=np.uint8)
            template[0] = wall_layer
            template[(2, *self.layout.goals[robot])] = 255
            self._obs_template[robot] = template
        self._state_template = np.zeros((5, height, width), dtype=np.uint8)
        self._state_template[0] = wall_layer
        for i, robot in enumerate(ROBOTS):
            if robot in self.possible_agents:
                self._state_template[(3 + i, *self.layout.goals[robot])] = 255
        self.state_space = spaces.Box(0, 255, (5, height, width), dtype=np.uint8)

        self._rng = np.random.default_rng()
        self._pos: dict[str, int] = {}
        self._finished: dict[str, bool] = {}
        self._num_steps = 0
        self._rgb_background: np.ndarray | None = None
        self._window = HumanWindow(self.metadata["name"], self.metadata["render_fps"], WINDOW_SIZE)

    @property
    def max_steps(self) -> int:
        """Alias of :attr:`max_cycles`, the step limit."""
        return self.max_cycles

    # ----------------------------------------------------------------------------------------- spaces

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return spaces.Box(0, 255, (4, self._height, self._width), dtype=np.uint8)

    @functools.lru_cache(maxsize=None)
    def local_observation_space(self, agent: str) -> spaces.Box:
        """The space of ``infos[agent]["local_obs"]``: walls, own position, own goal."""
        self._check_agent(agent)
        return spaces.Box(0, 255, (3, self._height, self._width), dtype=np.uint8)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Discrete:
        self._check_agent(agent)
        return spaces.Discrete(5)

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise KeyError(f"Unknown agent {agent!r}, this env has {self.possible_agents}")

    # ----------------------------------------------------------------------------------------- dynamics

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = options or {}
        positions = self._placed_positions(options.get("positions") or {})
        random_starts = bool(options.get("random_starts", self.random_starts))
        taken = set(positions.values())
        for robot in self.possible_agents:
            if robot in positions:
                continue
            if random_starts:
                candidates = self._start_candidates[robot]
                candidates = candidates[~np.isin(candidates, list(taken))] if taken else candidates
                cell = int(candidates[self._rng.integers(len(candidates))])
            else:
                cell = self._start_cell[robot]
                if cell in taken:
                    raise ValueError(
                        f"{robot} would start on its start cell {self._cells[cell]}, where another robot was placed"
                    )
            positions[robot] = cell
            taken.add(cell)
        self._pos = positions
        self._finished = dict.fromkeys(self.possible_agents, False)
        self._num_steps = 0
        self.agents = self.possible_agents[:]
        observations, infos = self._observe()
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def _placed_positions(self, placed: dict[str, Any]) -> dict[str, int]:
        positions: dict[str, int] = {}
        for robot, cell in placed.items():
            self._check_agent(robot)
            try:
                row, col = (operator.index(x) for x in cell)
            except (TypeError, ValueError):
                raise ValueError(f"Position of {robot} must be a (row, col) pair of integers, got {cell!r}") from None
            if not self.layout.is_floor((row, col)):
                raise ValueError(f"Position {(row, col)} of {robot} is not a floor cell of the {self.layout.shape}")
            flat = self._flat((row, col))
            if flat == self._goal_cell[robot]:
                raise ValueError(f"Position {(row, col)} of {robot} is its goal: the robot would start finished")
            if flat in positions.values():
                raise ValueError(f"Two robots placed on one cell {(row, col)}")
            positions[robot] = flat
        return positions

    def step(
        self, actions: dict[str, int]
    ) -> tuple[
        dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]
    ]:
        if not self.agents:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        pos, finished = self._pos, self._finished
        rewards = dict.fromkeys(self.agents, 0.0)
        targets = {}
        for robot in self.agents:
            if finished[robot]:
                targets[robot] = pos[robot]
                continue
            action = actions[robot]
            try:
                action = operator.index(action)
            except TypeError:
                raise ValueError(f"Action of {robot} must be an integer in [0, 5), got {action!r}") from None
            if not 0 <= action < 5:
                raise ValueError(f"Action of {robot} must be an integer in [0, 5), got {action}")
            targets[robot] = self._next[pos[robot]][action]

        if len(targets) == 2:
            (r1, t1), (r2, t2) = targets.items()
            swap = t1 == pos[r2] and t2 == pos[r1]
            if t1 == t2 or swap:
                # Two robots never share a cell nor pass through each other: both stay. Only at the doorway
                # does it cost something, so the robots interact where the paper says they do and nowhere else.
                targets = {r1: pos[r1], r2: pos[r2]}
                if t1 in self._doorway_cells or t2 in self._doorway_cells:
                    for robot in (r1, r2):
                        if not finished[robot]:
                            rewards[robot] = COLLISION_REWARD

        for robot, cell in targets.items():
            pos[robot] = cell
            if not finished[robot] and cell == self._goal_cell[robot]:
                finished[robot] = True
                rewards[robot] += GOAL_REWARD

        self._num_steps += 1
        done = all(finished.values())
        truncated = not done and self._num_steps >= self.max_cycles
        terminations = dict.fromkeys(self.agents, done)
        truncations = dict.fromkeys(self.agents, truncated)
        observations, infos = self._observe()
        if done or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _observe(self) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        observations, infos = {}, {}
        cells = self._cells
        for robot in self.agents:
            obs = self._obs_template[robot].copy()
            obs[(1, *cells[self._pos[robot]])] = 255
            for other in self._other[robot]:
                obs[(3, *cells[self._pos[other]])] = 255
            observations[robot] = obs
            infos[robot] = {"local_obs": obs[:3].copy(), "finished": self._finished[robot]}
        return observations, infos

    def state(self) -> np.ndarray:
        """Global state: walls, robot 1, robot 2, goal 1, goal 2 (``state_space``)."""
        state = self._state_template.copy()
        for i, robot in enumerate(ROBOTS):
            if robot in self._pos:
                state[(1 + i, *self._cells[self._pos[robot]])] = 255
        return state

    def team_reward(self, rewards: dict[str, float]) -> float:
        """The team's scalar reward: the sum of the robots' rewards (optimal team return 20)."""
        return float(sum(rewards.values()))

    # ----------------------------------------------------------------------------------------- queries

    @property
    def positions(self) -> dict[str, Cell]:
        """Current cell ``(row, col)`` of each robot (after ``reset``)."""
        return {robot: self._cells[cell] for robot, cell in self._pos.items()}

    @property
    def finished(self) -> dict[str, bool]:
        """Whether each robot is on its goal."""
        return dict(self._finished)

    @property
    def doorways(self) -> tuple[Cell, ...]:
        """The cells marked ``D`` in the layout."""
        return self.layout.doorways

    def goal_distances(self, agent: str) -> np.ndarray:
        """
        BFS distance of every cell to the agent's goal, ignoring the other robot (walls and unreachable -1).

        :return: read-only ``(H, W)`` int array
        """
        self._check_agent(agent)
        return self._goal_distances[agent]

    def distance(self, agent: str, cell: Cell) -> int:
        """BFS distance (moves) from ``cell`` to the agent's goal, ignoring the other robot; -1 if unreachable."""
        return int(self.goal_distances(agent)[tuple(cell)]) if self.layout.is_floor(tuple(cell)) else -1

    def _flat(self, cell: Cell) -> int:
        return cell[0] * self._width + cell[1]

    # ----------------------------------------------------------------------------------------- rendering

    def render(self) -> np.ndarray | str | None:
        if self.render_mode is None:
            logger.warn("You are calling render method without specifying any render mode.")
            return None
        if self.render_mode == "ansi":
            return self._render_ansi()
        if self.render_mode == "human":
            self._window.show(self._render_rgb())
            return None
        return self._render_rgb()

    def _render_ansi(self) -> str:
        board = [list(row) for row in self.layout.rows]
        for robot in ROBOTS:
            for char in (START_CHARS[robot], GOAL_CHARS[robot]):
                for row in board:
                    row[:] = ["." if x == char else x for x in row]
        for robot in self.possible_agents:
            row, col = self.layout.goals[robot]
            board[row][col] = GOAL_CHARS[robot]
        for robot, (row, col) in self.positions.items():
            board[row][col] = START_CHARS[robot]
        return "\n".join("".join(row) for row in board) + "\n"

    def _render_rgb(self) -> np.ndarray:
        if self._rgb_background is None:
            cells = np.empty((self._height, self._width, 3), dtype=np.uint8)
            cells[:] = _COLOURS["floor"]
            cells[self.layout.walls] = _COLOURS["wall"]
            for cell in self.layout.doorways:
                cells[cell] = _COLOURS["doorway"]
            for robot in self.possible_agents:
                cells[self.layout.goals[robot]] = _COLOURS[f"goal_{robot}"]
            self._rgb_background = np.repeat(np.repeat(cells, CELL_PIXELS, axis=0), CELL_PIXELS, axis=1)
        image = self._rgb_background.copy()
        margin = CELL_PIXELS // 5
        for robot, (row, col) in self.positions.items():
            top, left = row * CELL_PIXELS + margin, col * CELL_PIXELS + margin
            image[top : top + CELL_PIXELS - 2 * margin, left : left + CELL_PIXELS - 2 * margin] = _COLOURS[robot]
        return image

    def close(self) -> None:
        self._window.close()


def parallel_env(*args: Any, **kwargs: Any) -> GridWorldEnv:
    """Build the grid world; the arguments go to :class:`GridWorldEnv` (``parallel_env("map2")`` works too)."""
    return GridWorldEnv(*args, **kwargs)


def env(*args: Any, **kwargs: Any) -> AECEnv:
    """Build the grid world as a PettingZoo ``AECEnv``; the arguments go to :class:`GridWorldEnv`."""
    # parallel_to_aec already enforces the order of the AEC calls.
    return AssertOutOfBoundsWrapper(parallel_to_aec(parallel_env(*args, **kwargs)))
