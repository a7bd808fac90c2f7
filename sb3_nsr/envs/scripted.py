"""
Hand-written policies of the shipped tasks' one-agent views: the baselines ``zoo.expert_quality`` shows beside
the trained policies (declared with :func:`sb3_nsr.register_team_task`'s ``scripted_policies``). Each reads the
observation the trained policy reads and returns its action.
"""

from __future__ import annotations

import numpy as np

from sb3_nsr.envs.grid_layout import MOVES, STOP, Cell, distance_map
from sb3_nsr.envs.predator_prey_v0 import scripted_prey_action
from sb3_nsr.envs.prey_escape import scripted_chaser_action


def shortest_path_to_goal(view: np.ndarray) -> int:
    """A grid world robot's view (walls, self, goal): a move that decreases the BFS distance to its goal."""
    return _descend(view[0] > 0, _where(view[1]), _where(view[2]))


def chase_the_prey(view: np.ndarray) -> int:
    """An adversary's view [self_vel, self_pos, obstacle_rel (4), prey_rel, prey_vel]: towards the prey."""
    return scripted_chaser_action(np.zeros(2), view[8:10])


def flee_the_adversaries(view: np.ndarray) -> int:
    """The prey's view [self_vel, self_pos, obstacle_rel (4), the 3 nearest adversaries' rel pos]: away from them."""
    return scripted_prey_action(view[2:4], view[2:4] + view[8:14].reshape(3, 2))


def chase_pacman(view: np.ndarray) -> int:
    """A ghost's view (walls, pellets, Pac-Man, self): a move along a shortest path to Pac-Man."""
    return _descend(view[0] > 0, _where(view[3]), _where(view[2]))


def eat_pellets(view: np.ndarray) -> int:
    """Pac-Man's view (walls, pellets, Pac-Man, ghosts): flee a ghost two cells away, else go for the nearest pellet."""
    walls, me = view[0] > 0, _where(view[2])
    from_me = distance_map(~walls, me)
    ghosts = np.argwhere(view[3] > 0)
    if len(ghosts) and min(from_me[tuple(g)] for g in ghosts) <= 2:
        best, best_distance = STOP, -1
        for action, (dr, dc) in enumerate(MOVES):
            cell = (me[0] + dr, me[1] + dc)
            if walls[cell]:
                continue
            distance = min(distance_map(~walls, cell)[tuple(g)] for g in ghosts)
            if distance > best_distance:
                best, best_distance = action, distance
        return best
    pellets = np.argwhere(view[1] > 0)
    if not len(pellets):
        return STOP
    nearest = min(map(tuple, pellets), key=lambda cell: from_me[cell])
    return _descend(walls, me, nearest)


def _descend(walls: np.ndarray, start: Cell, target: Cell) -> int:
    distance = distance_map(~walls, target)
    options = [(distance[start[0] + dr, start[1] + dc], a) for a, (dr, dc) in enumerate(MOVES) if not walls[start[0] + dr, start[1] + dc]]
    return min(options)[1]


def _where(channel: np.ndarray) -> Cell:
    row, col = np.argwhere(channel > 0)[0]
    return int(row), int(col)
