"""
Pac-Man, with the ghosts as the learners (the paper's Section 4.3).

A small maze with loops; ``num_ghosts`` ghosts (``"ghost_0"``, ``"ghost_1"``, ...) learn to catch Pac-Man,
who is part of the dynamics and is driven inside the environment by ``pacman_policy``.

Rules
-----
* The maze is a grid of wall (``#``) and floor cells. Every step each ghost and Pac-Man pick one of
  ``Discrete(5)`` actions ``0 North, 1 South, 2 East, 3 West, 4 Stop``; all move at once, one cell. Moving into
  a wall leaves the mover where it was. Ghosts may share a cell with each other freely.
* Pac-Man is a little slower than the ghosts: on each step it moves only with probability ``pacman_speed``
  (default 0.9, seeded), otherwise it stays, whatever its policy. Why: in a maze with loops a lone chasing
  ghost never catches a Pac-Man that flees perfectly at equal speed (measured on ``"maze1"``: 0 of 300
  episodes, against 46% for two chasing ghosts), so the one-ghost source task would teach nothing. The
  slowness and the scripted Pac-Man's random moves (``pacman_epsilon``) each make a lone ghost succeed.
* Capture: after the move, a ghost on Pac-Man's cell, or a ghost and Pac-Man that swapped cells.
* Pac-Man eats the pellet of the cell it ends the step on. When the last pellet is eaten every pellet comes
  back (except under Pac-Man): the ghosts' rewards ignore pellets, so ending the episode there would reward
  the ghosts for letting Pac-Man clear the maze.
* Episode end: a capture terminates the episode for every ghost; otherwise ``max_cycles`` steps truncate it
  (truncation, not termination, so value bootstrapping stays right).

Rewards (every ghost, every step)
---------------------------------
====================  ========================
situation after step  reward of *each* ghost
====================  ========================
no capture            ``-1``
capture (any ghost)   ``+10`` (instead of -1)
====================  ========================

Team reward: :meth:`PacManEnv.team_reward` is the mean of the ghosts' rewards (all ghosts get the same
reward, so it equals any one ghost's reward, and the team return is comparable across ``num_ghosts``).

Observations (images, ``Box(0, 255, (C, H, W), uint8)``, one channel per feature, 255 where present)
----------------------------------------------------------------------------------------------------
* ghost ``i`` (``observation_space``, C = 5): ``0`` walls, ``1`` pellets, ``2`` Pac-Man, ``3`` ghost ``i``
  itself, ``4`` the other ghosts (all zeros when ``num_ghosts == 1``).
* local view of ghost ``i`` (``local_observation_space``, ``infos[ghost]["local_obs"]``, C = 4): channels
  ``0..3`` of its observation, i.e. exactly what the one-ghost source task shows in the same situation.
* global state (``state()`` / ``state_space``, C = 3 + num_ghosts): ``0`` walls, ``1`` pellets, ``2`` Pac-Man,
  ``3 + i`` ghost ``i`` (one channel per ghost, so QMIX's mixer knows which ghost is where).
* Pac-Man's own view (``pacman_observation()`` / ``pacman_observation_space``, C = 4): ``0`` walls,
  ``1`` pellets, ``2`` Pac-Man, ``3`` all ghosts. It does not depend on ``num_ghosts`` beyond the ghost pixels,
  so one Pac-Man policy (for example an SB3 ``DQN``) serves every team size.

Pac-Man's policies (``pacman_policy``)
--------------------------------------
* ``"dqn"`` (default): the shipped DQN Pac-Man, trained on ``PacManPlayer-v0`` (below) and played greedily
  (read by :class:`sb3_nsr.envs.opponents.GreedyQPolicy`); ``pacman_epsilon`` does not apply to it.
* ``"scripted"``: with probability ``pacman_epsilon`` a uniformly random action; otherwise, if a
  ghost is within maze distance ``flee_radius``, the move (Stop included) maximising the maze distance to the
  nearest ghost, else a move along a shortest path to the nearest pellet. Ties are broken at random (seeded).
* ``"random"``: a uniformly random action.
* a callable ``policy(pacman_observation: np.ndarray, rng: np.random.Generator) -> int``, called with
  :meth:`PacManEnv.pacman_observation` on the steps where Pac-Man moves.

Pac-Man's own task
------------------
:class:`sb3_nsr.envs.pacman_player.PacManPlayerEnv` (id ``PacManPlayer-v0``, its own module) turns the roles round: Pac-Man learns (``+1`` a pellet,
``-10`` when caught) among scripted chasing ghosts (:func:`sb3_nsr.envs.pacman_player.scripted_ghost_action`), under the same rules,
slowness included. The DQN trained there is the default ``pacman_policy`` of the ghosts' tasks.

Maze layouts: :mod:`sb3_nsr.envs.pacman_mazes` (the text format, the built-in ``"maze1"`` and ``"maze2"``).

Situations for tests (``reset(options=...)``)
---------------------------------------------
``options`` may hold ``"pacman": (row, col)``, ``"ghosts": [(row, col), ...]`` (one per ghost, in
``possible_agents`` order) and ``"pellets"``: an iterable of ``(row, col)`` floor cells, or a boolean ``(H, W)``
array, that replaces the layout's pellets (a pellet under Pac-Man is eaten at once; with no pellets at all
the scripted Pac-Man only flees). ``"random_starts": True`` starts the ghosts as ``random_starts`` does, for
this episode only. Unknown keys are ignored. Bad cells raise ``ValueError``.

Random starts
-------------
With ``random_starts`` each ghost starts on a floor cell drawn uniformly (seeded) from all but Pac-Man's,
independently of the others; ``"ghosts"`` in ``options`` still wins. The ghost expert is trained so
(``hyperparams/dqn.yml``): from the layout's first ``G`` only, it learned a route rather than a chase, and it
never caught Pac-Man from the second ghost's start (BENCHMARKS.md).

:func:`parallel_env` builds the task as a PettingZoo ``ParallelEnv``, :func:`env` as an ``AECEnv`` (the ghosts
acting in turn); ``max_steps`` is an alias of the step limit ``max_cycles``.

Parameters: see :class:`PacManEnv`. Step limit: ``max_cycles = 100`` by default. Measured on ``"maze1"``
with the default scripted Pac-Man (1000 seeded episodes; "chasing" = every ghost steps along a shortest path
to Pac-Man): one chasing ghost catches it in 100% of the episodes within 100 steps (96% within 50; median
capture at step 25, mean return -15.5); two chasing ghosts in 100% (median step 15, mean return -7.8);
uniformly random ghosts in 4% (one ghost) and 9% (two ghosts) of 100-step episodes.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec
from pettingzoo.utils.wrappers import AssertOutOfBoundsWrapper

from sb3_nsr.envs.grid_layout import max_cycles_alias
from sb3_nsr.envs.grid_layout import EAST, NORTH, SOUTH, STOP, WEST  # noqa: F401  (part of this API)
from sb3_nsr.envs.opponents import shipped_policy
from sb3_nsr.envs.pacman_mazes import MAZES, maze_of  # noqa: F401  (MAZES: part of this API)
from sb3_nsr.envs.rendering import HumanWindow

# The shipped Pac-Man: trained on this id, see sb3_nsr.envs.pacman_player.PacManPlayerEnv.
PACMAN_ENV_ID = "PacManPlayer-v0"

_FAR = 1 << 14  # farther than any maze distance (int16 distances)

CAPTURE_REWARD = 10.0
STEP_REWARD = -1.0
DEFAULT_MAX_CYCLES = 100


def parallel_env(**kwargs: Any) -> PacManEnv:
    """Build the Pac-Man task; keyword arguments go to :class:`PacManEnv`."""
    return PacManEnv(**kwargs)


def env(**kwargs: Any) -> AECEnv:
    """Build the Pac-Man task as a PettingZoo ``AECEnv``; keyword arguments go to :class:`PacManEnv`."""
    # parallel_to_aec already enforces the order of the AEC calls.
    return AssertOutOfBoundsWrapper(parallel_to_aec(parallel_env(**kwargs)))


class PacManEnv(ParallelEnv):
    """
    Ghosts that learn to catch Pac-Man (see the module docstring for the rules, rewards and channels).

    :param maze: name of a built-in maze (``"maze1"``, ``"maze2"``), used when ``layout`` is ``None``
    :param layout: a maze as text (see the module docstring); overrides ``maze``
    :param num_ghosts: number of learning ghosts; ``1`` gives the single-ghost source task
    :param max_cycles: step limit (default 100); reaching it truncates the episode
    :param pacman_policy: ``"dqn"`` (the shipped DQN Pac-Man), ``"scripted"``, ``"random"`` or a callable
        ``(pacman_observation, rng) -> int``
    :param pacman_speed: probability that Pac-Man moves on a step (otherwise it stays)
    :param flee_radius: maze distance to the nearest ghost at which the scripted Pac-Man flees
    :param pacman_epsilon: probability that the scripted Pac-Man takes a random action
    :param ghost_starts: for each ghost, the index of its start among the layout's ``G`` cells (reading order);
        default ``0, 1, ...`` (wrapping). ``num_ghosts=1, ghost_starts=(1,)`` is the source task of the second
        ghost of the team, seen from its own start.
    :param random_starts: start each ghost on a uniformly drawn floor cell other than Pac-Man's instead of
        its ``G`` (see the module docstring)
    :param render_mode: ``None``, ``"human"`` (the ``"rgb_array"`` image in a pygame window, drawn on every
        reset and step), ``"rgb_array"`` or ``"ansi"``
    :param max_steps: alias of ``max_cycles``
    """

    metadata = {
        "name": "pacman_v0",
        "render_modes": ["human", "rgb_array", "ansi"],
        "render_fps": 8,
        "is_parallelizable": True,
    }

    CELL_PIXELS = 8
    # Longest side of the "human" window, at most: the image is scaled up by a whole factor, so cells stay sharp.
    WINDOW_SIZE = 800

    def __init__(
        self,
        maze: str = "maze1",
        layout: str | None = None,
        num_ghosts: int = 2,
        max_cycles: int | None = None,
        pacman_policy: str | Callable[[np.ndarray, np.random.Generator], int] = "dqn",
        pacman_speed: float = 0.9,
        flee_radius: int = 2,
        pacman_epsilon: float = 0.1,
        ghost_starts: Sequence[int] | None = None,
        random_starts: bool = False,
        render_mode: str | None = None,
        *,
        max_steps: int | None = None,
    ) -> None:
        if layout is None:
            if maze not in MAZES:
                raise ValueError(f"Unknown Pac-Man maze {maze!r}; built-in mazes: {sorted(MAZES)}")
            layout = MAZES[maze]
        if not isinstance(layout, str):
            raise ValueError(f"Pac-Man layout must be a string, got {type(layout).__name__}")
        if int(num_ghosts) < 1:
            raise ValueError(f"num_ghosts must be at least 1, got {num_ghosts}")
        max_cycles = max_cycles_alias(max_cycles, max_steps)
        if max_cycles is None:
            max_cycles = DEFAULT_MAX_CYCLES
        if int(max_cycles) < 1:
            raise ValueError(f"max_cycles must be at least 1, got {max_cycles}")
        if not 0.0 <= pacman_speed <= 1.0:
            raise ValueError(f"pacman_speed must be in [0, 1], got {pacman_speed}")
        if not 0.0 <= pacman_epsilon <= 1.0:
            raise ValueError(f"pacman_epsilon must be in [0, 1], got {pacman_epsilon}")
        if not (callable(pacman_policy) or pacman_policy in ("dqn", "scripted", "random")):
            raise ValueError(f"pacman_policy must be 'dqn', 'scripted', 'random' or a callable, got {pacman_policy!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")

        self.maze = maze_of(layout)
        self.num_ghosts = int(num_ghosts)
        self.max_cycles = int(max_cycles)
        self.pacman_policy = pacman_policy
        self.pacman_speed = float(pacman_speed)
        self.flee_radius = int(flee_radius)
        self.pacman_epsilon = float(pacman_epsilon)
        self.render_mode = render_mode
        self.possible_agents = [f"ghost_{i}" for i in range(self.num_ghosts)]
        self.agents: list[str] = []

        m = self.maze
        h, w = m.height, m.width
        self._shape = (h, w)
        self._n_cells = len(m.cells)
        if ghost_starts is None:
            ghost_starts = [i % len(m.ghost_start_cells) for i in range(self.num_ghosts)]
        ghost_starts = [int(k) for k in ghost_starts]
        if len(ghost_starts) != self.num_ghosts or not all(0 <= k < len(m.ghost_start_cells) for k in ghost_starts):
            raise ValueError(
                f"ghost_starts needs {self.num_ghosts} indices into the layout's {len(m.ghost_start_cells)} 'G' cells, "
                f"got {ghost_starts}"
            )
        self.ghost_starts = tuple(ghost_starts)
        self._ghost_start = [m.ghost_start_cells[k] for k in ghost_starts]
        self.random_starts = bool(random_starts)
        # Template of the shared channels (walls, pellets, Pac-Man) plus the two ghost channels; per step a
        # ghost's observation is a copy of it with a few pixels set.
        self._frame = np.zeros((5, h, w), dtype=np.uint8)
        self._frame[0] = m.walls
        self._rows = m.rows.tolist()
        self._cols = m.cols.tolist()
        self._next = m.next_list

        self._pac = m.pacman_start
        self._ghosts = list(self._ghost_start)
        self._pellets = m.pellets.copy()
        self._n_pellets = int(self._pellets.sum())
        self._steps = 0
        self._captured = False
        #: Pellets Pac-Man has eaten in the current episode (read by :class:`sb3_nsr.envs.pacman_player.PacManPlayerEnv` for its reward).
        self.pellets_eaten = 0
        self._rng_buffer: list[float] = []
        self._rng_pos = 0
        self.np_random: np.random.Generator | None = None
        self._window = HumanWindow(self.metadata["name"], self.metadata["render_fps"], self.WINDOW_SIZE)

        self.state_space = spaces.Box(0, 255, (3 + self.num_ghosts, h, w), dtype=np.uint8)
        self.pacman_observation_space = spaces.Box(0, 255, (4, h, w), dtype=np.uint8)
        if self.pacman_policy == "dqn":
            self.pacman_policy = shipped_policy(PACMAN_ENV_ID, normalize_images=True)
            self.pacman_policy.check_observation_space(self.pacman_observation_space, "pacman_policy='dqn'")

    @property
    def max_steps(self) -> int:
        """Alias of :attr:`max_cycles`, the step limit."""
        return self.max_cycles

    # ------------------------------------------------------------------ spaces
    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(0, 255, (5, *self._shape), dtype=np.uint8)

    @functools.lru_cache(maxsize=None)
    def local_observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(0, 255, (4, *self._shape), dtype=np.uint8)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(5)

    # ------------------------------------------------------------------ helpers
    def _uniform(self) -> float:
        # Uniforms drawn from the seeded generator in blocks: one rng call per step costs more than the step.
        if self._rng_pos >= len(self._rng_buffer):
            self._rng_buffer = self.np_random.random(256).tolist()
            self._rng_pos = 0
        u = self._rng_buffer[self._rng_pos]
        self._rng_pos += 1
        return u

    def _cell(self, pos: Any, what: str) -> int:
        try:
            r, c = (int(x) for x in pos)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be a (row, col) pair, got {pos!r}") from None
        h, w = self._shape
        if not (0 <= r < h and 0 <= c < w) or self.maze.index[r, c] < 0:
            raise ValueError(f"{what} {(r, c)} is not a floor cell of the maze")
        return int(self.maze.index[r, c])

    def _set_pellets(self, pellets: Any) -> None:
        mask = np.zeros(self._n_cells, dtype=bool)
        if isinstance(pellets, np.ndarray) and pellets.dtype == bool:
            if pellets.shape != self._shape:
                raise ValueError(f"options['pellets'] as a mask must have shape {self._shape}, got {pellets.shape}")
            if (pellets & (self.maze.index < 0)).any():
                raise ValueError("options['pellets'] puts a pellet on a wall")
            mask[self.maze.index[pellets]] = True
        else:
            for p in pellets:
                mask[self._cell(p, "a pellet cell")] = True
        self._pellets = mask

    def _sync_frame(self) -> None:
        frame = self._frame
        frame[1:] = 0
        frame[1, self.maze.rows[self._pellets], self.maze.cols[self._pellets]] = 255
        frame[2, self._rows[self._pac], self._cols[self._pac]] = 255
        self._n_pellets = int(self._pellets.sum())

    def _observe(self) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        rows, cols, ghosts, frame = self._rows, self._cols, self._ghosts, self._frame
        obs, infos = {}, {}
        for i, agent in enumerate(self.possible_agents):
            o = frame.copy()
            g = ghosts[i]
            o[3, rows[g], cols[g]] = 255
            for j, other in enumerate(ghosts):
                if j != i:
                    o[4, rows[other], cols[other]] = 255
            obs[agent] = o
            infos[agent] = {"local_obs": o[:4].copy()}
        return obs, infos

    def pacman_observation(self) -> np.ndarray:
        """Pac-Man's own view (``pacman_observation_space``): walls, pellets, Pac-Man, all ghosts."""
        o = self._frame[:4].copy()
        for g in self._ghosts:
            o[3, self._rows[g], self._cols[g]] = 255
        return o

    def state(self) -> np.ndarray:
        """Global state (``state_space``): walls, pellets, Pac-Man, then one channel per ghost."""
        s = np.zeros(self.state_space.shape, dtype=np.uint8)
        s[:3] = self._frame[:3]
        for i, g in enumerate(self._ghosts):
            s[3 + i, self._rows[g], self._cols[g]] = 255
        return s

    @staticmethod
    def team_reward(rewards: dict[str, float]) -> float:
        """The team's scalar reward: the mean of the ghosts' rewards (they are all equal in this task)."""
        return float(sum(rewards.values()) / len(rewards)) if rewards else 0.0

    def _pick(self, scores: list[int], best: int) -> int:
        candidates = [a for a in range(5) if scores[a] == best]
        if len(candidates) == 1:
            return candidates[0]
        return candidates[int(self._uniform() * len(candidates))]

    def _scripted_action(self) -> int:
        if self._uniform() < self.pacman_epsilon:
            return int(self._uniform() * 5)
        pac, dist, ghosts = self._pac, self.maze.dist_list, self._ghosts
        drow = dist[pac]
        if min(drow[g] for g in ghosts) <= self.flee_radius:
            scores = [min(dist[o][g] for g in ghosts) for o in self._next[pac]]
            return self._pick(scores, max(scores))
        if self._n_pellets == 0:
            return STOP
        scores = self.maze.neighbour_dist[pac].min(axis=1, where=self._pellets, initial=_FAR).tolist()
        scores.append(_FAR)  # never Stop while a pellet is reachable
        return self._pick(scores, min(scores))

    def _pacman_action(self) -> int:
        policy = self.pacman_policy
        if policy == "scripted":
            return self._scripted_action()
        if policy == "random":
            return int(self._uniform() * 5)
        action = int(policy(self.pacman_observation(), self.np_random))
        if not 0 <= action < 5:
            raise ValueError(f"pacman_policy returned action {action}, expected an int in [0, 5)")
        return action

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None or self.np_random is None:
            self.np_random = np.random.default_rng(seed)
            self._rng_buffer = []
            self._rng_pos = 0
        options = options or {}
        self._pac = (
            self._cell(options["pacman"], "options['pacman']") if "pacman" in options else self.maze.pacman_start
        )
        if "ghosts" in options:
            ghosts = list(options["ghosts"])
            if len(ghosts) != self.num_ghosts:
                raise ValueError(f"options['ghosts'] needs {self.num_ghosts} (row, col) cells, got {len(ghosts)}")
            self._ghosts = [self._cell(p, f"options['ghosts'][{i}]") for i, p in enumerate(ghosts)]
        elif options.get("random_starts", self.random_starts):
            # Every floor cell but Pac-Man's: draw among n - 1 and skip over his.
            draws = self.np_random.integers(self._n_cells - 1, size=self.num_ghosts)
            self._ghosts = [int(c) + (c >= self._pac) for c in draws]
        else:
            self._ghosts = list(self._ghost_start)
        if "pellets" in options:
            self._set_pellets(options["pellets"])
        else:
            self._pellets = self.maze.pellets.copy()
        self._pellets[self._pac] = False
        self._sync_frame()
        self._steps = 0
        self._captured = False
        self.pellets_eaten = 0
        self.agents = self.possible_agents[:]
        observations, infos = self._observe()
        if self.render_mode == "human":
            self.render()
        return observations, infos

    def step(
        self, actions: dict[str, int]
    ) -> tuple[
        dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict]
    ]:
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        nxt = self._next
        old_ghosts = self._ghosts
        new_ghosts = []
        for agent, g in zip(self.possible_agents, old_ghosts):
            try:
                a = actions[agent]
            except KeyError:
                raise ValueError(f"step() needs an action for every live ghost; {agent!r} is missing") from None
            if not 0 <= a < 5 or a != int(a):
                raise ValueError(f"action of {agent!r} must be an int in [0, 5), got {a!r}")
            new_ghosts.append(nxt[g][int(a)])

        old_pac = self._pac
        # The speed coin comes first so a slow step costs no policy call.
        pac = nxt[old_pac][self._pacman_action()] if self._uniform() < self.pacman_speed else old_pac
        self._ghosts = new_ghosts

        frame = self._frame
        if pac != old_pac:
            frame[2, self._rows[old_pac], self._cols[old_pac]] = 0
            frame[2, self._rows[pac], self._cols[pac]] = 255
            self._pac = pac
            if self._pellets[pac]:
                self._pellets[pac] = False
                frame[1, self._rows[pac], self._cols[pac]] = 0
                self._n_pellets -= 1
                self.pellets_eaten += 1
                if self._n_pellets == 0:
                    # Maze cleared: every pellet comes back (see the module docstring for why).
                    self._pellets = self.maze.pellets.copy()
                    self._pellets[pac] = False
                    self._sync_frame()

        captured = False
        for g_old, g_new in zip(old_ghosts, new_ghosts):
            if g_new == pac or (g_new == old_pac and g_old == pac):
                captured = True
                break
        self._captured = captured
        self._steps += 1
        truncated = not captured and self._steps >= self.max_cycles

        agents = self.possible_agents
        reward = CAPTURE_REWARD if captured else STEP_REWARD
        rewards = dict.fromkeys(agents, reward)
        terminations = dict.fromkeys(agents, captured)
        truncations = dict.fromkeys(agents, truncated)
        obs, infos = self._observe()
        if captured or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | str | None:
        """``"rgb_array"``: an (H*8, W*8, 3) uint8 image; ``"ansi"``: the maze as text (``P`` Pac-Man, digits
        ghosts (the lowest index where several share a cell), ``X`` a ghost on Pac-Man); ``"human"``: the image
        shown in a pygame window, returns ``None``."""
        if self.render_mode is None:
            gymnasium.logger.warn("You are calling render() without specifying a render_mode.")
            return None
        if self.render_mode == "ansi":
            return self.maze.ansi(self._pellets, self._ghosts, self._pac)
        image = self.maze.image(self._pellets, self._ghosts, self._pac, self.CELL_PIXELS)
        if self.render_mode == "human":
            self._window.show(image)
            return None
        return image

    def close(self) -> None:
        self._window.close()
