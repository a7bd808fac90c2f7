"""
Predator-prey in the Multi-Agent Particle Environment (the paper's Section 4.2), built on mpe2's ``simple_tag``.

The world is mpe2's ``simple_tag`` world (``mpe2.simple_tag.simple_tag.Scenario``): slow red adversaries
(size 0.075, accel 3.0, max speed 1.0) chase one fast green prey (size 0.05, accel 4.0, max speed 1.3) among
large black obstacles (size 0.2) on an unbounded plane, starting uniformly in ``[-1, 1]^2`` (obstacles in
``[-0.9, 0.9]^2``). The adversaries are the learners (``possible_agents = ["adversary_0", ...]``); the prey
(mpe2's ``agent_0``) belongs to the dynamics and is driven by ``prey_policy``.

Physics are mpe2's ``World.step`` with discrete actions (``SimpleEnv._set_action``), reproduced exactly but
vectorised over the entities: action ``a`` in ``[no_action, move_left, move_right, move_down, move_up]`` gives
the force ``accel * e_a``; every pair of entities pushes apart with mpe2's soft contact force
``contact_force * delta / dist * k * log(1 + exp(-(dist - size_sum) / k))``; then
``pos += vel * dt``, ``vel = vel * (1 - damping) + force / mass * dt``, clipped to ``max_speed``. mpe2's
constants are read from its world (``dt`` 0.1, damping 0.25, contact force 100, margin ``k`` 1e-3). Stepping
the arrays directly skips mpe2's AEC machinery and the per-agent reward terms this task does not use (the
prey's boundary penalty, the per-pair collision rewards), which is where most of its time goes.
(:class:`sb3_nsr.envs.prey_escape.PreyEscapeEnv` adds the prey's boundary penalty back, see
:func:`sb3_nsr.envs.prey_escape.boundary_penalty`.)

Rewards (the paper's, not mpe2's native +10 per contact), the same for every adversary:

=========================================  ===================  ==========================
event                                      each adversary gets  episode
=========================================  ===================  ==========================
an ordinary step                           -1                   continues
the prey is captured                       +10 (instead of -1)  terminates (all agents)
the step limit ``max_cycles`` is reached   -1                   truncates (all agents)
=========================================  ===================  ==========================

The prey is captured when any adversary touches it after the step (mpe2's ``is_collision``: distance below the
sum of the radii). A capture on the last step counts as termination, not truncation.
:meth:`PredatorPreyEnv.team_reward` is the mean of the adversaries' rewards (they are all equal), so the team
return is on the paper's scale: an episode captured at step ``t`` returns ``11 - t``, one never captured
returns ``-max_cycles``. The default ``max_cycles=50`` was measured (1,000 episodes, 3 adversaries): a random
team captures 0.1% of the time (return -49.9 +- 1.8) and a plain chasing team 48% (-31.2 +- 20.4), while at 25
steps even the chasers catch the fleeing prey only a third of the time.

Observations (float32, one row per adversary ``i``; ``L = num_obstacles``, ``N = num_adversaries``):

* team observation (``observation_space``, ``6 + 2L + 2N``): mpe2's native ``simple_tag`` adversary
  observation ``[self_vel (2), self_pos (2), obstacle_rel_pos (2L), other_adversaries_rel_pos (2(N-1), by
  index), prey_rel_pos (2), prey_vel (2)]``;
* local view (``local_observation_space``, ``infos[agent]["local_obs"]``, ``8 + 2L``): what the adversary sees
  in the one-adversary world (``num_adversaries=1``) with the same prey and obstacles: the team observation
  without the other adversaries' entries, ``[self_vel, self_pos, obstacle_rel_pos, prey_rel_pos, prey_vel]``;
* global state (``state()`` / ``state_space``, ``4N + 4 + 2L``):
  ``[adversary_pos (N x 2, row-major), adversary_vel (N x 2), prey_pos (2), prey_vel (2), obstacle_pos (L x 2)]``
  in absolute coordinates.

All three are ``Box(-1e4, 1e4)``: finite so that Gymnasium's checker accepts them, and wide enough for any
episode shorter than ~38,000 steps (nothing moves more than 0.13 per step).

The prey's observation (:meth:`PredatorPreyEnv.prey_observation`, ``prey_observation_space``, ``10 + 2L``), which
a callable ``prey_policy`` receives, does not depend on ``N``, so that one prey policy serves the team task and
the one-adversary source task: ``[self_vel (2), self_pos (2), obstacle_rel_pos (2L), nearest_adversaries_rel_pos
(3 x 2)]``, the relative positions of the 3 nearest adversaries, nearest first (ties by index). With fewer than
3 adversaries the nearest-first list repeats cyclically: one adversary fills all three slots, two give
``[nearest, second, nearest]``. (mpe2's native good-agent observation lists all ``N`` adversaries by index.)

:class:`sb3_nsr.envs.prey_escape.PreyEscapeEnv` (id ``PredatorPreyEscape-v0``, its own module) is the prey's own training task: the prey learns, the
adversaries are scripted chasers (:func:`sb3_nsr.envs.prey_escape.scripted_chaser_action`), the reward is mpe2's good-agent reward
(-10 on capture, which ends the episode, minus the boundary penalty).

``reset(seed, options)`` draws the world with mpe2's ``reset_world`` from ``np.random.default_rng(seed)``
(which also drives a ``"random"`` prey) and redraws the prey's position (uniform in ``[-1, 1]^2``) until it is
at least ``min_start_distance`` from every adversary. Then the ``options`` given set up a hand-built situation:
``"adversary_pos"``, ``"adversary_vel"`` (shape ``(N, 2)``), ``"prey_pos"``, ``"prey_vel"`` (shape ``(2,)``),
``"obstacle_pos"`` (shape ``(L, 2)``); other keys are ignored.

:func:`parallel_env` builds the task as a PettingZoo ``ParallelEnv``, :func:`env` as an ``AECEnv`` (the
adversaries acting in turn); both take these parameters:

:param num_adversaries: number of adversaries (learners); 1 gives the single-agent source task
:param num_obstacles: number of obstacles
:param max_cycles: step limit of an episode
:param prey_policy: ``"dqn"`` (default: the shipped DQN prey trained on ``PredatorPreyEscape-v0`` against
    scripted chasers, greedy, read by :class:`sb3_nsr.envs.opponents.GreedyQPolicy`), ``"scripted"`` (flee, see
    :func:`scripted_prey_action`), ``"random"``, or a callable
    ``(prey_observation: np.ndarray, rng: np.random.Generator) -> int``
:param min_start_distance: the prey starts at least this far from every adversary (0 keeps mpe2's draw)
:param render_mode: ``None``, ``"rgb_array"`` (a 350 x 350 x 3 top view) or ``"human"`` (that view in a pygame
    window, drawn on every reset and step)
"""

from __future__ import annotations

import functools
import os
from typing import Any, Callable

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec
from pettingzoo.utils.wrappers import AssertOutOfBoundsWrapper

from sb3_nsr.envs.opponents import shipped_policy
from sb3_nsr.envs.rendering import HumanWindow

# mpe2 imports pygame for its renderer; keep it quiet (we draw with numpy).
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
from mpe2.simple_tag.simple_tag import Scenario  # noqa: E402

# The shipped prey: trained on this id, see sb3_nsr.envs.prey_escape.PreyEscapeEnv.
PREY_ENV_ID = "PredatorPreyEscape-v0"
PreyPolicy = Callable[[np.ndarray, np.random.Generator], int]

# Force direction of each discrete action, as in mpe2's SimpleEnv._set_action.
_MOVES = np.array([[0.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])

# Scripted prey: repulsion from the adversaries, and from the border once beyond _WALL_START.
_WALL_START = 0.7
_WALL_GAIN = 10.0
_RENDER_SIZE = 350
# The "human" window shows the rendered view scaled up by a whole factor, to at most this size (mpe2's 700).
_WINDOW_SIZE = 700
# Finite bound of every observation / state component, so that Gymnasium's checker accepts the spaces. No entity
# moves more than max_speed * dt = 0.13 per step, so from a start in [-1, 1]^2 even relative positions stay
# inside for episodes of up to ~38,000 steps.
_OBS_BOUND = 1e4
# The prey sees this many adversaries (the nearest first, repeated cyclically when there are fewer).
_PREY_SEES = 3


def prey_distance(local_views: np.ndarray) -> np.ndarray:
    """Each adversary's distance to the prey, from its local views (..., view length): the norm of the view's
    ``prey_rel_pos``, the pair before ``prey_vel``."""
    return np.linalg.norm(local_views[..., -4:-2], axis=-1)


def scripted_prey_action(prey_pos: np.ndarray, adversary_pos: np.ndarray) -> int:
    """
    The scripted prey's action: flee the adversaries, keep off the border.

    The wanted direction is the sum of the unit vectors away from each adversary weighted by one over the
    distance (the nearest dominate), plus a push back towards the centre growing linearly once a coordinate is
    beyond 0.7 (mpe2 has no walls; without it the faster prey would simply run away). The action is the move
    whose force points most along that direction.

    :param prey_pos: the prey's position, shape ``(2,)``
    :param adversary_pos: the adversaries' positions, shape ``(N, 2)``
    :return: an action in ``[no_action, move_left, move_right, move_down, move_up]``
    """
    away = prey_pos - adversary_pos
    r2 = np.einsum("ij,ij->i", away, away) + 1e-9
    dx, dy = (away / r2[:, None]).sum(axis=0)
    excess = np.abs(prey_pos) - _WALL_START
    if excess[0] > 0.0:
        dx -= np.sign(prey_pos[0]) * _WALL_GAIN * excess[0]
    if excess[1] > 0.0:
        dy -= np.sign(prey_pos[1]) * _WALL_GAIN * excess[1]
    if abs(dx) >= abs(dy):
        return 2 if dx > 0.0 else 1
    return 4 if dy > 0.0 else 3


class PredatorPreyEnv(ParallelEnv):
    """
    MPE predator-prey with the paper's rewards; see the module docstring for rules, layouts and options.

    :param num_adversaries: number of adversaries (learners); 1 gives the single-agent source task
    :param num_obstacles: number of obstacles
    :param max_cycles: step limit of an episode
    :param prey_policy: ``"dqn"`` (the shipped DQN prey), ``"scripted"``, ``"random"`` or a callable
        ``(prey_observation, rng) -> int``
    :param min_start_distance: the prey starts at least this far from every adversary
    :param render_mode: ``None``, ``"human"`` or ``"rgb_array"``
    """

    metadata = {
        "name": "predator_prey_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        num_adversaries: int = 3,
        num_obstacles: int = 2,
        max_cycles: int = 50,
        prey_policy: str | PreyPolicy = "dqn",
        min_start_distance: float = 0.5,
        render_mode: str | None = None,
    ) -> None:
        if num_adversaries < 1:
            raise ValueError(f"num_adversaries must be at least 1, got {num_adversaries}")
        if num_obstacles < 0:
            raise ValueError(f"num_obstacles must be non-negative, got {num_obstacles}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if not callable(prey_policy) and prey_policy not in ("dqn", "scripted", "random"):
            raise ValueError(f"prey_policy must be 'dqn', 'scripted', 'random' or a callable, got {prey_policy!r}")
        self.num_adversaries = num_adversaries
        self.num_obstacles = num_obstacles
        self.max_cycles = max_cycles
        self.min_start_distance = min_start_distance
        self.prey_policy = prey_policy
        self._prey_mode = "callable" if callable(prey_policy) else prey_policy
        self.render_mode = render_mode

        self.scenario = Scenario()
        self.world = self.scenario.make_world(num_good=1, num_adversaries=num_adversaries, num_obstacles=num_obstacles)
        world = self.world
        self.possible_agents = [agent.name for agent in world.agents if agent.adversary]
        self.agents: list[str] = []
        n, n_obs = num_adversaries, num_obstacles

        # mpe2's constants, read once from its world (agents first: adversaries by index, then the prey).
        sizes = np.array([e.size for e in world.entities])
        self._sizes = sizes
        self._agent_size = sizes[: n + 1]
        self._accel = np.array([agent.accel for agent in world.agents])[:, None]
        self._max_speed = np.array([agent.max_speed for agent in world.agents])
        self._mass = np.array([agent.mass for agent in world.agents])[:, None]
        self._dmin = sizes[: n + 1, None] + sizes[None, :]
        self._capture_dist = self._agent_size[:n] + self._agent_size[n]
        self._dt, self._damping = world.dt, world.damping
        self._contact_force, self._contact_margin = world.contact_force, world.contact_margin

        # Entity positions (agents, then obstacles) and agent velocities, float64 like mpe2.
        self._entity_pos = np.zeros((n + 1 + n_obs, 2))
        self._pos = self._entity_pos[: n + 1]  # a view: agents' rows
        self._vel = np.zeros((n + 1, 2))
        self._forces = np.zeros((n + 1, 2))

        # Observation layout: columns of the team observation, and which of them the local view keeps.
        self._obs_dim = 6 + 2 * n_obs + 2 * n
        self._local_dim = 8 + 2 * n_obs
        self._lm_cols = slice(4, 4 + 2 * n_obs)
        self._others_cols = slice(4 + 2 * n_obs, 4 + 2 * n_obs + 2 * n)
        # Row i of the other agents' relative positions: every agent but i (adversaries by index, then the prey).
        self._others_idx = np.array([[j for j in range(n + 1) if j != i] for i in range(n)], dtype=np.intp)
        self._rows = np.arange(n)[:, None]
        self._local_cols = np.r_[0 : 4 + 2 * n_obs, self._obs_dim - 4 : self._obs_dim]
        self._obs = np.zeros((n, self._obs_dim))

        self._np_random = np.random.default_rng()
        self._t = 0
        self._rewards_step = dict.fromkeys(self.possible_agents, -1.0)
        self._rewards_capture = dict.fromkeys(self.possible_agents, 10.0)
        self.state_space = spaces.Box(-_OBS_BOUND, _OBS_BOUND, shape=(4 * n + 4 + 2 * n_obs,), dtype=np.float32)
        # The prey's observation: independent of n (the nearest _PREY_SEES adversaries, cyclically repeated).
        self.prey_observation_space = spaces.Box(
            -_OBS_BOUND, _OBS_BOUND, shape=(4 + 2 * n_obs + 2 * _PREY_SEES,), dtype=np.float32
        )
        self._prey_slots = np.arange(_PREY_SEES) % n
        self._window = HumanWindow(self.metadata["name"], self.metadata["render_fps"], _WINDOW_SIZE)
        if self._prey_mode == "dqn":
            self.prey_policy = shipped_policy(PREY_ENV_ID, normalize_images=False)
            self.prey_policy.check_observation_space(self.prey_observation_space, "prey_policy='dqn'")
            self._prey_mode = "callable"

    # ------------------------------------------------------------------ spaces

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-_OBS_BOUND, _OBS_BOUND, shape=(self._obs_dim,), dtype=np.float32)

    @functools.lru_cache(maxsize=None)
    def local_observation_space(self, agent: str) -> spaces.Box:
        """The space of ``agent``'s local view: the observation space of the one-adversary source task."""
        return spaces.Box(-_OBS_BOUND, _OBS_BOUND, shape=(self._local_dim,), dtype=np.float32)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(5)

    # ------------------------------------------------------------------ API

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None:
            self._np_random = np.random.default_rng(seed)
        world, n = self.world, self.num_adversaries
        self.scenario.reset_world(world, self._np_random)
        for i, agent in enumerate(world.agents):
            self._pos[i] = agent.state.p_pos
            self._vel[i] = agent.state.p_vel
        for j, landmark in enumerate(world.landmarks):
            self._entity_pos[n + 1 + j] = landmark.state.p_pos
        # mpe2 may start the prey touching an adversary (~3% of its episodes with 3 adversaries): a capture at
        # the first step that no policy earns, and the bulk of a random team's return variance. Redraw the prey.
        for _ in range(1000):
            gap = self._pos[:n] - self._pos[n]
            if np.einsum("ij,ij->i", gap, gap).min() >= self.min_start_distance**2:
                break
            self._pos[n] = self._np_random.uniform(-1.0, 1.0, world.dim_p)
        if options:
            self._apply_options(options)
        self._t = 0
        self.agents = self.possible_agents[:]
        obs, local = self._observe()
        if self.render_mode == "human":
            self.render()
        return obs, {agent: {"local_obs": local[i]} for i, agent in enumerate(self.agents)}

    def step(self, actions: dict[str, int]) -> tuple[dict, dict, dict, dict, dict]:
        n = self.num_adversaries
        if not self.agents:
            raise RuntimeError("step() called on a finished episode; call reset() first")
        moves = np.empty(n + 1, dtype=np.intp)
        for i, agent in enumerate(self.possible_agents):
            action = actions[agent]
            if not 0 <= action < 5:  # a negative index would silently pick a move
                raise ValueError(f"action of {agent} must be in [0, 5), got {action}")
            moves[i] = action
        moves[n] = self._prey_action()
        self._physics_step(moves)
        self._t += 1

        prey_gap = self._pos[:n] - self._pos[n]
        captured = bool((np.einsum("ij,ij->i", prey_gap, prey_gap) < self._capture_dist**2).any())
        truncated = not captured and self._t >= self.max_cycles
        rewards = dict(self._rewards_capture if captured else self._rewards_step)
        terminations = dict.fromkeys(self.agents, captured)
        truncations = dict.fromkeys(self.agents, truncated)
        obs, local = self._observe()
        infos = {agent: {"local_obs": local[i]} for i, agent in enumerate(self.agents)}
        if captured or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state: ``[adversary_pos, adversary_vel, prey_pos, prey_vel, obstacle_pos]`` (float32)."""
        n = self.num_adversaries
        pos, vel = self._pos, self._vel
        parts = (pos[:n].ravel(), vel[:n].ravel(), pos[n], vel[n], self._entity_pos[n + 1 :].ravel())
        return np.concatenate(parts).astype(np.float32)

    def team_reward(self, rewards: dict[str, float]) -> float:
        """The team's reward: the mean of the adversaries' rewards (they all receive the same one)."""
        return float(sum(rewards.values()) / len(rewards)) if rewards else 0.0

    def prey_observation(self) -> np.ndarray:
        """
        The prey's observation ``[self_vel, self_pos, obstacle_rel_pos, nearest_adversaries_rel_pos]`` (float32,
        ``prey_observation_space``): the relative positions of the 3 nearest adversaries, nearest first (ties by
        index), repeated cyclically when there are fewer than 3, so the size ``10 + 2L`` does not depend on ``N``.
        """
        n = self.num_adversaries
        prey = self._pos[n]
        rel = self._pos[:n] - prey
        order = np.argsort(np.einsum("ij,ij->i", rel, rel), kind="stable")
        nearest = rel[order[self._prey_slots]]
        return np.concatenate(
            (self._vel[n], prey, (self._entity_pos[n + 1 :] - prey).ravel(), nearest.ravel())
        ).astype(np.float32)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn("You are calling render method without specifying any render mode.")
            return None
        if self.render_mode == "human":
            self._window.show(self._draw())
            return None
        return self._draw()

    def close(self) -> None:
        self._window.close()

    # ------------------------------------------------------------------ internals

    def _apply_options(self, options: dict[str, Any]) -> None:
        n, n_obs = self.num_adversaries, self.num_obstacles
        targets = {
            "adversary_pos": (self._pos[:n], (n, 2)),
            "adversary_vel": (self._vel[:n], (n, 2)),
            "prey_pos": (self._pos[n], (2,)),
            "prey_vel": (self._vel[n], (2,)),
            "obstacle_pos": (self._entity_pos[n + 1 :], (n_obs, 2)),
        }
        for key, (target, shape) in targets.items():
            if key in options:
                value = np.asarray(options[key], dtype=np.float64)
                if value.shape != shape:
                    raise ValueError(f"reset option {key!r} must have shape {shape}, got {value.shape}")
                target[...] = value

    def _prey_action(self) -> int:
        n = self.num_adversaries
        if self._prey_mode == "scripted":
            return scripted_prey_action(self._pos[n], self._pos[:n])
        if self._prey_mode == "random":
            return int(self._np_random.integers(5))
        action = self.prey_policy(self.prey_observation(), self._np_random)
        action = int(np.asarray(action).reshape(()))  # a DQN's predict returns a 0-d array
        if not 0 <= action < 5:
            raise ValueError(f"prey_policy returned {action}, not an action in [0, 5)")
        return action

    def _physics_step(self, moves: np.ndarray) -> None:
        """One mpe2 ``World.step`` for the agents' discrete actions ``moves`` (adversaries, then the prey)."""
        pos, vel = self._pos, self._vel
        delta = pos[:, None, :] - self._entity_pos[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", delta, delta))
        k = self._contact_margin
        penetration = np.logaddexp(0.0, -(dist - self._dmin) / k) * k
        # delta is exactly zero on the diagonal (an agent with itself), so any finite divisor gives no force there.
        scale = self._contact_force * penetration / np.maximum(dist, 1e-12)
        np.einsum("ij,ijk->ik", scale, delta, out=self._forces)
        self._forces += _MOVES[moves] * self._accel
        pos += vel * self._dt
        vel *= 1.0 - self._damping
        vel += self._forces / self._mass * self._dt
        speed = np.sqrt(np.einsum("ij,ij->i", vel, vel))
        too_fast = speed > self._max_speed
        if too_fast.any():
            vel[too_fast] = vel[too_fast] / speed[too_fast, None] * self._max_speed[too_fast, None]

    def _observe(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        n = self.num_adversaries
        obs, pos = self._obs, self._pos
        own = pos[:n]
        obs[:, 0:2] = self._vel[:n]
        obs[:, 2:4] = own
        obs[:, self._lm_cols] = (self._entity_pos[None, n + 1 :, :] - own[:, None, :]).reshape(n, -1)
        rel = pos[None, :, :] - own[:, None, :]
        obs[:, self._others_cols] = rel[self._rows, self._others_idx].reshape(n, -1)
        obs[:, -2:] = self._vel[n]
        team = obs.astype(np.float32)  # fresh each step, so callers may keep the rows
        local = team[:, self._local_cols]
        return {agent: team[i] for i, agent in enumerate(self.agents)}, local

    def _draw(self) -> np.ndarray:
        n = self.num_adversaries
        size = _RENDER_SIZE
        image = np.full((size, size, 3), 255, dtype=np.uint8)
        cam_range = max(1.0, float(np.abs(self._entity_pos).max())) / 0.9
        scale = size / 2 / cam_range
        coords = np.arange(size) + 0.5
        # mpe2's colours (scenario colour * 200): obstacles, adversaries, then the prey on top.
        entities = [(self._entity_pos[j], self._sizes[j], (50, 50, 50)) for j in range(n + 1, len(self._sizes))]
        entities += [(self._pos[i], self._sizes[i], (170, 70, 70)) for i in range(n)]
        entities.append((self._pos[n], self._sizes[n], (70, 170, 70)))
        for (x, y), radius, color in entities:
            col = size / 2 + x * scale
            row = size / 2 - y * scale  # +y is up on screen
            inside = (coords[:, None] - row) ** 2 + (coords[None, :] - col) ** 2 <= (radius * scale) ** 2
            image[inside] = color
        return image


def parallel_env(**kwargs: Any) -> PredatorPreyEnv:
    """Build the predator-prey task; keyword arguments go to :class:`PredatorPreyEnv`."""
    return PredatorPreyEnv(**kwargs)


def env(**kwargs: Any) -> AECEnv:
    """Build the predator-prey task as a PettingZoo ``AECEnv``; keyword arguments go to :class:`PredatorPreyEnv`."""
    # parallel_to_aec already enforces the order of the AEC calls.
    return AssertOutOfBoundsWrapper(parallel_to_aec(parallel_env(**kwargs)))
