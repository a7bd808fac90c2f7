"""
The mazes of Pac-Man (:mod:`sb3_nsr.envs.pacman_v0`): their text format, the built-in ones, and everything about a
maze that never changes, precomputed once (:class:`Maze`: floor cells, moves, all-pairs distances), with its
pictures.

Maze layouts
------------
Text, one line per row, all rows of the same width: ``#`` wall, ``.`` floor with a pellet, ``" "`` floor without
a pellet, ``P`` Pac-Man's start (no pellet), ``G`` a ghost start (no pellet). Ghost ``i`` starts on the ``i``-th
``G`` in reading order (wrapping around when there are fewer ``G`` than ghosts; see ``ghost_starts``). The
floor must be connected. Common indentation is removed (``textwrap.dedent``), so layouts may be written
indented in code. Bad layouts (ragged rows, unknown characters, no or several ``P``, no ``G``, disconnected
floor) raise ``ValueError``.
Built-in mazes: ``"maze1"`` (13 x 19, 124 floor cells, no dead ends, 17 independent loops; Pac-Man starts
bottom centre, ghost 0 at the left and ghost 1 at the right end of the middle corridor, so two ghosts come
from both sides) and ``"maze2"`` (11 x 15, 79 floor cells, 10 loops, same arrangement).
"""

from __future__ import annotations

import functools

import numpy as np

from sb3_nsr.envs.grid_layout import cells_of, distance_matrix, floor_index, move_table, read_grid

#: The colours of :meth:`Maze.image`.
COLOURS = {
    "floor": (0, 0, 0),
    "wall": (33, 33, 222),
    "pellet": (255, 184, 151),
    "pacman": (255, 255, 0),
    "ghosts": ((255, 0, 0), (255, 184, 255), (0, 255, 255), (255, 184, 82)),
}

# Our own layouts (not taken from any other Pac-Man project).
MAZES: dict[str, str] = {
    "maze1": (
        "###################\n"
        "#.....#.....#.....#\n"
        "#.###.#.###.#.###.#\n"
        "#.................#\n"
        "#.#.###.#.#.###.#.#\n"
        "#.#.....#.#.....#.#\n"
        "#.#.#.###.###.#.#.#\n"
        "#G..#.........#..G#\n"
        "###.#.##.#.##.#.###\n"
        "#.....#..P..#.....#\n"
        "#.###.#.###.#.###.#\n"
        "#.................#\n"
        "###################"
    ),
    "maze2": (
        "###############\n"
        "#......#......#\n"
        "#.##.#.#.#.##.#\n"
        "#....#...#....#\n"
        "##.#.##.##.#.##\n"
        "#G.#.......#.G#\n"
        "#.##.#.#.#.##.#\n"
        "#....#.P.#....#\n"
        "#.##.#####.##.#\n"
        "#.............#\n"
        "###############"
    ),
}

LAYOUT_CHARS = "#. PG"


class Maze:
    """Everything about a layout that never changes, precomputed once (shared by all envs on that layout)."""

    def __init__(self, text: str) -> None:
        grid = read_grid(text, LAYOUT_CHARS, name="Pac-Man layout")
        self.text = "\n".join("".join(row) for row in grid)
        self.height, self.width = grid.shape
        pac_starts = cells_of(grid, "P")
        if len(pac_starts) != 1:
            raise ValueError(f"Invalid Pac-Man layout: it needs exactly one Pac-Man start 'P', found {len(pac_starts)}")
        ghost_starts = cells_of(grid, "G")
        if not ghost_starts:
            raise ValueError("Invalid Pac-Man layout: it needs at least one ghost start 'G'")

        is_floor = grid != "#"
        self.index = index = floor_index(is_floor)
        self.rows, self.cols = np.nonzero(is_floor)  # reading order, the order of the floor index
        self.cells = list(zip(self.rows.tolist(), self.cols.tolist()))
        self.next_cell = next_cell = move_table(is_floor, index)
        self.next_list = next_cell.tolist()  # python ints: faster than numpy scalars in the step loop

        # All-pairs maze distances by one BFS per floor cell (a few ms for our mazes).
        dist = distance_matrix(next_cell)
        if (dist < 0).any():
            raise ValueError(
                "Invalid Pac-Man layout: its floor must be connected (some floor cells cannot reach others)"
            )
        self.dist = dist
        self.dist_list = dist.tolist()
        # Distances from the four neighbours of every cell (cell, move, target): the scripted Pac-Man's
        # nearest-pellet search becomes one masked min per step.
        self.neighbour_dist = dist[next_cell[:, :4]]

        self.pacman_start = int(index[pac_starts[0]])
        self.ghost_start_cells = [int(index[p]) for p in ghost_starts]
        self.pellets = grid[is_floor] == "."
        self.walls = (~is_floor).astype(np.uint8) * 255

    def ansi(self, pellets: np.ndarray, ghosts: list[int], pacman: int) -> str:
        """The maze as text with the pellets left, the ghosts (digits, the lowest index on top) and Pac-Man (``P``;
        ``X`` under a ghost); positions are floor indices."""
        grid = [list(line) for line in self.text.split("\n")]
        for r, line in enumerate(grid):
            for c, ch in enumerate(line):
                if ch != "#":
                    line[c] = "." if pellets[self.index[r, c]] else " "
        for i in range(len(ghosts) - 1, -1, -1):
            grid[self.rows[ghosts[i]]][self.cols[ghosts[i]]] = str(i % 10)
        grid[self.rows[pacman]][self.cols[pacman]] = "X" if pacman in ghosts else "P"
        return "\n".join("".join(line) for line in grid) + "\n"

    def image(self, pellets: np.ndarray, ghosts: list[int], pacman: int, cell_pixels: int) -> np.ndarray:
        """An (H * cell_pixels, W * cell_pixels, 3) uint8 picture of the same."""
        cs = cell_pixels
        img = np.zeros((self.height, self.width, 3), dtype=np.uint8)
        img[self.walls > 0] = COLOURS["wall"]
        big = np.repeat(np.repeat(img, cs, axis=0), cs, axis=1)
        lo, hi = cs // 2 - 1, cs // 2 + 1
        for i in np.flatnonzero(pellets):
            r, c = self.rows[i] * cs, self.cols[i] * cs
            big[r + lo : r + hi, c + lo : c + hi] = COLOURS["pellet"]
        ghost_colours = COLOURS["ghosts"]
        for i in range(len(ghosts) - 1, -1, -1):
            r, c = self.rows[ghosts[i]] * cs, self.cols[ghosts[i]] * cs
            big[r + 1 : r + cs - 1, c + 1 : c + cs - 1] = ghost_colours[i % len(ghost_colours)]
        r, c = self.rows[pacman] * cs, self.cols[pacman] * cs
        big[r + 2 : r + cs - 2, c + 2 : c + cs - 2] = COLOURS["pacman"]
        return big


@functools.lru_cache(maxsize=16)
def maze_of(text: str) -> Maze:
    """The maze of a layout text, built once per text."""
    return Maze(text)
