"""
One place to declare a team task: :func:`register_team_task`.

A team task is a cooperative PettingZoo ``ParallelEnv`` whose agents learn together, each starting from the
expert of its own single-agent source task (the paper's ``M_i``). Declaring one registers its Gymnasium ids and
tells every part of the library what it needs: :func:`sb3_nsr.load_experts` and the router which expert each
agent reads, ``zoo.train_experts`` which policies to train and in what order, ``measure.steps_to_solve`` and
``zoo.demo`` what a solved episode scores, the NSR learners which reset options their NSR phase uses, and
``zoo.expert_quality`` which hand-written policy to show beside a trained one.
The shipped tasks are declared with this call too (:mod:`sb3_nsr.shipped_tasks`); a module of your own that
calls it reaches every zoo command through ``--gym-packages``::

    from sb3_nsr import register_team_task

    register_team_task(
        "MyTeam-v0",
        my_task.parallel_env,
        sources={"agent_0": "MySource-v0", "agent_1": "MySource-v0"},
        source_envs={"MySource-v0": functools.partial(my_task.parallel_env, n_agents=1)},
    )
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv

from wrappers import JointEnv, SingleAgentEnv

#: How far below ``solved_return`` a mean return still counts as solved (:attr:`TeamTask.solved_threshold`).
SOLVED_MARGIN = 0.1
#: A factory of a task: keyword arguments (those of ``gym.make``) -> a PettingZoo ``ParallelEnv``.
TaskFactory = Callable[..., ParallelEnv]


@dataclass(frozen=True)
class ViewMeasure:
    """
    A number of an agent's local view that ``zoo.similarity`` profiles the NSR distance ``D`` by, for tasks that
    are not grid worlds (predator-prey: the distance to the prey).

    :param name: what it measures, as a table's header says it
    :param measure: local views, (..., view) -> the number of each, (...)
    :param bins: the edges of the profile's bins (``np.inf`` allowed)
    """

    name: str
    measure: Callable[[np.ndarray], np.ndarray]
    bins: tuple[float, ...]


@dataclass(frozen=True)
class TeamTask:
    """
    What :func:`register_team_task` was told about a team task.

    :param env_id: the team id (the task behind :class:`wrappers.JointEnv`)
    :param parallel_env: the task's factory
    :param sources: each learning agent's source-task id: its expert is the policy trained there
    :param opponents: ids whose trained policies the task's dynamics use (a prey, Pac-Man); they are trained
        before the experts, whose source tasks may use them too
    :param solved_return: the team return of a solved episode, if the task has one
    :param nsr_reset_options: the ``reset`` options of the NSR phase's episodes
    :param scripted_policies: hand-written policies of source or opponent ids (observation -> action)
    :param policy_metrics: per source or opponent id, extra measures of an episode (name -> rewards -> number)
    :param source_kwargs: per agent, the ``gym.make`` keyword arguments of its source task as the agent starts in
        the team task
    :param view_measure: what ``zoo.similarity`` profiles ``D`` by on a task that is not a grid world
    """

    env_id: str
    parallel_env: TaskFactory
    sources: dict[str, str]
    opponents: tuple[str, ...] = ()
    solved_return: float | None = None
    nsr_reset_options: dict[str, Any] = field(default_factory=dict)
    scripted_policies: dict[str, Callable[[Any], int]] = field(default_factory=dict)
    policy_metrics: dict[str, dict[str, Callable[[list[float]], float]]] = field(default_factory=dict)
    source_kwargs: dict[str, dict[str, Any]] = field(default_factory=dict)
    view_measure: ViewMeasure | None = None

    @property
    def solved_threshold(self) -> float | None:
        """The mean return from which an evaluation counts as solved: ``solved_return`` less a margin for the
        rounding of a mean of floats (``StopTrainingOnRewardThreshold``'s ``reward_threshold``)."""
        return None if self.solved_return is None else self.solved_return - SOLVED_MARGIN

    @property
    def source_ids(self) -> tuple[str, ...]:
        """The distinct source ids, in agent order."""
        return tuple(dict.fromkeys(self.sources.values()))


_TEAM_TASKS: dict[str, TeamTask] = {}


def _team_env(parallel_env: TaskFactory, **kwargs: Any) -> JointEnv:
    return JointEnv(parallel_env(**kwargs))


def _source_env(make_env: Callable[..., ParallelEnv | gym.Env], **kwargs: Any) -> gym.Env:
    env = make_env(**kwargs)
    return SingleAgentEnv(env) if isinstance(env, ParallelEnv) else env


def _register(env_id: str, entry_point: Callable[..., gym.Env]) -> None:
    if env_id in gym.registry:
        del gym.registry[env_id]  # a declaration made again (a module reloaded) replaces the old one
    gym.register(env_id, entry_point=entry_point)


def register_team_task(
    env_id: str,
    parallel_env: TaskFactory,
    sources: Mapping[str, str],
    source_envs: Mapping[str, Callable[..., ParallelEnv | gym.Env]] | None = None,
    opponents: Mapping[str, Callable[..., gym.Env]] | None = None,
    solved_return: float | None = None,
    nsr_reset_options: Mapping[str, Any] | None = None,
    scripted_policies: Mapping[str, Callable[[Any], int]] | None = None,
    policy_metrics: Mapping[str, Mapping[str, Callable[[list[float]], float]]] | None = None,
    source_kwargs: Mapping[str, Mapping[str, Any]] | None = None,
    view_measure: ViewMeasure | None = None,
) -> TeamTask:
    """
    Declare a team task and register its Gymnasium ids.

    :param env_id: the team id, registered as ``JointEnv(parallel_env(**kwargs))``; ``gym.make`` keyword
        arguments go to ``parallel_env``
    :param parallel_env: the task's factory. Its ``possible_agents`` are the learners; each agent's
        ``infos[agent]["local_obs"]`` is its local view, of ``local_observation_space(agent)`` (the task contract,
        ``docs/design.md``), and ``state()`` / ``state_space`` give QMIX its global state when the task has them.
        Under ``SubprocVecEnv`` it must pickle: a module-level function, or a ``functools.partial`` of one
    :param sources: for each agent of ``possible_agents``, the id of its source task; agents may share one
    :param source_envs: the source ids to register here: a factory of the one-agent PettingZoo task (seen
        through :class:`wrappers.SingleAgentEnv`, whose observation is the local view) or of a Gymnasium env.
        A source id not given here must already be registered
    :param opponents: ids of the policies the dynamics use, with the factory of the Gymnasium env each is trained
        on (registered here); tasks read them with :func:`sb3_nsr.envs.opponents.shipped_policy`
    :param solved_return: the team return of a solved episode (``measure.steps_to_solve`` stops there)
    :param nsr_reset_options: the ``reset`` options of the NSR phase (for example ``{"random_starts": True}``, so
        that its episodes cover states the experts alone would not reach); an NSR learner's own
        ``nsr_reset_options`` wins
    :param scripted_policies: for source or opponent ids, a hand-written policy that reads the same observation as
        the trained one (observation -> action): the baseline ``zoo.expert_quality`` shows beside it
    :param policy_metrics: for source or opponent ids, measures of an episode besides its success and length, by
        name: a function of the episode's rewards (Pac-Man's pellets), shown by ``zoo.expert_quality``
    :param source_kwargs: for agents of ``sources``, the ``gym.make`` keyword arguments under which their source
        task starts as the agent does in the team task (Pac-Man's ghosts: their own start), where several agents
        share a source; ``zoo.expert_quality`` plays each agent's expert so
    :param view_measure: a number of an agent's local view by which ``zoo.similarity`` profiles the NSR distance
        on a task that is not a grid world (:class:`ViewMeasure`; predator-prey's distance to the prey)
    :return: the declaration, as :func:`team_task` gives it back
    :raises ValueError: ``sources`` names a source id that nobody registered
    """
    for source_id, make_env in (source_envs or {}).items():
        _register(source_id, functools.partial(_source_env, make_env))
    for opponent_id, make_env in (opponents or {}).items():
        _register(opponent_id, make_env)
    unknown = sorted(set(sources.values()) - set(gym.registry))
    if unknown:
        raise ValueError(f"{env_id}: source ids {unknown} are not registered; give them in source_envs")
    for name, given in (("scripted_policies", scripted_policies), ("policy_metrics", policy_metrics)):
        strangers = sorted(set(given or {}) - set(sources.values()) - set(opponents or {}))
        if strangers:
            raise ValueError(f"{env_id}: {name} names {strangers}, neither a source nor an opponent id")
    if strangers := sorted(set(source_kwargs or {}) - set(sources)):
        raise ValueError(f"{env_id}: source_kwargs names {strangers}, not agents of sources")
    _register(env_id, functools.partial(_team_env, parallel_env))
    task = TeamTask(
        env_id,
        parallel_env,
        dict(sources),
        tuple(opponents or ()),
        None if solved_return is None else float(solved_return),
        dict(nsr_reset_options or {}),
        dict(scripted_policies or {}),
        {policy_id: dict(metrics) for policy_id, metrics in (policy_metrics or {}).items()},
        {agent: dict(kwargs) for agent, kwargs in (source_kwargs or {}).items()},
        view_measure,
    )
    _TEAM_TASKS[env_id] = task
    return task


def team_task(env_id: str) -> TeamTask:
    """
    The declaration of a team id.

    :raises ValueError: naming the declared team ids, if ``env_id`` is not one of them
    """
    if env_id not in _TEAM_TASKS:
        raise ValueError(
            f"{env_id!r} is not a declared team task (declared: {', '.join(_TEAM_TASKS)}); declare it with "
            "sb3_nsr.register_team_task, in a module given to the zoo's --gym-packages"
        )
    return _TEAM_TASKS[env_id]


def team_tasks() -> dict[str, TeamTask]:
    """Every declared team task, by team id, in the order declared."""
    return dict(_TEAM_TASKS)


def source_ids() -> tuple[str, ...]:
    """Every source id of a declared team task, in declaration order."""
    return tuple(dict.fromkeys(source for task in _TEAM_TASKS.values() for source in task.source_ids))


def opponent_ids() -> tuple[str, ...]:
    """Every opponent id of a declared team task, in declaration order."""
    return tuple(dict.fromkeys(opponent for task in _TEAM_TASKS.values() for opponent in task.opponents))


def policy_ids(team_ids: list[str] | None = None) -> tuple[str, ...]:
    """
    The ids of the policies these team tasks (by default every declared one) need, in training order: their
    opponents first, since a source task may read an opponent's policy, then their source tasks.

    :raises ValueError: an undeclared team id
    """
    tasks = [team_task(team_id) for team_id in team_ids] if team_ids else list(_TEAM_TASKS.values())
    return tuple(dict.fromkeys([*(o for task in tasks for o in task.opponents), *(s for task in tasks for s in task.source_ids)]))


def scripted_policy(policy_id: str) -> Callable[[Any], int] | None:
    """The hand-written policy a declared team task gives for this source or opponent id (None: none given)."""
    return _declared("scripted_policies", policy_id, None)


def policy_metrics(policy_id: str) -> dict[str, Callable[[list[float]], float]]:
    """The extra measures of an episode a declared team task gives for this source or opponent id (by name)."""
    return _declared("policy_metrics", policy_id, {})


def _declared(what: str, policy_id: str, default: Any) -> Any:
    """What the first declared team task that names ``policy_id`` in its field ``what`` gives for it."""
    return next((getattr(task, what)[policy_id] for task in _TEAM_TASKS.values() if policy_id in getattr(task, what)), default)
