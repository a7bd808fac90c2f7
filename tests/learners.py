"""The six learners of the run and save/load tests, on small budgets, and their envs."""

from __future__ import annotations

from functools import cache
from typing import Any

from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

from sb3_nsr import DVFTQMIX, DVFTVDN, NSRQMIX, NSRVDN, QMIX, VDN
from sb3_nsr.common.value_decomposition import ValueDecomposition
from sb3_nsr.transfer.expert_networks import expert_networks
from wrappers import NSRRouter

ENV_ID = "GridWorldMap1-v0"
MODEL_LIST = [VDN, QMIX, DVFTVDN, DVFTQMIX, NSRVDN, NSRQMIX]
DVFT_LEARNERS = [DVFTVDN, DVFTQMIX]
NSR_LEARNERS = [NSRVDN, NSRQMIX]
TRANSFER_LEARNERS = DVFT_LEARNERS + NSR_LEARNERS
PHASE_STEPS = 100
TOTAL_STEPS = 300
#: The router mode of each transfer learner's plain learning, after its transfer phase.
LEARNING_MODE = {DVFTVDN: "team", DVFTQMIX: "team", NSRVDN: "route", NSRQMIX: "route"}


def small_kwargs(model_class: type[ValueDecomposition], **overrides: Any) -> dict[str, Any]:
    kwargs: dict[str, Any] = dict(learning_starts=50, buffer_size=500, batch_size=16, target_update_interval=100,
                                  policy_kwargs=dict(net_arch=[16]), seed=0)  # fmt: skip
    if model_class in DVFT_LEARNERS:
        kwargs["pretrain_steps"] = PHASE_STEPS
    if model_class in NSR_LEARNERS:
        # The router's mechanics at the paper's fixed tau with every episode routed; the one default handover is
        # tested in test_handover.py and, through every shipped entry, in test_shipped_entries.py.
        kwargs.update(nsr_steps=PHASE_STEPS, nsr_kwargs=dict(net_arch=[16], n_epochs=2), nsr_tau=1.0, nsr_team_fraction=0.0)
    return {**kwargs, **overrides}


@cache
def shipped_experts() -> tuple:
    """Loaded once: every routed env of the tests shares them."""
    return tuple(expert_networks(ENV_ID))


def make_env(model_class: type[ValueDecomposition], n_envs: int = 1, seed: int = 0) -> VecEnv:
    if model_class not in TRANSFER_LEARNERS:
        return make_vec_env(ENV_ID, n_envs, seed=seed)
    return make_vec_env(ENV_ID, n_envs, seed=seed, wrapper_class=NSRRouter, wrapper_kwargs=dict(experts=shipped_experts()))
