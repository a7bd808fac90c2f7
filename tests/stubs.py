"""Stub experts and NSR networks with hand-picked outputs, for the router's and the learners' tests."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.env_util import make_vec_env

import sb3_nsr  # noqa: F401  (registers the ids)
from wrappers import NSRRouter

N_ACTIONS = 5

# Stub experts: fixed q-values per agent. Agent 0: greedy action 3, max 1.0; agent 1: greedy action 0, max 1.0.
EXPERT_Q = np.array([[0.0, 0.2, 0.4, 1.0, 0.1], [1.0, 0.0, -0.5, 0.3, 0.5]])
GREEDY = EXPERT_Q.argmax(axis=1)  # [3, 0]
# Stub NSR values: D = |R - max q| = [|1.5 - 1|, |3 - 1|] = [0.5, 2.0] (exact in binary floating point).
NSR_VALUES = np.array([1.5, 3.0])
DISTANCE = np.array([0.5, 2.0])


class StubNetwork:
    """A batch of views -> fixed outputs (batch, len(outputs)); records the views it was called with."""

    def __init__(self, outputs):
        self.outputs = np.asarray(outputs, dtype=np.float64)
        self.calls: list[np.ndarray] = []

    def __call__(self, views):
        views = np.asarray(views)
        self.calls.append(views.copy())
        return np.tile(self.outputs, (len(views), 1))


def stub_experts():
    return [StubNetwork(EXPERT_Q[0]), StubNetwork(EXPERT_Q[1])]


def stub_nsr(values=NSR_VALUES):
    return [StubNetwork([values[0]]), StubNetwork([values[1]])]


def routed_vec_env(n_envs=1, **router_kwargs):
    return make_vec_env("GridWorldMap1-v0", n_envs=n_envs, seed=0, wrapper_class=NSRRouter,
                        wrapper_kwargs=dict(experts=stub_experts(), **router_kwargs))
