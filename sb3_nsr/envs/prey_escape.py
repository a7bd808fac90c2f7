"""
The prey's own task (id ``PredatorPreyEscape-v0``): :mod:`sb3_nsr.envs.predator_prey_v0`'s world with the roles
swapped, where the prey learns to escape scripted chasers (:func:`scripted_chaser_action`) and pays mpe2's
boundary penalty (:func:`boundary_penalty`). The DQN trained here is the default prey of the predators' task.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from sb3_nsr.envs.predator_prey_v0 import PredatorPreyEnv


def scripted_chaser_action(adversary_pos: np.ndarray, prey_pos: np.ndarray) -> int:
    """
    A scripted chaser's action: head straight for the prey.

    The action is the move whose force points most along the direction from the adversary to the prey (the
    larger of the two coordinates of the gap decides; a tie goes to the horizontal move). An adversary exactly on
    the prey does nothing.

    :param adversary_pos: the adversary's position, shape ``(2,)``
    :param prey_pos: the prey's position, shape ``(2,)``
    :return: an action in ``[no_action, move_left, move_right, move_down, move_up]``
    """
    dx = float(prey_pos[0]) - float(adversary_pos[0])
    dy = float(prey_pos[1]) - float(adversary_pos[1])
    if dx == 0.0 and dy == 0.0:
        return 0
    if abs(dx) >= abs(dy):
        return 2 if dx > 0.0 else 1
    return 4 if dy > 0.0 else 3


def boundary_penalty(prey_pos: np.ndarray) -> float:
    """
    mpe2's boundary penalty of a good agent (``simple_tag`` ``Scenario.agent_reward``), which keeps the prey near
    the arena on mpe2's unbounded plane.

    Each coordinate ``x = |p|`` costs ``0`` below 0.9, ``(x - 0.9) * 10`` below 1.0, then ``min(exp(2x - 2), 10)``;
    the penalty is the sum over the coordinates (mpe2 subtracts it from the reward). mpe2 defines this function
    inside ``agent_reward``, so it cannot be imported; this is a copy.

    :param prey_pos: the prey's position, shape ``(2,)``
    :return: the penalty (non-negative)
    """
    total = 0.0
    for p in prey_pos:
        x = abs(float(p))
        if x < 0.9:
            continue
        total += (x - 0.9) * 10.0 if x < 1.0 else min(float(np.exp(2.0 * x - 2.0)), 10.0)
    return total


class PreyEscapeEnv(gymnasium.Env):
    """
    The prey's training task (id ``PredatorPreyEscape-v0``): the prey learns to escape scripted chasers.

    The paper fixes the good agent's policy (trained by DQN) in its predator-prey experiments; this is where that
    policy is trained. The world and physics are those of :class:`PredatorPreyEnv` (one is built inside and
    stepped; ``reset(seed=s)`` draws the same world as ``PredatorPreyEnv.reset(seed=s)``), with roles swapped:
    the prey is the single learner and each of the ``num_adversaries`` adversaries is a scripted chaser that
    heads straight for the prey (:func:`scripted_chaser_action`), or with probability ``chaser_epsilon`` takes a
    uniformly random action instead.

    Observation: :meth:`PredatorPreyEnv.prey_observation` (``10 + 2L``, float32, the nearest three adversaries'
    relative positions, so the policy also drives the prey of the one-adversary source task). Action:
    ``Discrete(5)``, ``[no_action, move_left, move_right, move_down, move_up]``.

    Rewards are mpe2's good-agent reward, with one capture penalty rather than one per touching adversary:

    =========================================  =========================================  ==========
    event                                      the prey gets                              episode
    =========================================  =========================================  ==========
    an ordinary step                           ``-boundary_penalty(prey_pos)``            continues
    the prey is captured                       ``-10 - boundary_penalty(prey_pos)``       terminates
    the step limit ``max_cycles`` is reached   ``-boundary_penalty(prey_pos)``            truncates
    =========================================  =========================================  ==========

    The penalty (:func:`boundary_penalty`, mpe2's ``bound`` on each coordinate) is taken at the position after
    the step and keeps the faster prey from simply running off mpe2's unbounded plane. A capture (any adversary
    touching the prey after the step) on the last step terminates. At the end of an episode ``info["is_success"]``
    says whether the prey survived (SB3's evaluation reports it as the success rate).

    ``reset(seed, options)`` seeds the world and the chasers' random actions (independent streams of the seed);
    ``options`` set up a hand-built situation as in :class:`PredatorPreyEnv` (``"adversary_pos"``,
    ``"adversary_vel"``, ``"prey_pos"``, ``"prey_vel"``, ``"obstacle_pos"``).

    :param num_adversaries: number of scripted chasers
    :param num_obstacles: number of obstacles
    :param max_cycles: step limit of an episode
    :param chaser_epsilon: probability that a chaser takes a uniformly random action in a step
    :param min_start_distance: the prey starts at least this far from every adversary
    :param render_mode: ``None`` or ``"rgb_array"``
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        num_adversaries: int = 3,
        num_obstacles: int = 2,
        max_cycles: int = 50,
        chaser_epsilon: float = 0.0,
        min_start_distance: float = 0.5,
        render_mode: str | None = None,
    ) -> None:
        if not 0.0 <= chaser_epsilon <= 1.0:
            raise ValueError(f"chaser_epsilon must be in [0, 1], got {chaser_epsilon}")
        self.chaser_epsilon = chaser_epsilon
        self._prey_move = 0
        self.world_env = PredatorPreyEnv(
            num_adversaries=num_adversaries,
            num_obstacles=num_obstacles,
            max_cycles=max_cycles,
            prey_policy=lambda obs, rng: self._prey_move,  # the action given to step()
            min_start_distance=min_start_distance,
            render_mode=render_mode,
        )
        self.num_adversaries = num_adversaries
        self.max_cycles = max_cycles
        self.render_mode = render_mode
        self.observation_space = self.world_env.prey_observation_space
        self.action_space = spaces.Discrete(5)
        self._chaser_rng = np.random.default_rng()
        self._adversaries = self.world_env.possible_agents

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self._chaser_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
        self.world_env.reset(seed=seed, options=options)
        return self.world_env.prey_observation(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        action = int(np.asarray(action).reshape(()))
        if not 0 <= action < 5:
            raise ValueError(f"action must be in [0, 5), got {action}")
        inner = self.world_env
        positions = inner._pos  # the inner env's live positions (adversaries, then the prey)
        prey_pos = positions[self.num_adversaries]
        chasers = {}
        for i, agent in enumerate(self._adversaries):
            if self.chaser_epsilon > 0.0 and self._chaser_rng.random() < self.chaser_epsilon:
                chasers[agent] = int(self._chaser_rng.integers(5))
            else:
                chasers[agent] = scripted_chaser_action(positions[i], prey_pos)
        self._prey_move = action
        _, _, terminations, truncations, _ = inner.step(chasers)
        agent = self._adversaries[0]
        captured, truncated = bool(terminations[agent]), bool(truncations[agent])
        reward = (-10.0 if captured else 0.0) - boundary_penalty(positions[self.num_adversaries])
        info = {"is_success": not captured} if captured or truncated else {}
        return inner.prey_observation(), reward, captured, truncated, info

    def render(self) -> np.ndarray | None:
        return self.world_env.render()

    def close(self) -> None:
        self.world_env.close()
