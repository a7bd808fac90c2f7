"""One experiment: hyperparameters, envs, model, callbacks and the run folder, for training and for Optuna.

Everything the user gave is checked in :meth:`ExperimentManager.setup`, before anything is written; a problem
there raises :class:`zoo.hyperparams.UsageError`.
"""

from __future__ import annotations

import argparse
import csv
import functools
import re
import shlex
import sys
import warnings
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import optuna
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from sb3_nsr.registration import policy_ids
from zoo import hyperparams as hp
from zoo.callbacks import TEAM_ALONE, RoutedEvalCallback, TeamAloneEvalCallback, TrialEvalCallback
from zoo.hyperparams import UsageError
from zoo.hyperparams_opt import merge
from zoo.registry import ALGOS, AlgoEntry
from zoo.runs import EVAL_SEED_OFFSET
from zoo.study_storage import check_storage, describe_url, open_storage
from zoo.user_tasks import import_task_modules


def make_env(env_id: str, gym_packages: tuple[str, ...] = (), layouts: tuple[str, ...] = (), **kwargs: Any) -> gym.Env:
    """
    Env factory for ``make_vec_env``. A fresh ``SubprocVecEnv`` worker knows no id yet: it imports ``sb3_nsr``
    and the command's ``--gym-packages`` and ``--layout`` first.
    """
    import_task_modules(list(gym_packages), list(layouts))
    return gym.make(env_id, **kwargs)


def check_env_id(env_id: str) -> None:
    import sb3_nsr

    if env_id not in gym.registry:
        ours = [*sb3_nsr.team_tasks(), *policy_ids()]
        raise UsageError(f"unknown env {env_id!r} (ours: {', '.join(ours)}; --gym-packages or --layout add yours)")


def get_algo(name: str) -> AlgoEntry:
    if name not in ALGOS:
        raise UsageError(f"unknown algo {name!r} (known: {', '.join(sorted(ALGOS))})")
    return ALGOS[name]


def replay_buffer_beside(model_path: Path) -> Path | None:
    """The zoo's habit: ``replay_buffer.pkl`` beside a final model, ``rl_model_replay_buffer_<n>_steps.pkl`` beside a checkpoint."""
    match = re.fullmatch(r"(.*)_(\d+)_steps", model_path.stem)
    names = [f"{match[1]}_replay_buffer_{match[2]}_steps.pkl"] if match else []
    for candidate in [model_path.parent / name for name in [*names, "replay_buffer.pkl"]]:
        if candidate.is_file():
            return candidate
    return None


def next_run_folder(parent: Path, env_id: str) -> Path:
    """``parent/<env>_<n>`` with ``n`` one more than the largest existing id; created here, never reused."""
    parent.mkdir(parents=True, exist_ok=True)
    ids = [int(m[1]) for p in parent.iterdir() if (m := re.fullmatch(re.escape(env_id) + r"_(\d+)", p.name))]
    run_id = max(ids, default=0) + 1
    while True:
        path = parent / f"{env_id}_{run_id}"
        try:
            path.mkdir()
            return path
        except FileExistsError:
            run_id += 1


class ExperimentManager:
    """Builds and runs one ``zoo.train`` command (see ``python -m zoo.train -h`` for ``args``)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.algo, self.env_id = args.algo, args.env
        self.log_folder = Path(args.log_folder)
        self.entry: AlgoEntry
        self.saved_hyperparams: dict[str, Any] = {}
        self.hyperparams: dict[str, Any] = {}
        self.replay_buffer_path: Path | None = None

    # ------------------------------------------------------------------------------------------- checks
    def setup(self) -> None:
        """Read and check everything; writes nothing. Loads ``-i`` (model and replay buffer) to check it."""
        args = self.args
        self.entry = get_algo(self.algo)
        check_env_id(self.env_id)
        if args.optimize_hyperparameters:
            check_storage(args.storage)
        entry = hp.read_entry(self.algo, self.entry.algo_class, self.env_id, args.hyperparams, args.conf_file)
        self.saved_hyperparams, self.hyperparams, self.n_envs = entry.saved, entry.arguments, entry.n_envs
        self.n_timesteps = args.n_timesteps if args.n_timesteps > 0 else entry.n_timesteps
        self.saved_hyperparams["n_timesteps"] = self.n_timesteps  # config.yml holds what the run used
        if self.n_timesteps < 1:
            source = args.conf_file or hp.hyperparams_file(self.algo)
            raise UsageError(f"no n_timesteps: pass -n or set n_timesteps in {source}")
        self.env_kwargs = {**entry.env_kwargs, **(args.env_kwargs or {})}
        self.env_wrapper = entry.env_wrapper
        if args.seed < 0:
            args.seed = int(np.random.randint(2**31 - 1))
        self.seed = args.seed

        if args.tensorboard_log:
            try:
                import tensorboard  # noqa: F401
            except ImportError:
                raise UsageError("-tb needs tensorboard (pip install tensorboard)") from None
        env = self._probe_env()
        try:
            self.entry.check_spaces(env.observation_space, env.action_space)
        except ValueError as exc:
            env.close()
            raise UsageError(f"{self.algo} cannot take {self.env_id}: {exc}") from None
        # As many envs as the run will have: a learner's checks may depend on n_envs (NSR-VFT's team envs).
        probe = DummyVecEnv([lambda: env] + [self._probe_env for _ in range(self.n_envs - 1)])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                if args.trained_agent:
                    self._load(Path(args.trained_agent), probe, verbose=0)
                else:
                    self._new_model(probe, verbose=0)
            finally:
                probe.close()

    def _probe_env(self) -> gym.Env:
        try:
            return self.env_wrapper(self._make_env(**self.env_kwargs))
        except Exception as exc:  # a bad env_kwargs key or value, a wrapper that refuses the env
            raise UsageError(f"cannot make {self.env_id} with env_kwargs {self.env_kwargs}: {exc}") from None

    @property
    def _make_env(self) -> functools.partial:
        """The env factory, picklable for ``SubprocVecEnv`` workers (they import the user's tasks first)."""
        return functools.partial(make_env, self.env_id, tuple(self.args.gym_packages), tuple(map(str, self.args.layout)))

    def _model_kwargs(self, **overrides: Any) -> dict[str, Any]:
        tensorboard_log = str(Path(self.args.tensorboard_log) / self.env_id) if self.args.tensorboard_log else None
        return {"seed": self.seed, "verbose": self.args.verbose, "device": self.args.device,
                "tensorboard_log": tensorboard_log, **self.hyperparams, **overrides}  # fmt: skip

    def _new_model(self, env: VecEnv, **overrides: Any) -> BaseAlgorithm:
        try:
            return self.entry.algo_class(env=env, **self._model_kwargs(**overrides))
        except (ValueError, TypeError, AssertionError, KeyError) as exc:
            raise UsageError(f"{self.algo} refuses these hyperparameters on {self.env_id}: {exc}") from None

    def _load(self, path: Path, env: VecEnv, **overrides: Any) -> BaseAlgorithm:
        if not path.is_file():
            raise UsageError(f"trained agent {str(path)!r} not found")
        if not zipfile.is_zipfile(path):
            raise UsageError(f"trained agent {str(path)!r} is not a model zip file")
        kwargs = {k: v for k, v in self._model_kwargs(**overrides).items() if k not in ("policy", "policy_kwargs")}
        try:
            model = self.entry.algo_class.load(path, env=env, **kwargs)
        except ValueError as exc:  # SB3's check of the spaces, or differing policy_kwargs
            raise UsageError(f"cannot continue {str(path)!r} on {self.env_id}: {exc}") from None
        except Exception as exc:  # a zip that is not an SB3 model
            raise UsageError(f"cannot load {str(path)!r} as a {self.algo} model: {type(exc).__name__}: {exc}") from None
        aliases = getattr(self.entry.algo_class, "policy_aliases", {})
        if aliases and model.policy_class not in aliases.values():
            raise UsageError(f"{str(path)!r} holds a {model.policy_class.__qualname__} policy, not a {self.algo} model")
        buffer_path = replay_buffer_beside(path)
        if buffer_path is not None and hasattr(model, "load_replay_buffer"):
            try:
                model.load_replay_buffer(buffer_path)
            except Exception as exc:
                raise UsageError(f"cannot load the replay buffer {str(buffer_path)!r}: {exc}") from None
            if model.replay_buffer.n_envs != self.n_envs:
                raise UsageError(
                    f"the replay buffer {str(buffer_path)!r} holds {model.replay_buffer.n_envs} envs, this run "
                    f"has n_envs={self.n_envs}; pass -params n_envs:{model.replay_buffer.n_envs}"
                )
            self.replay_buffer_path = buffer_path
        return model

    # ------------------------------------------------------------------------------------------- envs
    def create_envs(self, n_envs: int, monitor_dir: Path | None = None, eval_env: bool = False) -> VecEnv:
        subproc = self.args.vec_env == "subproc" and n_envs > 1
        return make_vec_env(
            self._make_env,
            n_envs=n_envs,
            seed=self.seed + (EVAL_SEED_OFFSET if eval_env else 0),
            monitor_dir=None if monitor_dir is None else str(monitor_dir),
            wrapper_class=self.env_wrapper,
            env_kwargs=self.env_kwargs,
            vec_env_cls=SubprocVecEnv if subproc else DummyVecEnv,
        )

    # ------------------------------------------------------------------------------------------- training
    def create_log_folder(self) -> Path:
        """``logs/<algo>/<env>_<n>/`` with ``command.txt`` and ``<env>/config.yml``, ``<env>/args.yml``."""
        self.save_path = next_run_folder(self.log_folder / self.algo, self.env_id)
        params_path = self.save_path / self.env_id
        params_path.mkdir()
        (self.save_path / "command.txt").write_text(shlex.join(sys.orig_argv) + "\n")
        with open(params_path / "config.yml", "w") as f:
            yaml.safe_dump(hp.yaml_ready(dict(sorted(self.saved_hyperparams.items()))), f, sort_keys=False)
        with open(params_path / "args.yml", "w") as f:
            yaml.safe_dump(hp.yaml_ready(dict(sorted(vars(self.args).items()))), f, sort_keys=False)
        return self.save_path

    def train(self) -> BaseAlgorithm:
        args = self.args
        save_path = self.create_log_folder()
        print(f"Log path: {save_path}")
        env = self.create_envs(self.n_envs, monitor_dir=save_path)
        if args.trained_agent:  # checked by setup(); loaded again on the run's envs (their n_envs)
            model, resume = self._load(Path(args.trained_agent), env), True
            if self.replay_buffer_path:
                print(f"Loaded the replay buffer {self.replay_buffer_path}")
        else:
            model, resume = self._new_model(env), False
        callbacks: list[BaseCallback] = []
        if args.save_freq > 0:
            callbacks.append(CheckpointCallback(
                save_freq=max(args.save_freq // self.n_envs, 1), save_path=str(save_path), name_prefix="rl_model",
                save_replay_buffer=args.save_replay_buffer, verbose=args.verbose,
            ))  # fmt: skip
        if args.eval_freq > 0:
            eval_env = self.create_envs(args.n_eval_envs, eval_env=True)
            # NSR models: the eval env's routers get the model's NSR networks and route mode before each evaluation.
            eval_freq = max(args.eval_freq // self.n_envs, 1)
            callbacks.append(RoutedEvalCallback(
                eval_env, n_eval_episodes=args.eval_episodes, eval_freq=eval_freq,
                best_model_save_path=str(save_path), log_path=str(save_path), deterministic=True, verbose=args.verbose,
            ))  # fmt: skip
            if hasattr(model, "configure_router"):  # NSR-VFT: also what a user deploys, the team without its experts
                team_eval_env = self.create_envs(args.n_eval_envs, eval_env=True)
                callbacks.append(TeamAloneEvalCallback(
                    team_eval_env, n_eval_episodes=args.eval_episodes, eval_freq=eval_freq,
                    best_model_save_path=str(save_path / TEAM_ALONE), log_path=str(save_path / TEAM_ALONE),
                    deterministic=True, verbose=args.verbose,
                ))  # fmt: skip
        remaining = self.n_timesteps - model.num_timesteps if resume else self.n_timesteps
        if resume:
            print(f"Continuing {args.trained_agent} from step {model.num_timesteps}: {max(remaining, 0)} steps to go")
        try:
            model.learn(max(remaining, 0), callback=callbacks, progress_bar=args.progress, reset_num_timesteps=not resume)
        except KeyboardInterrupt:
            pass
        finally:
            print(f"Saving to {save_path}")
            model.save(save_path / self.env_id)
            if args.save_replay_buffer and hasattr(model, "save_replay_buffer"):
                model.save_replay_buffer(save_path / "replay_buffer.pkl")
            for opened in [env, *(c.eval_env for c in callbacks if isinstance(c, RoutedEvalCallback))]:
                opened.close()
        return model

    # ------------------------------------------------------------------------------------------- optuna
    def study_paths(self) -> tuple[str, Path]:
        """The study name and the report folder (which holds the default journal file)."""
        study_name = self.args.study_name or f"{self.algo}_{self.env_id}"
        return study_name, self.log_folder / self.algo / f"report_{self.env_id}_{study_name}"

    def objective(self, trial: optuna.Trial) -> float:
        """Train with sampled hyperparameters; a crash or a NaN makes the trial pruned, so the study goes on."""
        args, envs = self.args, []
        try:
            sampled = self.entry.sampler(trial)
            trial.set_user_attr("hyperparams", sampled)
            hyperparams = hp.preprocess(merge(self._base_entry(), sampled), self.entry.algo_class, self.algo, "sampler")
            n_envs = hyperparams.pop("n_envs", 1)
            for key in ("n_timesteps", "env_kwargs", "env_wrapper"):
                hyperparams.pop(key, None)
            envs = [self.create_envs(n_envs), self.create_envs(args.n_eval_envs, eval_env=True)]
            eval_freq = max(self.n_timesteps // args.n_evaluations // n_envs, 1)
            callback = TrialEvalCallback(envs[1], trial, n_eval_episodes=args.eval_episodes, eval_freq=eval_freq,
                                         team_alone=args.objective == "team_alone")  # fmt: skip
            kwargs = {**self._model_kwargs(verbose=0, seed=self.seed + trial.number), **hyperparams}
            model = self.entry.algo_class(env=envs[0], **kwargs)
            model.learn(self.n_timesteps, callback=callback)
        except optuna.TrialPruned:
            raise
        except Exception as exc:  # a sampled combination the algorithm refuses, a crash
            print(f"Trial {trial.number} failed ({type(exc).__name__}: {exc}), counted as pruned", file=sys.stderr)
            raise optuna.TrialPruned() from None
        finally:
            for env in envs:
                env.close()
        if callback.is_nan:
            print(f"Trial {trial.number}: NaN return or parameters, counted as pruned", file=sys.stderr)
            raise optuna.TrialPruned()
        if callback.is_pruned:
            raise optuna.TrialPruned()
        return float(callback.last_mean_reward)

    def _base_entry(self) -> dict[str, Any]:
        """The entry (yaml and -params) with ``policy_kwargs`` as a mapping, for the sampled values to merge into."""
        return {**self.saved_hyperparams, "policy_kwargs": hp.parse_policy_kwargs(self.saved_hyperparams.get("policy_kwargs"))}

    def optimize(self) -> optuna.Study:
        from optuna.trial import TrialState

        args = self.args
        study_name, report_dir = self.study_paths()
        if self.entry.sampler is None:
            raise UsageError(f"{self.algo} has no Optuna sampler")
        if args.sampler == "random":
            sampler = optuna.samplers.RandomSampler(seed=self.seed)
        else:
            sampler = optuna.samplers.TPESampler(n_startup_trials=args.n_startup_trials, seed=self.seed, multivariate=True)
        pruner = {
            "median": lambda: optuna.pruners.MedianPruner(args.n_startup_trials, n_warmup_steps=args.n_evaluations // 3),
            "halving": lambda: optuna.pruners.SuccessiveHalvingPruner(min_resource=1, reduction_factor=4),
            "none": optuna.pruners.NopPruner,
        }[args.pruner]()
        if args.verbose < 1:
            optuna.logging.set_verbosity(optuna.logging.WARNING)
        try:
            storage, where = open_storage(args.storage, report_dir / "study.journal", args.heartbeat_interval,
                                          args.grace_period, args.max_retry)  # fmt: skip
            study = optuna.create_study(
                study_name=study_name, storage=storage, sampler=sampler, pruner=pruner, direction="maximize", load_if_exists=True
            )
        except Exception as exc:  # a missing database driver, a server that does not answer, a bad password
            shown = describe_url(args.storage) if "://" in (args.storage or "") else args.storage
            hint = " (PostgreSQL: pip install 'sb3-nsr[postgresql]', a postgresql+psycopg:// URL)" if isinstance(exc, ImportError) else ""
            message = " ".join(str(exc).split())  # one line: drivers' messages span several
            raise UsageError(f"cannot open the Optuna storage {shown!r}: {type(exc).__name__}: {message}{hint}") from None
        print(f"Study {study_name!r} in {where}", flush=True)
        callbacks = []
        counted = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)
        if args.max_total_trials is not None:
            callbacks.append(optuna.study.MaxTrialsCallback(args.max_total_trials, states=counted))
        if args.max_total_trials is None or len(study.get_trials(states=counted)) < args.max_total_trials:
            try:
                study.optimize(self.objective, n_trials=args.n_trials, n_jobs=args.n_jobs, callbacks=callbacks)
            except KeyboardInterrupt:
                pass
        self.report(study, report_dir)
        return study

    def best_entry(self, study: optuna.Study) -> dict[str, Any]:
        """The best trial as a yaml entry for ``hyperparams/<algo>.yml``."""
        entry = merge(self._base_entry(), study.best_trial.user_attrs["hyperparams"])
        entry["n_timesteps"] = self.n_timesteps
        entry["policy_kwargs"] = hp.format_value(entry["policy_kwargs"])
        return hp.yaml_ready(dict(sorted(entry.items())))

    def report(self, study: optuna.Study, report_dir: Path) -> None:
        from optuna.trial import TrialState

        report_dir.mkdir(parents=True, exist_ok=True)
        trials = study.get_trials(deepcopy=False)
        print(f"Number of finished trials: {sum(t.state.is_finished() for t in trials)}")
        write_trials_csv(study, report_dir / "report.csv")
        if not any(t.state == TrialState.COMPLETE for t in trials):
            print(f"Report written to {report_dir}\nNo trial completed: no best parameters")
            return
        save_plots(study, report_dir)
        print(f"Report written to {report_dir}")
        best = study.best_trial
        print(f"Best trial: #{best.number}, value {best.value:.4g}")
        print(f"Best hyperparameters, for hyperparams/{self.algo}.yml:\n")
        print(yaml.safe_dump({self.env_id: self.best_entry(study)}, sort_keys=False), end="")


def write_trials_csv(study: optuna.Study, path: Path) -> None:
    """``study.trials_dataframe()`` as CSV (written by hand when pandas is not installed)."""
    try:
        study.trials_dataframe().to_csv(path, index=False)
        return
    except ImportError:
        pass
    trials = study.get_trials(deepcopy=False)
    names = sorted({name for t in trials for name in t.params})
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["number", "value", "datetime_start", "datetime_complete", "duration",
                         *[f"params_{n}" for n in names], "state"])  # fmt: skip
        for t in trials:
            duration = t.datetime_complete - t.datetime_start if t.datetime_complete and t.datetime_start else None
            writer.writerow([t.number, t.value, t.datetime_start, t.datetime_complete, duration,
                             *[t.params.get(n) for n in names], t.state.name])  # fmt: skip


def save_plots(study: optuna.Study, report_dir: Path) -> None:
    """Optimization history and parameter importances, as PNG (matplotlib's Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as optuna_plots

    for name, plot in [("optimization_history", optuna_plots.plot_optimization_history),
                       ("param_importances", optuna_plots.plot_param_importances)]:  # fmt: skip
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ax = plot(study)
                ax.figure.savefig(report_dir / f"{name}.png", bbox_inches="tight")
                plt.close(ax.figure)
        except Exception as exc:  # e.g. importances need two completed trials
            print(f"No {name} plot: {exc}")
