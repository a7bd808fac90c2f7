"""PettingZoo's own conformance tests (``pettingzoo.test``) on every task, as AEC and as parallel env."""

from __future__ import annotations

import os

# Before pygame is imported: render_test opens the "human" window, which needs no display this way.
os.environ["SDL_VIDEODRIVER"] = "dummy"

import functools
import types

import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

from sb3_nsr.envs import gridworld_v0, pacman_v0, predator_prey_v0

TASKS = {
    "gridworld_map1": (gridworld_v0, {"map_name": "map1"}),
    "gridworld_map2": (gridworld_v0, {"map_name": "map2"}),
    "predator_prey": (predator_prey_v0, {}),
    "predator_prey_one_adversary": (predator_prey_v0, {"num_adversaries": 1}),
    "pacman": (pacman_v0, {}),
    "pacman_one_ghost": (pacman_v0, {"num_ghosts": 1}),
}


@pytest.fixture(params=list(TASKS))
def task(request: pytest.FixtureRequest) -> types.SimpleNamespace:
    """
    A task as its module looks to ``pettingzoo.test``: ``env`` and ``parallel_env``, with the case's keyword
    arguments bound (``max_cycles_test`` takes a module, so that it can call both with ``max_cycles``).
    """
    module, kwargs = TASKS[request.param]
    return types.SimpleNamespace(
        env=functools.partial(module.env, **kwargs),
        parallel_env=functools.partial(module.parallel_env, **kwargs),
    )


def test_api(task):
    api_test(task.env())


def test_parallel_api(task):
    parallel_api_test(task.parallel_env())


def test_seed(task):
    seed_test(task.env)


def test_parallel_seed(task):
    parallel_seed_test(task.parallel_env)


def test_max_cycles(task):
    max_cycles_test(task)


def test_render(task):
    render_test(task.env)


def test_state(task):
    state_test(task.env(), task.parallel_env())
