"""The experts as the per-step networks the router evaluates, and the router built with them."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
from stable_baselines3 import DQN
from stable_baselines3.common.preprocessing import is_image_space

from sb3_nsr.common.numpy_networks import NumpyNetwork
from sb3_nsr.experts import load_experts
from wrappers import NSRRouter


def numpy_q_network(expert: DQN) -> NumpyNetwork:
    """An SB3 DQN's online q-network, evaluated with numpy."""
    normalize = expert.policy.normalize_images and is_image_space(expert.observation_space)
    return NumpyNetwork(expert.policy.state_dict(), "q_net.", normalize)


def expert_networks(team_env_id_or_env: str | gym.Env, path: str | Path | None = None) -> list[NumpyNetwork]:
    """:func:`sb3_nsr.load_experts`, one numpy q-network per agent (agents with one expert share it)."""
    experts = load_experts(team_env_id_or_env, path)
    networks = {id(expert): numpy_q_network(expert) for expert in experts}
    return [networks[id(expert)] for expert in experts]


def expert_router(env: gym.Env, path: str | Path | None = None) -> NSRRouter:
    """
    :class:`wrappers.NSRRouter` over a team env, with the experts of its team task (:func:`sb3_nsr.load_experts`).
    It is what the transfer learners wrap a Gymnasium env in, and the ``wrapper_class`` of a VecEnv for them:
    ``make_vec_env("GridWorldMap1-v0", n_envs=4, wrapper_class=expert_router)``.

    :param env: an env made from a declared team id (possibly under ``Monitor``)
    :param path: the experts' folder; ``None`` for ``$SB3_NSR_EXPERT_DIR``, else the shipped ones
    """
    return NSRRouter(env, expert_networks(env, path))
