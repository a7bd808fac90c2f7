"""Callbacks of the zoo: evaluations that feed an Optuna pruner."""

from __future__ import annotations

import math

import optuna
import torch as th
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.vec_env import VecEnv


class TrialEvalCallback(EvalCallback):
    """
    Evaluate every ``eval_freq`` calls, report the mean return to the trial and stop training when the pruner
    says so, or when the return or the network's parameters became NaN (``is_pruned``, ``is_nan``).
    """

    def __init__(
        self,
        eval_env: VecEnv,
        trial: optuna.Trial,
        n_eval_episodes: int = 5,
        eval_freq: int = 10_000,
        deterministic: bool = True,
        verbose: int = 0,
    ) -> None:
        super().__init__(eval_env, n_eval_episodes=n_eval_episodes, eval_freq=eval_freq, deterministic=deterministic, verbose=verbose)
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
