"""What the commands that run learners share: a learner built from its shipped yaml entry without the CLI, the
one episode loop (and a plain env seen as a VecEnv by a model's router), and the process pool that trains many
learners."""

from __future__ import annotations

import inspect
import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

from zoo.hyperparams import read_entry
from zoo.registry import ALGOS

Job = TypeVar("Job")
Result = TypeVar("Result")

#: Seed offset of evaluation envs, as in ``zoo.train``: they never replay the training episodes.
EVAL_SEED_OFFSET = 10_000


@dataclass
class ShippedRun:
    """
    :param model: the algorithm, built on its training envs
    :param n_timesteps: the entry's budget
    :param n_envs: the entry's number of training envs
    :param make_env: ``(n_envs, seed, **env_kwargs) -> VecEnv`` with the entry's env kwargs and wrapper, for
        evaluation envs that see what the model's envs see
    """

    model: BaseAlgorithm
    n_timesteps: int
    n_envs: int
    make_env: Any

    def make_eval_env(self, seed: int, **env_kwargs: Any) -> VecEnv:
        """One env seeded away from the training envs."""
        return self.make_env(1, seed + EVAL_SEED_OFFSET, **env_kwargs)


def shipped_run(algo: str, env_id: str, seed: int, overrides: dict[str, Any] | None = None) -> ShippedRun:
    """
    ``env_id``'s entry of ``hyperparams/<algo>.yml``, as ``zoo.train`` would build it.

    :param overrides: constructor arguments to replace; keys the algorithm does not take are left out, so one
        set of overrides can serve several algorithms (``nsr_steps`` means nothing to VDN); ``n_timesteps``
        replaces the budget, ``env_wrapper`` and ``env_kwargs`` the entry's
    """
    algo_class = ALGOS[algo].algo_class
    overrides = dict(overrides or {})
    n_timesteps = overrides.pop("n_timesteps", None)
    accepted = inspect.signature(algo_class).parameters
    entry = read_entry(algo, algo_class, env_id, {key: value for key, value in overrides.items()
                                                  if key in accepted or key in ("env_wrapper", "env_kwargs")})  # fmt: skip
    n_timesteps = int(entry.n_timesteps if n_timesteps is None else n_timesteps)

    def make_env(n_envs: int, env_seed: int, **env_kwargs: Any) -> VecEnv:
        return make_vec_env(env_id, n_envs=n_envs, seed=env_seed, wrapper_class=entry.env_wrapper,
                            env_kwargs={**entry.env_kwargs, **env_kwargs})  # fmt: skip

    n_envs = entry.n_envs
    model = algo_class(env=make_env(n_envs, seed), seed=seed, **entry.arguments)
    return ShippedRun(model, n_timesteps, n_envs, make_env)


def team_returns(env_id: str, team: str = "random", n_episodes: int = 100, action_seed: int = 0) -> np.ndarray:
    """
    The returns of a fixed team on episodes seeded 0, 1, ...: ``"random"`` (uniform joint actions, seeded by
    ``action_seed``) or ``"experts"`` (every agent its shipped expert's greedy action: what routing every step
    gives).
    """
    import sb3_nsr  # noqa: F401  registers the ids
    from sb3_nsr.transfer import expert_router
    from wrappers.info_keys import EXPERTS

    env = gym.make(env_id)
    if team == "experts":
        env = expert_router(env)
        env.set_mode(EXPERTS, expert_probability=1.0)
    env.action_space.seed(action_seed)
    return np.array([sum(play_episode(env, lambda _: env.action_space.sample(), seed).rewards) for seed in range(n_episodes)])


@dataclass
class Episode:
    """One episode as :func:`play_episode` played it: the reset's info, the reward and the info of every step, and
    how it ended."""

    reset_info: dict[str, Any]
    rewards: list[float]
    infos: list[dict[str, Any]]
    terminated: bool
    truncated: bool

    @property
    def last_info(self) -> dict[str, Any]:
        return self.infos[-1] if self.infos else {}

    @property
    def ended(self) -> bool:
        """Whether the env ended it (not ``max_steps``)."""
        return self.terminated or self.truncated


def play_episode(env: gym.Env, act: Callable[[Any], Any], seed: int | None = None, max_steps: int | None = None,
                 watch: Callable[[gym.Env], None] | None = None) -> Episode:  # fmt: skip
    """
    Reset ``env`` with ``seed`` and step it with ``act(observation)`` until the episode ends, or for at most
    ``max_steps`` steps.

    :param watch: called with ``env`` after the reset and after every step (to render a frame)
    """
    obs, reset_info = env.reset(seed=seed)
    rewards, infos, terminated, truncated = [], [], False, False
    if watch is not None:
        watch(env)
    while not (terminated or truncated) and (max_steps is None or len(rewards) < max_steps):
        obs, reward, terminated, truncated, info = env.step(act(obs))
        rewards.append(float(reward))
        infos.append(info)
        if watch is not None:
            watch(env)
    return Episode(reset_info, rewards, infos, terminated, truncated)


class EnvMethods:
    """A Gymnasium env seen through the one ``VecEnv`` method a model's ``configure_router`` calls, so that a
    model routes a plain env too."""

    def __init__(self, env: Any) -> None:
        self.env = env

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        return [self.env.get_wrapper_attr(method_name)(*method_args, **method_kwargs)]


#: What the job processes of :func:`in_fresh_processes` start with: the third-party packages every job imports.
PRELOADED = ("numpy", "torch", "gymnasium", "pettingzoo", "stable_baselines3")


def _one_torch_thread() -> None:
    import torch as th

    th.set_num_threads(1)


def in_fresh_processes(function: Callable[[Job], Result], jobs: Iterable[Job], workers: int) -> Iterator[Result]:
    """
    ``function`` of every job, ``workers`` at a time, each in a fresh process of one torch thread (a process per
    job: no run inherits another's state); results as the jobs end, in any order.

    Each process is forked from a server that has imported only third-party packages (:data:`PRELOADED`), not a
    module of this project nor anything a job did: a job starts as in a fresh interpreter, less the second or two
    of importing torch.

    :param function: a module-level function (it is pickled to the workers)
    """
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(PRELOADED))
    with context.Pool(workers, initializer=_one_torch_thread, maxtasksperchild=1) as pool:
        yield from pool.imap_unordered(function, jobs)
