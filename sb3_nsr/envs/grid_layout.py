"""
Text grid layouts for the grid tasks: reading them, the moves on them and BFS distances over their floor.

A layout is text, one character a cell and one line a row; ``#`` is a wall and every other character is floor.
Everything outside the grid counts as wall, so a layout needs no outer border. Cells are indexed by a
``(H, W)`` int array (see :func:`floor_index`), so that the tasks' step loops work on plain ints.
"""

from __future__ import annotations

import textwrap
from collections import deque

import numpy as np

Cell = tuple[int, int]

WALL = "#"
NORTH, SOUTH, EAST, WEST, STOP = range(5)
# (d_row, d_col) of each action, in action order.
MOVES = ((-1, 0), (1, 0), (0, 1), (0, -1), (0, 0))


def read_grid(text: str, allowed: str, name: str = "layout", strip_rows: bool = False) -> np.ndarray:
    """
    Read and validate a text grid. Blank lines before and after it are dropped and its indentation removed,
    so that layouts may be written indented in triple-quoted strings.

    :param text: the grid, one line a row
    :param allowed: the characters a cell may hold
    :param name: what the grid is, for the error messages (for example ``"grid world layout"``)
    :param strip_rows: strip the blanks at both ends of every row; otherwise only the common indentation is
        removed (``textwrap.dedent``), for grids in which a blank is a cell
    :return: ``(H, W)`` array of one-character strings
    :raises ValueError: if the grid is empty, its rows are ragged or a cell holds a character not in ``allowed``
    """
    if strip_rows:
        lines = [line.strip() for line in text.splitlines()]
    else:
        lines = textwrap.dedent(text).splitlines()
    while lines and not lines[0].strip():
        lines.pop(0)
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise ValueError(f"Invalid {name}: it is empty")
    width = len(lines[0])
    for r, line in enumerate(lines):
        if len(line) != width:
            raise ValueError(
                f"Invalid {name}: ragged rows, row {r} has {len(line)} cells but row 0 has {width} "
                f"(all rows must have the same width)"
            )
        for c, char in enumerate(line):
            if char not in allowed:
                raise ValueError(
                    f"Invalid {name}: unknown character {char!r} at row {r}, column {c} "
                    f"(allowed: {', '.join(map(repr, allowed))})"
                )
    return np.array([list(line) for line in lines])


def cells_of(grid: np.ndarray, char: str) -> list[Cell]:
    """
    The cells of a grid that hold a character, in reading order.

    :param grid: ``(H, W)`` array of characters (:func:`read_grid`)
    :param char: the character to look for
    :return: the cells ``(row, col)``
    """
    return [(int(r), int(c)) for r, c in zip(*np.nonzero(grid == char))]


def floor_index(floor: np.ndarray) -> np.ndarray:
    """
    Number the floor cells ``0, 1, ...`` in reading order.

    :param floor: ``(H, W)`` bool array, True on floor
    :return: ``(H, W)`` int array, the index of each floor cell and -1 on walls
    """
    index = np.full(floor.shape, -1, dtype=np.int64)
    index[floor] = np.arange(np.count_nonzero(floor))
    return index


def move_table(floor: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
    """
    The cell each action leads to, from each indexed cell: a move into a wall or off the grid stays.

    :param floor: ``(H, W)`` bool array, True on floor
    :param index: ``(H, W)`` int array numbering the cells of the table ``0 .. n - 1`` (-1: not in the table);
        every floor cell must have a number. Default :func:`floor_index` (floor cells only)
    :return: ``(n, 5)`` int array, ``table[i, action]`` the index of the cell reached from cell ``i``
    """
    index = floor_index(floor) if index is None else index
    height, width = floor.shape
    rows, cols = np.nonzero(index >= 0)
    own = index[rows, cols]
    table = np.empty((len(own), len(MOVES)), dtype=np.int64)
    for action, (d_row, d_col) in enumerate(MOVES):
        r, c = rows + d_row, cols + d_col
        inside = (r >= 0) & (r < height) & (c >= 0) & (c < width)
        # Point the moves off the grid back at their own cell, so that the lookups below stay in bounds.
        r, c = np.where(inside, r, rows), np.where(inside, c, cols)
        table[own, action] = np.where(inside & floor[r, c], index[r, c], own)
    return table


def _bfs(neighbours: list[list[int]], source: int) -> list[int]:
    # Python lists, not numpy: element access on arrays costs more than the whole search on our grids.
    dist = [-1] * len(neighbours)
    dist[source] = 0
    queue = deque([source])
    while queue:
        u = queue.popleft()
        du = dist[u] + 1
        for v in neighbours[u]:
            if dist[v] < 0:
                dist[v] = du
                queue.append(v)
    return dist


def distance_map(floor: np.ndarray, target: Cell) -> np.ndarray:
    """
    BFS distances (in moves) from every cell to ``target``.

    :param floor: ``(H, W)`` bool array, True on floor
    :param target: the cell ``(row, col)`` to reach
    :return: ``(H, W)`` int array, -1 on walls and on cells that cannot reach ``target`` (everywhere if
        ``target`` is not a floor cell)
    """
    dist = np.full(floor.shape, -1, dtype=np.int64)
    row, col = target
    height, width = floor.shape
    if not (0 <= row < height and 0 <= col < width) or not floor[row, col]:
        return dist
    index = floor_index(floor)
    # Moves on a grid are reversible, so the distances from the target are the distances to it.
    dist[floor] = _bfs(move_table(floor, index)[:, :STOP].tolist(), int(index[row, col]))
    return dist


def distance_matrix(table: np.ndarray, dtype: type = np.int16) -> np.ndarray:
    """
    All-pairs BFS distances (in moves), by one search from every cell.

    :param table: a move table (:func:`move_table`)
    :param dtype: the integer type of the result (int16 keeps the ``n x n`` matrix small)
    :return: ``(n, n)`` array, ``matrix[i, j]`` the distance between cells ``i`` and ``j``, -1 if none
    """
    neighbours = table[:, :STOP].tolist()
    n = len(neighbours)
    # The reshape keeps the matrix square when there is no cell at all.
    return np.array([_bfs(neighbours, source) for source in range(n)], dtype=dtype).reshape(n, n)


def max_cycles_alias(max_cycles: int | None, max_steps: int | None) -> int | None:
    """
    The step limit given as ``max_cycles`` (PettingZoo's name) or as ``max_steps`` (the grid tasks' first name).

    :raises ValueError: both given, with different values
    """
    if max_steps is None:
        return max_cycles
    if max_cycles is not None and max_cycles != max_steps:
        raise ValueError(f"max_steps is an alias of max_cycles; got max_cycles={max_cycles}, max_steps={max_steps}")
    return max_steps
