"""The algorithms the zoo knows. A later module adds its own with :func:`register_algo`, the CLI is unchanged::

    from zoo.registry import register_algo
    register_algo("nsr_vdn", NSRVDN, sample_nsr_vdn_params)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import optuna
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_nsr import DVFTQMIX, DVFTVDN, NSRQMIX, NSRVDN, QMIX, VDN
from sb3_nsr.common.policies import check_team_spaces
from sb3_nsr.common.value_decomposition import ValueDecomposition
from zoo import hyperparams_opt

Sampler = Callable[[optuna.Trial], dict[str, Any]]
SpaceCheck = Callable[[spaces.Space, spaces.Space], None]


def check_discrete_spaces(observation_space: spaces.Space, action_space: spaces.Space) -> None:
    """DQN-like single-agent algorithms: one ``Discrete`` action, a ``Box`` observation."""
    if not isinstance(action_space, spaces.Discrete):
        raise ValueError(f"it needs a Discrete action space, got {action_space} (team ids are for vdn/qmix)")
    if not isinstance(observation_space, spaces.Box):
        raise ValueError(f"it needs a Box observation space, got {observation_space}")


@dataclass(frozen=True)
class AlgoEntry:
    """
    :param name: the ``--algo`` name (also names ``hyperparams/<name>.yml`` and ``logs/<name>/``)
    :param algo_class: an SB3 algorithm class
    :param sampler: Optuna sampler, ``trial -> {hyperparameter: value}`` in yaml form
    :param check_spaces: raises ``ValueError`` (its message says why) if the algorithm cannot take the spaces
    """

    name: str
    algo_class: type[BaseAlgorithm]
    sampler: Sampler | None
    check_spaces: SpaceCheck


ALGOS: dict[str, AlgoEntry] = {}


def register_algo(
    name: str,
    algo_class: type[BaseAlgorithm],
    sampler: Sampler | None = None,
    check_spaces: SpaceCheck | None = None,
) -> AlgoEntry:
    """
    Make ``--algo name`` available to ``zoo.train`` and ``zoo.enjoy``. Without ``check_spaces``, team algorithms
    (:class:`ValueDecomposition` subclasses) get the joint adapter's check and others the DQN-like check.
    """
    if check_spaces is None:
        check_spaces = check_team_spaces if issubclass(algo_class, ValueDecomposition) else check_discrete_spaces
    ALGOS[name] = AlgoEntry(name, algo_class, sampler, check_spaces)
    return ALGOS[name]


register_algo("dqn", DQN, hyperparams_opt.sample_dqn_params)
register_algo("vdn", VDN, hyperparams_opt.sample_vdn_params)
register_algo("qmix", QMIX, hyperparams_opt.sample_qmix_params)
# The transfer methods (sb3_nsr.transfer): their env runs under sb3_nsr.transfer.expert_router (the yaml's env_wrapper).
register_algo("nsr_vdn", NSRVDN, hyperparams_opt.sample_nsr_vdn_params)
register_algo("nsr_qmix", NSRQMIX, hyperparams_opt.sample_nsr_qmix_params)
register_algo("dvft_vdn", DVFTVDN, hyperparams_opt.sample_dvft_vdn_params)
register_algo("dvft_qmix", DVFTQMIX, hyperparams_opt.sample_dvft_qmix_params)
