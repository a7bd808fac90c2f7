"""Train (or tune with Optuna) an algorithm of the registry on one of our envs, the rl-baselines3-zoo way.

    python -m zoo.train --algo vdn --env GridWorldMap1-v0 -n 50000 --eval-freq 5000
    python -m zoo.train --algo qmix --env GridWorldMap1-v0 -optimize --n-trials 20 -n 20000

The NSR learners are evaluated twice: under their router (``evaluations.npz``) and as their team alone, router
off (``team_alone/evaluations.npz``, TensorBoard's ``eval/team_alone_mean_reward``).
"""

from __future__ import annotations

import argparse
import sys

from sb3_nsr.envs.opponents import use_expert_dir
from zoo.callbacks import OBJECTIVES
from zoo.cli import Parser, StoreDict, exit_status
from zoo.hyperparams import UsageError
from zoo.user_tasks import add_task_arguments, import_task_modules


def get_parser() -> argparse.ArgumentParser:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add = parser.add_argument
    add("--algo", required=True, help="algorithm of zoo.registry.ALGOS (dqn, vdn, qmix, ...)")
    add("--env", required=True, help="environment id (team ids for vdn/qmix, source ids for dqn)")
    add("-n", "--n-timesteps", type=int, default=-1, help="overrides n_timesteps of the yaml entry")
    add("-f", "--log-folder", default="logs", help="log folder")
    add("--seed", type=int, default=-1, help="random seed (-1: drawn at random)")
    add("--eval-freq", type=int, default=25000, help="evaluate every n steps (-1: never)")
    add("--eval-episodes", type=int, default=5, help="episodes per evaluation")
    add("--n-eval-envs", type=int, default=1, help="number of envs for evaluation")
    add("--save-freq", type=int, default=-1, help="save a checkpoint every n steps (-1: never)")
    add("--save-replay-buffer", action="store_true", default=False, help="save the replay buffer too")
    add("-i", "--trained-agent", default="", help="model zip to continue training from")
    add("--vec-env", choices=["dummy", "subproc"], default="dummy", help="VecEnv type")
    add("--device", default="auto", help="PyTorch device (cpu, cuda, auto)")
    add("--num-threads", type=int, default=1, help="torch threads per process")
    add("-P", "--progress", action="store_true", default=False, help="show a progress bar (tqdm and rich)")
    add("-tb", "--tensorboard-log", default="", help="tensorboard log dir")
    add("-params", "--hyperparams", nargs="+", action=StoreDict, help="override hyperparameters (k:v ...)")
    add("--env-kwargs", nargs="+", action=StoreDict, help="keyword arguments of gym.make (k:v ...)")
    add("-conf", "--conf-file", default=None, help="yaml file instead of hyperparams/<algo>.yml")
    add("--expert-dir", default=None, help="folder of the experts and opponents (default: the shipped sb3_nsr/pretrained)")
    add_task_arguments(parser)
    add("-optimize", "--optimize-hyperparameters", action="store_true", default=False, help="tune with Optuna")
    add("--n-trials", type=int, default=500, help="Optuna trials of this worker")
    add("--max-total-trials", type=int, default=None, help="stop when the study holds this many trials (all workers)")
    add("--n-jobs", type=int, default=1, help="parallel trials in this process (threads)")
    add("--sampler", choices=["random", "tpe"], default="tpe", help="Optuna sampler")
    add("--pruner", choices=["median", "halving", "none"], default="median", help="Optuna pruner")
    add("--n-startup-trials", type=int, default=10, help="trials before the sampler and pruner start working")
    add("--n-evaluations", type=int, default=20, help="evaluations per trial (reported to the pruner)")
    add("--objective", choices=OBJECTIVES, default="team_alone", help="what a trial of an NSR learner maximises: "
        "its team alone, router off (what is deployed without the experts), or the routed policy it trains")
    add("--storage", default=None, help="Optuna storage: a URL (postgresql+psycopg://, sqlite:///), a journal file "
        "in an existing folder, or 'memory' (default: a journal file in the report folder)")
    add("--study-name", default=None, help="study name (default <algo>_<env>)")
    add("--heartbeat-interval", type=int, default=60, help="seconds between a running trial's heartbeats (0: none)")
    add("--grace-period", type=int, default=None, help="seconds without a heartbeat before a trial is failed and "
        "retried (default: twice the interval)")
    add("--max-retry", type=int, default=3, help="how many times a dead worker's trial is retried")
    add("-v", "--verbose", type=int, default=1, help="verbosity (0: none, 1: training info)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = get_parser().parse_args(argv)
    import torch as th

    th.set_num_threads(args.num_threads)
    if args.expert_dir:
        # An environment variable reaches the tasks built in SubprocVecEnv workers too.
        use_expert_dir(args.expert_dir)
    return exit_status(lambda: run(args), UsageError)


def run(args: argparse.Namespace) -> None:
    """Import the user's tasks, check everything, then train or optimise."""
    for line in import_task_modules(args.gym_packages, args.layout):
        if args.verbose > 0:
            print(line)
    from zoo.exp_manager import ExperimentManager

    if args.n_evaluations < 1 or args.n_eval_envs < 1 or args.eval_episodes < 1:
        raise UsageError("--n-evaluations, --n-eval-envs and --eval-episodes must be at least 1")
    if args.heartbeat_interval < 0 or args.max_retry < 0:
        raise UsageError("--heartbeat-interval and --max-retry must be at least 0")
    if args.grace_period is not None and args.grace_period <= args.heartbeat_interval:
        raise UsageError("--grace-period must be longer than --heartbeat-interval")
    manager = ExperimentManager(args)
    manager.setup()
    if args.optimize_hyperparameters:
        manager.optimize()
    else:
        manager.train()


if __name__ == "__main__":
    sys.exit(main())
