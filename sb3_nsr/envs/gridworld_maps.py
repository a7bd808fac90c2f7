"""
The grid world's maps (:mod:`sb3_nsr.envs.gridworld_v0`): the text format of a layout, parsed and validated
(:func:`parse_layout`), the shipped maps, and what a map alone tells: BFS distances, shortest paths, and a robot's
exact optimal values in its one-robot source task (:class:`OptimalExpert`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from sb3_nsr.envs.grid_layout import MOVES, Cell, cells_of, distance_map, read_grid

if TYPE_CHECKING:
    from sb3_nsr.envs.gridworld_v0 import GridWorldEnv

ROBOTS = ("robot_1", "robot_2")
START_CHARS = {"robot_1": "1", "robot_2": "2"}
GOAL_CHARS = {"robot_1": "a", "robot_2": "b"}
LAYOUT_CHARS = "#.D12ab"

MAPS: dict[str, str] = {
    # The deadlock test map: two one-cell-wide rooms, both robots next to the doorway after one step; alone, each
    # robot's expert walks in at once, so together they collide at every step (tests/test_deadlock.py).
    "corridor": """
        #####
        #1#2#
        #.D.#
        #b#a#
        #####
    """,
    "map1": """
        ###########
        #1...#...2#
        #....#....#
        #....D....#
        #....#....#
        #b...#...a#
        ###########
    """,
    "map2": """
        ###############
        #1.....#.....2#
        #......#......#
        #......#......#
        #......D......#
        #......#......#
        #......#......#
        #b.....#.....a#
        ###############
    """,
}
DEFAULT_MAX_CYCLES: dict[str, int] = {"map1": 50, "map2": 100, "corridor": 16}


@dataclass(frozen=True, eq=False)
class Layout:
    """
    A parsed, validated layout.

    :param rows: the layout's rows, one string each
    :param walls: ``(H, W)`` bool array, True on walls
    :param starts: start cell ``(row, col)`` of each robot found in the layout
    :param goals: goal cell ``(row, col)`` of each robot found in the layout
    :param doorways: the cells marked ``D``
    """

    rows: tuple[str, ...]
    walls: np.ndarray = field(repr=False)
    starts: dict[str, Cell]
    goals: dict[str, Cell]
    doorways: tuple[Cell, ...]

    @property
    def shape(self) -> tuple[int, int]:
        return self.walls.shape

    def is_floor(self, cell: Cell) -> bool:
        row, col = cell
        height, width = self.shape
        return 0 <= row < height and 0 <= col < width and not self.walls[row, col]


def parse_layout(text: str, robots: tuple[str, ...] = ROBOTS) -> Layout:
    """
    Parse and validate a text layout (see the module docstring for the characters).

    :param text: the layout, one line a row
    :param robots: the robots that must have a start and a goal, and a path between them
    :return: the parsed layout
    :raises ValueError: on ragged rows, an unknown character, a missing or duplicated start or goal, or a robot
        whose goal cannot be reached from its start
    """
    grid = read_grid(text, LAYOUT_CHARS, name="grid world layout", strip_rows=True)
    walls = grid == "#"

    def find(char: str, what: str, robot: str) -> Cell | None:
        cells = cells_of(grid, char)
        if len(cells) > 1:
            raise ValueError(f"Invalid grid world layout: duplicated {what} {char!r} of {robot} at cells {cells}")
        if not cells:
            if robot in robots:
                raise ValueError(f"Invalid grid world layout: missing {what} {char!r} of {robot}")
            return None
        return cells[0]

    starts, goals = {}, {}
    for robot in ROBOTS:
        start, goal = find(START_CHARS[robot], "start", robot), find(GOAL_CHARS[robot], "goal", robot)
        if start is not None:
            starts[robot] = start
        if goal is not None:
            goals[robot] = goal
    for robot in robots:
        if bfs_distances(walls, goals[robot])[starts[robot]] < 0:
            raise ValueError(
                f"Invalid grid world layout: no path from the start {starts[robot]} of {robot} "
                f"to its goal {goals[robot]}"
            )
    rows = tuple("".join(row) for row in grid)
    return Layout(rows=rows, walls=walls, starts=starts, goals=goals, doorways=tuple(cells_of(grid, "D")))


def bfs_distances(walls: np.ndarray | Layout | str | GridWorldEnv, target: Cell) -> np.ndarray:
    """
    BFS distances (in moves) from every cell to ``target``, walls and unreachable cells -1. The robots are not
    obstacles.

    :param walls: an ``(H, W)`` bool wall array, a :class:`Layout`, a layout text or map name, or an env
    :param target: the cell ``(row, col)`` to reach
    :return: ``(H, W)`` int array
    """
    walls = _as_layout(walls).walls if not isinstance(walls, np.ndarray) else walls
    return distance_map(~walls, target)


def shortest_path_length(layout_or_env: str | Layout | GridWorldEnv, start: Cell, goal: Cell) -> int:
    """
    Length (in moves) of a shortest path between two floor cells, ignoring the robots.

    :param layout_or_env: a map name (``"map1"``), a layout text, a :class:`Layout` or a :class:`GridWorldEnv`
    :param start: first cell ``(row, col)``
    :param goal: second cell ``(row, col)``
    :return: the number of moves
    :raises ValueError: if a cell is not floor or there is no path
    """
    layout = _as_layout(layout_or_env)
    for cell in (start, goal):
        if not layout.is_floor(tuple(cell)):
            raise ValueError(f"Cell {cell} is not a floor cell of the layout")
    length = int(bfs_distances(layout.walls, tuple(goal))[tuple(start)])
    if length < 0:
        raise ValueError(f"There is no path from {start} to {goal}")
    return length


class OptimalExpert:
    """
    A robot's exact optimal q-values in its one-robot source task, an expert that needs no training (for tests
    and probes; the router takes any such callable). Entering the goal pays 10 and nothing else pays, so
    ``q(s, a) = 10 gamma^d(s')``, ``d`` the BFS distance to the goal of the cell the move leads to (a move into a
    wall leaves the robot where it is).

    :param layout_or_env: a map name, a layout text, a :class:`Layout` or an env
    :param robot: whose goal
    :param gamma: the discount of the values
    """

    def __init__(self, layout_or_env: str | Layout | GridWorldEnv, robot: str, gamma: float) -> None:
        layout = _as_layout(layout_or_env)
        self.distances = bfs_distances(layout.walls, layout.goals[robot])
        self.gamma = gamma

    def __call__(self, views: np.ndarray) -> np.ndarray:
        """A batch of local views ``(n, 3, H, W)`` -> q-values ``(n, 5)``."""
        q_values = np.zeros((len(views), len(MOVES)))
        for n, view in enumerate(views):
            row, col = np.argwhere(view[1] > 0)[0]  # channel 1: the robot's own cell
            for action, (d_row, d_col) in enumerate(MOVES):
                cell = (row + d_row, col + d_col)
                distance = self.distances[cell] if self.distances[cell] >= 0 else self.distances[row, col]
                q_values[n, action] = 10.0 * self.gamma**distance
        return q_values


def _as_layout(layout_or_env: str | Layout | GridWorldEnv) -> Layout:
    if isinstance(layout_or_env, Layout):
        return layout_or_env
    if isinstance(getattr(layout_or_env, "layout", None), Layout):  # a GridWorldEnv
        return layout_or_env.layout
    if isinstance(layout_or_env, str):
        return parse_layout(MAPS.get(layout_or_env, layout_or_env), robots=())
    raise TypeError(f"Expected a map name, layout text, Layout or GridWorldEnv, got {type(layout_or_env)}")
