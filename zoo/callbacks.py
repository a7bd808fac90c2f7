"""Callbacks of the zoo: evaluations of routed policies (the NSR transfer methods), of their team alone, a log of
their routing, and evaluations that feed an Optuna pruner."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import optuna
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.vec_env import VecEnv

from wrappers.info_keys import TEAM


#: The folder of a run's team-alone evaluations, beside the routed ones (``team_alone/evaluations.npz``).
TEAM_ALONE = "team_alone"
#: What ``-optimize`` maximises, and what an NSR learner is evaluated as: its team without the router (what a
#: user deploys without the experts), or the policy it trains, under its router.
OBJECTIVES = ("team_alone", "routed")


def configure_eval_env(model, eval_env: VecEnv, team_alone: bool = False) -> None:
    """
    Make ``eval_env`` play the policy the model plays: a model with ``configure_router`` (NSR-VFT) gives the
    eval env's :class:`wrappers.NSRRouter` instances its NSR networks, ``tau`` and rule, and, once the NSR
    networks are fitted, switches them to ``"route"`` mode; with ``team_alone``, to ``"team"`` mode instead, so
    that every action is the team's. Other models leave the eval env as it is (DVFT's routers stay in their
    default ``"team"`` mode: the team's actions pass through).
    """
    configure = getattr(model, "configure_router", None)
    if configure is not None:
        configure(eval_env)
        if team_alone:
            eval_env.env_method("set_mode", TEAM)


class RoutedEvalCallback(EvalCallback):
    """:class:`EvalCallback` that prepares the eval env with :func:`configure_eval_env` before each evaluation
    (``team_alone`` is passed on)."""

    def __init__(self, *args, team_alone: bool = False, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.team_alone = team_alone

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            configure_eval_env(self.model, self.eval_env, self.team_alone)
        return super()._on_step()


class TeamAloneKeys:
    """The model's logger with the evaluation's keys renamed ``eval/team_alone_*``, so that the routed and the
    team-alone evaluations of one run reach TensorBoard side by side."""

    def __init__(self, logger) -> None:
        self._logger = logger

    def record(self, key: str, value, exclude=None) -> None:
        self._logger.record(key.replace("eval/", "eval/team_alone_", 1), value, exclude)

    def __getattr__(self, name: str):
        return getattr(self._logger, name)


class TeamAloneEvalCallback(RoutedEvalCallback):
    """
    :class:`EvalCallback` of the team on its own: before each evaluation the eval env's routers get the model's
    NSR networks as in :class:`RoutedEvalCallback`, and are then switched to ``"team"`` mode, so that every
    action is the team's (what a user who deploys the team without its experts gets). Logged as
    ``eval/team_alone_mean_reward`` (and ``_mean_ep_length``); with ``verbose``, one line per evaluation.
    """

    def __init__(self, *args, verbose: int = 0, **kwargs) -> None:
        super().__init__(*args, team_alone=True, verbose=0, **kwargs)
        self.says = verbose > 0

    @property
    def logger(self) -> TeamAloneKeys:
        return TeamAloneKeys(self.model.logger)

    def _on_step(self) -> bool:
        evaluates = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        result = super()._on_step()
        if evaluates and self.says:
            print(f"Team alone (router off), num_timesteps={self.num_timesteps}: mean episode_reward={self.last_mean_reward:.2f}")
        return result


class RoutingLogCallback(BaseCallback):
    """
    The routing of an NSR-VFT learner over training: every ``log_freq`` calls (the evaluations' rhythm), the env
    steps, the fraction of the agents' steps the experts took since the last row (NaN in the NSR phase), and tau
    now, saved to ``log_path`` (an ``.npz`` of ``timesteps``, ``routed_fraction`` and ``nsr_tau``) as it goes.
    """

    def __init__(self, log_path: str | Path, log_freq: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.log_path, self.log_freq = Path(log_path), log_freq
        self.rows: list[tuple[int, float, float]] = []

    def _on_training_start(self) -> None:
        self._counted = (self.model.routed_agent_steps, self.model.learning_agent_steps)

    def _on_step(self) -> bool:
        if self.n_calls % self.log_freq == 0:
            routed, steps = self.model.routed_agent_steps, self.model.learning_agent_steps
            new_routed, new_steps = routed - self._counted[0], steps - self._counted[1]
            self._counted = (routed, steps)
            self.rows.append((self.num_timesteps, new_routed / new_steps if new_steps else math.nan, self.model.current_nsr_tau))
            timesteps, fractions, taus = map(np.array, zip(*self.rows))
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            np.savez(self.log_path, timesteps=timesteps, routed_fraction=fractions, nsr_tau=taus)
        return True


class TrialEvalCallback(RoutedEvalCallback):
    """
    Evaluate every ``eval_freq`` calls (an NSR learner's team alone with ``team_alone``), report the mean return
    to the trial and stop training when the pruner says so, or when the return or the network's parameters
    became NaN (``is_pruned``, ``is_nan``).
    """

    def __init__(
        self,
        eval_env: VecEnv,
        trial: optuna.Trial,
        n_eval_episodes: int = 5,
        eval_freq: int = 10_000,
        deterministic: bool = True,
        verbose: int = 0,
        team_alone: bool = False,
    ) -> None:
        super().__init__(eval_env, n_eval_episodes=n_eval_episodes, eval_freq=eval_freq, deterministic=deterministic,
                         verbose=verbose, team_alone=team_alone)  # fmt: skip
        self.trial = trial
        self.eval_idx = 0
        self.is_pruned = False
        self.is_nan = False

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            if any(th.isnan(p).any() for p in self.model.policy.parameters()):
                self.is_nan = True
                return False
            super()._on_step()
            if math.isnan(self.last_mean_reward):
                self.is_nan = True
                return False
            self.eval_idx += 1
            self.trial.report(self.last_mean_reward, self.eval_idx)
            if self.trial.should_prune():
                self.is_pruned = True
                return False
        return True
