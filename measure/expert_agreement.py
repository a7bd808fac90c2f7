"""How much of a team's own behaviour is its experts', over training: what holds a transfer learner's team at its
experts' level (issue 18, Pac-Man).

    python -m measure.expert_agreement --env PacMan-v0 --learner qmix --seed 0 [--out benchmarks/expert_agreement]
                                   [-n STEPS] [-params k:v ...]
    python -m measure.expert_agreement --env PacMan-v0 --learner nsr_qmix_fraction_imitation_decay --seed 0

``--learner`` is an algorithm (its shipped entry) or a label of ``zoo.benchmark``'s handover suite for that task
(its overrides, as the suite runs it), trained for the suite's budget (or ``-n``; ``-params`` on top). Its envs
run under the task's expert router (``sb3_nsr.transfer.expert_router``: for a plain learner it passes every
action through and only reports what the experts would have done). Every ``budget / 20`` steps the greedy team
plays the suite's evaluation episodes alone (router off), and a row goes to ``OUT/<env>/<learner>/seed_<k>.csv``
as it runs: the steps, the agents' actions in training that the team chose itself since the previous row, the
fraction of them that were their expert's greedy action (:class:`ExpertAgreementCallback`), and
the team alone's mean return.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from zoo.benchmark import N_EVALUATIONS, SUITES, Experiment, plan
from wrappers.info_keys import EXPERT_Q_EXECUTED, EXPERT_VALUES, ROUTED
from zoo.callbacks import TeamAloneEvalCallback
from zoo.registry import ALGOS
from zoo.cli import StoreDict
from zoo.runs import shipped_run

COLUMNS = ("timesteps", "own_actions", "expert_agreement", "team_alone_return")


class ExpertAgreementCallback(BaseCallback):
    """
    How much of a team's own behaviour is its experts': of the agents' actions in training that the team chose
    itself (not routed, the agent's own episode not over; after the NSR phase of an NSR learner, whose experts
    act then), the count and how many were their expert's greedy action. Reads the infos of an env under
    :class:`wrappers.NSRRouter`, which reports what the experts would have done in every mode; a plain learner's
    router passes every action through. :meth:`take` returns the counts since its last call.
    """

    def _on_training_start(self) -> None:
        self.own, self.agreeing = 0, 0

    def _on_step(self) -> bool:
        if getattr(self.model, "nsr_fitted", True):
            for info in self.locals["infos"]:
                own = ~info[ROUTED] & ~np.isnan(info[EXPERT_Q_EXECUTED])
                self.own += int(own.sum())
                self.agreeing += int((own & (info[EXPERT_Q_EXECUTED] >= info[EXPERT_VALUES])).sum())
        return True

    def take(self) -> tuple[int, int]:
        counts, (self.own, self.agreeing) = (self.own, self.agreeing), (0, 0)
        return counts


class AgreementRows(BaseCallback):
    """After each evaluation of its parent: the agreement since the previous one and the team alone's return."""

    def __init__(self, agreement: ExpertAgreementCallback, path: Path) -> None:
        super().__init__()
        self.agreement, self.path = agreement, path

    def _on_training_start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("w", newline="") as f:
            csv.writer(f).writerow(COLUMNS)

    def _on_step(self) -> bool:
        own, agreeing = self.agreement.take()
        row = (self.num_timesteps, own, round(agreeing / own, 4) if own else math.nan, self.parent.last_mean_reward)
        with self.path.open("a", newline="") as f:
            csv.writer(f).writerow(row)
        return True


def handover_experiment(env_id: str) -> Experiment | None:
    return next((e for e in SUITES["handover"] if e.env_id == env_id), None)


def run(env_id: str, learner: str, seed: int, out: Path, n_timesteps: int | None = None, params: dict | None = None) -> Path:
    """Train one seed, writing its rows as it goes; the CSV's path."""
    import torch as th

    th.set_num_threads(1)
    experiment = handover_experiment(env_id)
    if learner in experiment.variants:
        (job,) = plan((experiment,), 1, "full", out, labels=[learner])
        algo, overrides = job.algo, job.overrides
    else:
        algo, overrides = learner, {"n_timesteps": experiment.n_timesteps}
    overrides = {**overrides, **(params or {}), "env_wrapper": "sb3_nsr.transfer.expert_router"}
    if n_timesteps:
        overrides["n_timesteps"] = n_timesteps
    shipped = shipped_run(algo, env_id, seed, overrides)
    path = out / env_id / learner / f"seed_{seed}.csv"
    agreement = ExpertAgreementCallback()
    evaluation = TeamAloneEvalCallback(shipped.make_eval_env(seed), n_eval_episodes=experiment.n_eval_episodes,
                                       eval_freq=max(shipped.n_timesteps // N_EVALUATIONS // shipped.n_envs, 1),
                                       callback_after_eval=AgreementRows(agreement, path), verbose=0)  # fmt: skip
    shipped.model.learn(shipped.n_timesteps, callback=[agreement, evaluation])
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", required=True, help="a task of the handover suite, e.g. PacMan-v0")
    parser.add_argument("--learner", required=True, help="an algorithm, or a handover label for that task")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks") / "expert_agreement")
    parser.add_argument("-n", "--n-timesteps", type=int, default=None, help="the budget (default the suite's)")
    parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default={}, help="overrides k:v")
    args = parser.parse_args(argv)
    experiment = handover_experiment(args.env)
    if experiment is None:
        parser.error(f"no handover experiment on {args.env}; they are on {sorted({e.env_id for e in SUITES['handover']})}")
    if args.learner not in experiment.variants and args.learner not in ALGOS:
        parser.error(f"unknown learner {args.learner!r}: an algorithm or one of {sorted(experiment.variants)}")
    print(run(args.env, args.learner, args.seed, args.out, args.n_timesteps, args.hyperparams))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
