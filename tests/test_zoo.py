"""The zoo's commands, run as the user runs them (subprocesses, like rl-baselines3-zoo's tests/test_train.py),
in temporary log folders, with budgets of a few hundred steps."""

import csv
import hashlib
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import optuna
import pytest
import yaml
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import TrialState
from PIL import Image, ImageSequence
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure

import sb3_nsr  # noqa: F401
from sb3_nsr import DVFTQMIX, DVFTVDN, NSRQMIX, NSRVDN, QMIX, VDN
from sb3_nsr.transfer import expert_router
from zoo import hyperparams as hp
from zoo import registry
from zoo.callbacks import RoutedEvalCallback, RoutingLogCallback, TeamAloneEvalCallback
from zoo.exp_manager import ExperimentManager
from zoo.train import get_parser
from wrappers.info_keys import TEAM

ROOT = Path(__file__).resolve().parents[1]
CLASSES = {"dqn": DQN, "vdn": VDN, "qmix": QMIX, "nsr_vdn": NSRVDN, "nsr_qmix": NSRQMIX, "dvft_vdn": DVFTVDN, "dvft_qmix": DVFTQMIX}
# Small budgets: learning starts early, a small buffer, one env unless said otherwise.
SMALL = ["-params", "n_envs:1", "learning_starts:50", "buffer_size:1000"]


def zoo(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", *map(str, args)], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def train(*args, timeout=120):
    return zoo("zoo.train", "-v", "0", *args, timeout=timeout)


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` with the hash of its contents."""
    return {str(p.relative_to(folder)): hashlib.md5(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One VDN run on GridWorldMap1-v0 with evaluations and checkpoints: the model enjoy and the bad -i use."""
    log = tmp_path_factory.mktemp("trained")
    result = train("--algo", "vdn", "--env", "GridWorldMap1-v0", "-f", log, "-n", 300, "--seed", 0, "--eval-freq", 100,
                   "--eval-episodes", 1, "--save-freq", 100, *SMALL)  # fmt: skip
    assert result.returncode == 0, result.stderr
    return log, log / "vdn" / "GridWorldMap1-v0_1"


# ------------------------------------------------------------------------------------------------ train + layout
@pytest.mark.parametrize(
    "algo, env_id, n_envs",
    [("dqn", "GridWorldMap1Robot1-v0", 2), ("vdn", "GridWorldMap1-v0", 2), ("qmix", "GridWorldMap1-v0", 2)]
    + [(algo, env_id, 1) for algo in ("vdn", "qmix") for env_id in ("GridWorldMap2-v0", "PredatorPrey-v0", "PacMan-v0")],
)
def test_train_log_layout(tmp_path, algo, env_id, n_envs):
    vec_env = "subproc" if n_envs > 1 and algo != "dqn" else "dummy"
    result = train("--algo", algo, "--env", env_id, "-f", tmp_path, "-n", 300, "--seed", 1, "--eval-freq", 100,
                   "--eval-episodes", 1, "--save-freq", 100, "--save-replay-buffer", "--vec-env", vec_env,
                   *SMALL[:1], f"n_envs:{n_envs}", *SMALL[2:])  # fmt: skip
    assert result.returncode == 0, result.stderr
    run = tmp_path / algo / f"{env_id}_1"
    files = {p.name for p in run.iterdir()}
    expected = {f"{env_id}.zip", "best_model.zip", "evaluations.npz", "command.txt", "replay_buffer.pkl", env_id}
    expected |= {f"{i}.monitor.csv" for i in range(n_envs)}
    expected |= {f"rl_model_{n}_steps.zip" for n in (100, 200, 300)}
    expected |= {f"rl_model_replay_buffer_{n}_steps.pkl" for n in (100, 200, 300)}
    assert expected <= files, expected - files
    assert {p.name for p in (run / env_id).iterdir()} == {"config.yml", "args.yml"}
    config = yaml.safe_load((run / env_id / "config.yml").read_text())
    assert config["n_envs"] == n_envs and config["learning_starts"] == 50 and config["n_timesteps"] == 300
    assert config["policy"] == "MlpPolicy" and isinstance(config["policy_kwargs"], str)
    args = yaml.safe_load((run / env_id / "args.yml").read_text())
    assert args["algo"] == algo and args["env"] == env_id and args["seed"] == 1 and args["hyperparams"]["n_envs"] == n_envs
    command = (run / "command.txt").read_text()
    assert "zoo.train" in command and "--save-replay-buffer" in command and f"n_envs:{n_envs}" in command
    model = CLASSES[algo].load(run / f"{env_id}.zip")
    assert model.num_timesteps == 300 and model.learning_starts == 50


def test_runs_never_overwrite(trained):
    log, first = trained
    before = snapshot(log)
    result = train("--algo", "vdn", "--env", "GridWorldMap1-v0", "-f", log, "-n", 100, "--eval-freq", -1, *SMALL)
    assert result.returncode == 0, result.stderr
    assert (log / "vdn" / "GridWorldMap1-v0_2" / "GridWorldMap1-v0.zip").is_file()
    after = snapshot(log)
    assert {k: v for k, v in after.items() if k in before} == before


def test_conf_file_schedule_mapping_and_wrapper(tmp_path):
    """-conf with a lin_ schedule, policy_kwargs as a yaml mapping, an env_wrapper with kwargs and env_kwargs."""
    conf = tmp_path / "conf.yml"
    conf.write_text(
        "default:\n  n_envs: 1\n  n_timesteps: 200\n  policy: MlpPolicy\n  learning_rate: lin_1.0e-3\n"
        "  learning_starts: 50\n  buffer_size: 500\n  policy_kwargs:\n    net_arch: [16]\n"
        "  env_wrapper:\n    - gymnasium.wrappers.FrameStackObservation: {stack_size: 2}\n"
        "  env_kwargs: {num_obstacles: 1}\n"
    )
    result = train("--algo", "dqn", "--env", "PredatorPreySingle-v0", "-f", tmp_path / "logs", "-conf", conf, "--eval-freq", -1)
    assert result.returncode == 0, result.stderr
    run = tmp_path / "logs" / "dqn" / "PredatorPreySingle-v0_1"
    model = DQN.load(run / "PredatorPreySingle-v0.zip")
    assert model.policy.net_arch == [16] and model.num_timesteps == 200
    assert model.lr_schedule(0.5) == pytest.approx(5e-4)
    assert model.observation_space.shape == (2, 10)  # one obstacle fewer (env_kwargs), two frames (the wrapper)
    config = yaml.safe_load((run / "PredatorPreySingle-v0" / "config.yml").read_text())
    assert config["learning_rate"] == "lin_1.0e-3" and config["env_kwargs"] == {"num_obstacles": 1}


# ------------------------------------------------------------------------------------------------ resume
def test_resume_after_sigkill(tmp_path):
    n_timesteps = 2000
    common = ["--algo", "vdn", "--env", "GridWorldMap1-v0", "-f", tmp_path, "-n", n_timesteps, "--eval-freq", -1,
              "--save-freq", 200, "--save-replay-buffer", "-params", "n_envs:1", "learning_starts:50", "buffer_size:5000"]  # fmt: skip
    process = subprocess.Popen([sys.executable, "-m", "zoo.train", "-v", "0", *map(str, common)], cwd=ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
    run = tmp_path / "vdn" / "GridWorldMap1-v0_1"
    deadline = time.time() + 90
    while len(list(run.glob("rl_model_*_steps.zip"))) < 2:
        assert process.poll() is None, f"training ended before it could be killed: {process.stderr.read()}"
        assert time.time() < deadline, "no checkpoints"
        time.sleep(0.02)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL
    assert not (run / "GridWorldMap1-v0.zip").exists()
    # The checkpoint before the latest one: its replay buffer was surely written in full.
    steps = sorted(int(p.name.split("_")[2]) for p in run.glob("rl_model_*_steps.zip"))
    checkpoint = steps[-2]
    before = snapshot(tmp_path)

    result = train(*common, "-i", run / f"rl_model_{checkpoint}_steps.zip", timeout=180)
    assert result.returncode == 0, result.stderr
    resumed = tmp_path / "vdn" / "GridWorldMap1-v0_2"
    model = VDN.load(resumed / "GridWorldMap1-v0.zip")
    assert model.num_timesteps == n_timesteps
    model.load_replay_buffer(resumed / "replay_buffer.pkl")
    # The checkpoint's transitions, then the rest: SB3's CheckpointCallback runs between env.step() and storing
    # that step's transition, so a checkpoint at step N holds N - 1 of them.
    assert model.replay_buffer.size() == n_timesteps - 1
    after = snapshot(tmp_path)
    assert {k: v for k, v in after.items() if k in before} == before  # nothing written before was touched
    assert "-i" in (resumed / "command.txt").read_text()


# ------------------------------------------------------------------------------------------------ enjoy
def test_enjoy(trained, tmp_path):
    log, run = trained
    result = zoo("zoo.enjoy", "--algo", "vdn", "--env", "GridWorldMap1-v0", "-f", log, "-n", 120, "--no-render")
    assert result.returncode == 0, result.stderr
    episodes = [line for line in result.stdout.splitlines() if line.startswith("Episode ")]
    assert len(episodes) == 2 and "return" in episodes[0] and "length 50" in episodes[0]
    assert "2 episodes: mean return" in result.stdout

    gif = tmp_path / "out.gif"
    result = zoo("zoo.enjoy", "--algo", "vdn", "--env", "GridWorldMap1-v0", "-f", log, "--exp-id", 1, "--load-best",
                 "-n", 60, "--gif", gif, "--seed", 3)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "best_model.zip" in result.stdout
    assert "Wrote 62 frames" in result.stdout  # first reset, 60 steps, one more reset
    with Image.open(gif) as image:
        # Pillow merges identical consecutive frames into one longer frame: count time, at the env's 4 fps.
        assert image.size == (176, 112)
        assert sum(frame.info["duration"] for frame in ImageSequence.Iterator(image)) == 62 * 250

    result = zoo("zoo.enjoy", "--algo", "vdn", "--env", "GridWorldMap1-v0", "-f", log, "--exp-id", 1,
                 "--load-checkpoint", 200, "-n", 50, "--no-render")  # fmt: skip
    assert result.returncode == 0 and "rl_model_200_steps.zip" in result.stdout

    for args, message in [(["--exp-id", 9], "no run GridWorldMap1-v0_9"), (["--load-checkpoint", 7], "rl_model_7_steps.zip")]:
        result = zoo("zoo.enjoy", "--algo", "vdn", "--env", "GridWorldMap1-v0", "-f", log, *args)
        assert result.returncode == 2 and message in result.stderr and "Traceback" not in result.stderr


# ------------------------------------------------------------------------------------------------ optuna
def test_optimize_two_workers_one_journal(tmp_path):
    args = ["--algo", "qmix", "--env", "GridWorldMap1-v0", "-f", tmp_path, "-optimize", "--n-trials", 2, "-n", 200,
            "--n-evaluations", 2, "--eval-episodes", 1, "--n-startup-trials", 1, "--study-name", "s", *SMALL]  # fmt: skip
    workers = [
        subprocess.Popen([sys.executable, "-m", "zoo.train", *map(str, args), "--seed", seed], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
        for seed in ("1", "2")
    ]
    outputs = [worker.communicate(timeout=180) for worker in workers]
    assert [worker.returncode for worker in workers] == [0, 0], [err for _, err in outputs]
    report = tmp_path / "qmix" / "report_GridWorldMap1-v0_s"
    storage = JournalStorage(JournalFileBackend(str(report / "study.journal")))
    study = optuna.load_study(study_name="s", storage=storage)
    assert len(study.trials) == 4 and all(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in study.trials)
    assert {"report.csv", "optimization_history.png"} <= {p.name for p in report.iterdir()}
    assert len((report / "report.csv").read_text().splitlines()) == 1 + 4

    # The printed best entry is a yaml entry that zoo.train accepts as it is.
    stdout = next(out for out, _ in outputs if "Best hyperparameters" in out)
    entry = yaml.safe_load(stdout.split("Best hyperparameters, for hyperparams/qmix.yml:")[1].split("Report written")[0])
    best = entry["GridWorldMap1-v0"]
    assert hp.parse_policy_kwargs(best["policy_kwargs"])["mixer_kwargs"]["embed_dim"] in (16, 32, 64)
    hp.preprocess(best, QMIX, "qmix", "printed entry")

    # A third worker with --max-total-trials stops at that total (here, after one more trial).
    result = train(*args, "--n-trials", 5, "--max-total-trials", 5)
    assert result.returncode == 0, result.stderr
    assert len(optuna.load_study(study_name="s", storage=storage).trials) == 5


@pytest.mark.filterwarnings("ignore::optuna.exceptions.ExperimentalWarning", "ignore:Heartbeat of storage")
def test_the_journal_file_beats_and_a_silent_trial_is_failed_and_queued_again(tmp_path):
    from optuna.storages import RetryHeartbeatStaleTrialCallback

    from zoo.study_storage import HEARTBEAT_ATTR, HeartbeatJournalStorage

    storage = HeartbeatJournalStorage(str(tmp_path / "study.journal"), heartbeat_interval=1, grace_period=10,
                                      heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=1))  # fmt: skip
    study = optuna.create_study(storage=storage)
    beating, silent = study.ask({"x": optuna.distributions.FloatDistribution(0, 1)}), study.ask({"x": optuna.distributions.FloatDistribution(0, 1)})
    storage.record_heartbeat(beating._trial_id)
    storage.set_trial_system_attr(silent._trial_id, HEARTBEAT_ATTR, time.time() - 11)  # silent for longer than the grace period
    assert storage._get_stale_trial_ids(study._study_id) == [silent._trial_id]

    optuna.storages.fail_stale_trials(study)  # what study.optimize does before each new trial
    states = [t.state for t in study.trials]
    assert states == [TrialState.RUNNING, TrialState.FAIL, TrialState.WAITING]
    assert study.trials[2].params == study.trials[1].params and study.trials[2].system_attrs["failed_trial"] == 1
    study.tell(beating, 1.0)
    storage.record_heartbeat(beating._trial_id)  # a last beat after the trial ended is harmless


@pytest.mark.filterwarnings("ignore::optuna.exceptions.ExperimentalWarning", "ignore:Heartbeat of storage")
def test_a_database_trial_that_died_before_its_first_heartbeat_is_failed_and_queued_again(tmp_path):
    """A worker killed after creating its trial but before its first beat (while its sampler chose): Optuna's
    database storage never fails such a trial; the zoo's fails it once its start is older than the grace period."""
    from optuna.storages import RDBStorage

    from zoo.study_storage import HeartbeatRDBStorage, open_storage

    storage, _ = open_storage(f"sqlite:///{tmp_path / 'study.db'}", tmp_path / "unused.journal", heartbeat_interval=1,
                              grace_period=1, max_retry=1)  # fmt: skip
    assert isinstance(storage, HeartbeatRDBStorage)
    study = optuna.create_study(storage=storage)
    beating, silent = study.ask({"x": optuna.distributions.FloatDistribution(0, 1)}), study.ask({"x": optuna.distributions.FloatDistribution(0, 1)})
    time.sleep(1.5)  # both started longer ago than the grace period; only one has beaten since
    storage.record_heartbeat(beating._trial_id)
    assert RDBStorage._get_stale_trial_ids(storage, study._study_id) == []  # Optuna's own rule: RUNNING for good
    assert storage._get_stale_trial_ids(study._study_id) == [silent._trial_id]

    optuna.storages.fail_stale_trials(study)
    assert [t.state for t in study.trials] == [TrialState.RUNNING, TrialState.FAIL, TrialState.WAITING]
    assert study.trials[2].params == study.trials[1].params and study.trials[2].system_attrs["failed_trial"] == 1


def test_failed_and_nan_trials_are_pruned(tmp_path):
    """A registered algorithm (register_algo, no CLI change) whose sampler breaks trials in every way."""

    def breaking_sampler(trial):
        return [{"learning_rate": math.nan}, {"batch_size": "x"}, {"loss": "nope"}, {"policy_kwargs": {"net_arch": [8]}}][trial.number]

    registry.register_algo("vdn_breaking", VDN, breaking_sampler)
    try:
        args = get_parser().parse_args(
            ["--algo", "vdn_breaking", "--env", "GridWorldMap1-v0", "-conf", str(hp.hyperparams_file("vdn")),
             "-f", str(tmp_path), "-optimize", "--storage", "memory", "--n-trials", "4", "-n", "200",
             "--n-evaluations", "2", "--eval-episodes", "1", "--pruner", "none", "-v", "0", *SMALL]  # fmt: skip
        )
        manager = ExperimentManager(args)
        manager.setup()
        study = manager.optimize()
    finally:
        registry.ALGOS.pop("vdn_breaking")
    assert [t.state for t in study.trials] == [TrialState.PRUNED] * 3 + [TrialState.COMPLETE]
    assert (tmp_path / "vdn_breaking" / "report_GridWorldMap1-v0_vdn_breaking_GridWorldMap1-v0" / "report.csv").is_file()


# ------------------------------------------------------------------------------------------------ transfer methods
# Tiny phase budgets: 200 of the 400 steps (4 envs, the yaml's) in the NSR / pre-training phase, then learning.
TRANSFER_BUDGETS = {"nsr_vdn": "nsr_steps:200", "nsr_qmix": "nsr_steps:200", "dvft_vdn": "pretrain_steps:200",
                    "dvft_qmix": "pretrain_steps:200"}  # fmt: skip
# The yaml's NSR-VFT parameters overridden from the command line (nsr_vdn's run).
NSR_OVERRIDES = ["nsr_tau:2.0", "n_step:3", "routing_rule:per_agent", "nsr_target:literal"]
_transfer_runs: dict[str, Path] = {}


@pytest.fixture(scope="module")
def transfer_log(tmp_path_factory):
    return tmp_path_factory.mktemp("transfer")


def transfer_run(log: Path, algo: str) -> Path:
    """``zoo.train`` of a transfer method on GridWorldMap1-v0 with evaluations (once per module and algorithm)."""
    if algo not in _transfer_runs:
        overrides = NSR_OVERRIDES if algo == "nsr_vdn" else []
        result = train("--algo", algo, "--env", "GridWorldMap1-v0", "-f", log, "-n", 400, "--seed", 1, "--eval-freq", 200,
                       "--eval-episodes", 1, "-params", TRANSFER_BUDGETS[algo], "learning_starts:50", "buffer_size:1000",
                       *overrides, timeout=240)  # fmt: skip
        assert result.returncode == 0, result.stderr
        _transfer_runs[algo] = log / algo / "GridWorldMap1-v0_1"
    return _transfer_runs[algo]


@pytest.mark.parametrize("algo", list(TRANSFER_BUDGETS))
def test_transfer_train_log_layout(transfer_log, algo):
    env_id = "GridWorldMap1-v0"
    run = transfer_run(transfer_log, algo)
    files = {p.name for p in run.iterdir()}
    expected = {f"{env_id}.zip", "best_model.zip", "evaluations.npz", "command.txt", env_id}
    expected |= {f"{i}.monitor.csv" for i in range(4)}
    assert expected <= files, expected - files
    assert {p.name for p in (run / env_id).iterdir()} == {"config.yml", "args.yml"}
    config = yaml.safe_load((run / env_id / "config.yml").read_text())
    assert config["env_wrapper"] == "sb3_nsr.transfer.expert_router" and config["n_timesteps"] == 400 and config["n_envs"] == 4
    evaluations = np.load(run / "evaluations.npz")
    assert list(evaluations["timesteps"]) == [200, 400]

    model = CLASSES[algo].load(run / f"{env_id}.zip")
    assert type(model) is CLASSES[algo] and model.num_timesteps == 400 and model.learning_starts == 50
    assert type(CLASSES[algo].load(run / "best_model.zip")) is CLASSES[algo]
    if algo.startswith("nsr"):  # evaluated twice: under the router and as the team alone
        assert list(np.load(run / "team_alone" / "evaluations.npz")["timesteps"]) == [200, 400]
        assert type(CLASSES[algo].load(run / "team_alone" / "best_model.zip")) is CLASSES[algo]
        assert model.nsr_fitted and model.nsr_steps == 200
        assert config["nsr_steps"] == 200 and config["delta"] == 0.8
        if algo == "nsr_vdn":  # the command line's values over the yaml's
            assert (model.nsr_tau, model.n_step, model.routing_rule, model.nsr_target) == (2.0, 3, "per_agent", "literal")
            assert (config["nsr_tau"], config["n_step"], config["routing_rule"], config["nsr_target"]) == (2.0, 3, "per_agent", "literal")
            assert model.tau == 1.0  # SB3's soft-update coefficient is another parameter
        else:  # the yaml's
            assert (model.nsr_tau, model.n_step, model.routing_rule, model.nsr_target) == ("auto", 1, "joint", "bootstrapped")
    else:
        assert model.pretrain_steps == 200 and model.alpha == 0.5 and model.pretrain_epsilon == 0.1


@pytest.mark.parametrize("nsr_tau", ["lin_3.0", "auto"])
def test_a_tau_schedule_or_auto_through_train(tmp_path, nsr_tau):
    from zoo.train import main

    argv = ["--algo", "nsr_qmix", "--env", "GridWorldMap1-v0", "-f", tmp_path, "-n", 400, "--seed", 1, "-v", 0,
            "-params", "nsr_steps:200", "learning_starts:50", "buffer_size:1000", f"nsr_tau:{nsr_tau}"]  # fmt: skip
    assert main(list(map(str, argv))) == 0
    run = tmp_path / "nsr_qmix" / "GridWorldMap1-v0_1"
    assert yaml.safe_load((run / "GridWorldMap1-v0" / "config.yml").read_text())["nsr_tau"] == nsr_tau
    model = NSRQMIX.load(run / "GridWorldMap1-v0.zip")
    if nsr_tau == "auto":  # measured from the NSR phase's D, and saved with the model
        assert model.nsr_tau == "auto" and model.auto_nsr_tau > 0
    else:  # from 3 down to 0 over the 400 steps
        assert (model.nsr_tau(1.0), model.nsr_tau(0.5), model.nsr_tau(0.0)) == (3.0, 1.5, 0.0)


@pytest.mark.parametrize("algo_class, phase_key", [(NSRVDN, "nsr_steps"), (DVFTVDN, "pretrain_steps")])
def test_routed_eval_callback(algo_class, phase_key):
    """The eval env plays the model's policy: routed for NSR-VFT once its NSR networks are fitted, the team's for DVFT."""
    env = make_vec_env("GridWorldMap1-v0", n_envs=1, seed=0, wrapper_class=expert_router)
    eval_env = make_vec_env("GridWorldMap1-v0", n_envs=1, seed=1, wrapper_class=expert_router)
    assert eval_env.get_attr("mode") == ["team"]  # the router's default: the team's actions pass through
    fixed_tau = {"nsr_tau": 1.0} if algo_class is NSRVDN else {}  # a tau that stays, to compare with the router's
    model = algo_class("MlpPolicy", env, learning_starts=50, buffer_size=1000, seed=0, **{phase_key: 100}, **fixed_tau)
    callback = RoutedEvalCallback(eval_env, n_eval_episodes=1, eval_freq=150, verbose=0)
    model.learn(150, callback=callback)
    assert np.isfinite(callback.last_mean_reward)  # it evaluated, at step 150
    if algo_class is NSRVDN:
        assert eval_env.get_attr("mode") == ["route"] and eval_env.get_attr("tau") == [model.nsr_tau]
        assert eval_env.get_attr("rule") == [model.routing_rule] and eval_env.get_attr("nsr_networks")[0] is not None
    else:
        assert eval_env.get_attr("mode") == ["team"]
    env.close()
    eval_env.close()


def test_enjoy_nsr_qmix(transfer_log):
    transfer_run(transfer_log, "nsr_qmix")
    result = zoo("zoo.enjoy", "--algo", "nsr_qmix", "--env", "GridWorldMap1-v0", "-f", transfer_log, "-n", 60, "--no-render")
    assert result.returncode == 0, result.stderr
    # The entry's held fraction has handed every state over by the end of training: tau 0 at the saved step.
    assert "Router: mode 'route', tau 0.0, rule 'joint'" in result.stdout
    episodes = [line for line in result.stdout.splitlines() if line.startswith("Episode ")]
    assert len(episodes) == 1 and "length 50" in episodes[0]
    alone = zoo("zoo.enjoy", "--algo", "nsr_qmix", "--env", "GridWorldMap1-v0", "-f", transfer_log, "-n", 60, "--no-render",
                "--team-alone")  # fmt: skip
    assert alone.returncode == 0, alone.stderr
    assert "Router: mode 'team', tau 0.0, rule 'joint'" in alone.stdout


def test_optimize_nsr_qmix(tmp_path):
    args = ["--algo", "nsr_qmix", "--env", "GridWorldMap1-v0", "-f", tmp_path, "-optimize", "--n-trials", 2, "-n", 400,
            "--n-evaluations", 2, "--eval-episodes", 1, "--n-startup-trials", 1, "--pruner", "none", "--study-name", "s",
            "--seed", 1, *SMALL, "nsr_steps:200"]  # fmt: skip
    result = train(*args, timeout=240)
    assert result.returncode == 0, result.stderr
    storage = JournalStorage(JournalFileBackend(str(tmp_path / "nsr_qmix" / "report_GridWorldMap1-v0_s" / "study.journal")))
    study = optuna.load_study(study_name="s", storage=storage)
    assert [t.state for t in study.trials] == [TrialState.COMPLETE] * 2, result.stderr
    for t in study.trials:
        assert 0.1 <= t.params["nsr_tau"] <= 10 and t.params["n_step"] in (1, 2, 3, 5, 10) and "embed_dim" in t.params
    entry = yaml.safe_load(result.stdout.split("Best hyperparameters, for hyperparams/nsr_qmix.yml:")[1].split("Report written")[0])
    best = entry["GridWorldMap1-v0"]
    assert best["nsr_steps"] == 200 and best["env_wrapper"] == "sb3_nsr.transfer.expert_router" and "nsr_tau" in best
    hp.preprocess(best, NSRQMIX, "nsr_qmix", "printed entry")


# ------------------------------------------------------------------------------------------------ bad input
@pytest.fixture(scope="module")
def bad_files(trained, tmp_path_factory):
    folder = tmp_path_factory.mktemp("bad")
    (folder / "bad.yml").write_text("default:\n  gamma: [0.9\n")
    (folder / "notes.txt").write_text("not a zip")
    shutil.copy(trained[1] / "GridWorldMap1-v0.zip", folder / "truncated.zip")
    data = (folder / "truncated.zip").read_bytes()
    (folder / "truncated.zip").write_bytes(data[: len(data) // 2])
    with zipfile.ZipFile(folder / "other.zip", "w") as z:
        z.writestr("hello.txt", "a zip, not a model")
    return folder


BAD_INPUTS = [
    (["--algo", "foo", "--env", "GridWorldMap1-v0"], "unknown algo 'foo' (known: dqn, dvft_qmix, dvft_vdn, nsr_qmix, nsr_vdn, qmix, vdn"),
    (["--algo", "nsr_vdn", "--env", "GridWorldMap1-v0", "-params", "routing_rule:sideways"], "nsr_vdn refuses these hyperparameters"),
    (["--algo", "vdn", "--env", "Nope-v0"], "unknown env 'Nope-v0'"),
    (["--algo", "vdn", "--env", "GridWorldMap1Robot1-v0"], "vdn cannot take GridWorldMap1Robot1-v0"),
    (["--algo", "dqn", "--env", "GridWorldMap1-v0"], "dqn cannot take GridWorldMap1-v0"),
    (["--algo", "vdn", "--env", "GridWorldMap1-v0", "-params", "foo:1"], "unknown hyperparameter 'foo'"),
    (["--algo", "vdn", "--env", "GridWorldMap1-v0", "-params", "batch_size:abc"], "batch_size='abc'"),
    (["--algo", "qmix", "--env", "GridWorldMap1-v0", "-params", "policy_kwargs:dict(activation_fn=os.system)"], "os.system"),
    (["--algo", "vdn", "--env", "GridWorldMap1-v0", "--env-kwargs", "bogus:1"], "bogus"),
    (["--algo", "vdn", "--env", "GridWorldMap1-v0", "-conf", "{bad}/bad.yml"], "malformed yaml"),
    (["--algo", "vdn", "--env", "GridWorldMap1-v0", "-i", "{bad}/missing.zip"], "not found"),
    (["--algo", "vdn", "--env", "GridWorldMap1-v0", "-i", "{bad}/notes.txt"], "not a model zip file"),
    (["--algo", "vdn", "--env", "GridWorldMap1-v0", "-i", "{bad}/truncated.zip"], "not a model zip file"),
    (["--algo", "vdn", "--env", "GridWorldMap1-v0", "-i", "{bad}/other.zip"], "cannot load"),
    (["--algo", "vdn", "--env", "GridWorldMap2-v0", "-i", "{run}/GridWorldMap1-v0.zip"], "Observation spaces do not match"),
    (["--algo", "qmix", "--env", "GridWorldMap1-v0", "-i", "{run}/GridWorldMap1-v0.zip"], "not a qmix model"),
    # issue 19's three, through the real CLI
    (["--algo", "qmix", "--env", "GridWorldMap1-v0", "-params", "batch_size:0"], "batch_size must be at least 1, got 0"),
    (["--algo", "nsr_qmix", "--env", "GridWorldMap1-v0", "-params", "nsr_tau:-1"], "nsr_tau must be at least 0, got -1"),
    (["--algo", "nsr_qmix", "--env", "GridWorldMap1-v0", "-params", "nsr_outlier_fence:0"], "nsr_outlier_fence must be above 0"),
    (["--algo", "qmix", "--env", "GridWorldMap1-v0", "-optimize", "--storage", "/nonexistent/dir/x.db"],
     "for an SQLite database pass sqlite:////nonexistent/dir/x.db"),
]


@pytest.mark.parametrize("args, message", BAD_INPUTS, ids=[m for _, m in BAD_INPUTS])
def test_bad_input(trained, bad_files, args, message):
    log, run = trained
    args = [a.format(bad=bad_files, run=run) for a in args]
    before = snapshot(log)
    result = train(*args, "-f", log, "-n", 100)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and message in errors[0], result.stderr
    assert snapshot(log) == before  # no new folder, nothing overwritten


#: Every range of sb3_nsr.common.ranges.RANGES, one bad value each: (algo, the -params item, or items with the bad
#: one last, the error's words).
BAD_RANGES = [
    ("qmix", "learning_rate:0", "learning_rate must be positive"),
    ("qmix", "learning_rate:lin_-0.001", "learning_rate must be positive, got -0.001 (its schedule at the start"),
    ("qmix", "buffer_size:0", "buffer_size must be at least 1"),
    ("qmix", "learning_starts:-1", "learning_starts must be at least 0"),
    ("vdn", "batch_size:0", "batch_size must be at least 1"),
    ("qmix", "tau:0", "tau must be in (0, 1]"),
    ("qmix", "tau:1.5", "tau must be in (0, 1]"),
    ("qmix", "gamma:1.1", "gamma must be in [0, 1]"),
    ("qmix", "train_freq:0", "train_freq must be at least 1"),
    ("qmix", "train_freq:(0, 'episode')", "train_freq must be at least 1"),
    ("qmix", "gradient_steps:0", "gradient_steps must be at least 1, or -1"),
    ("qmix", "target_update_interval:0", "target_update_interval must be at least 1"),
    ("qmix", "exploration_fraction:1.5", "exploration_fraction must be in [0, 1]"),
    ("qmix", "exploration_initial_eps:-0.1", "exploration_initial_eps must be in [0, 1]"),
    ("qmix", "exploration_final_eps:2", "exploration_final_eps must be in [0, 1]"),
    ("qmix", "max_grad_norm:0", "max_grad_norm must be positive"),
    ("nsr_vdn", "nsr_tau:-0.5", "nsr_tau must be at least 0"),
    ("nsr_vdn", "nsr_tau:lin_-1.0", "nsr_tau must be at least 0, got -1.0 (its schedule at the start"),
    ("nsr_qmix", "n_step:0", "n_step must be at least 1"),
    ("nsr_qmix", "delta:1.5", "delta must be in [0, 1]"),
    ("nsr_qmix", "nsr_steps:0", "nsr_steps must be at least 1"),
    ("nsr_qmix", "nsr_patience:0", "nsr_patience must be at least 1"),
    ("nsr_vdn", ["nsr_patience:2", "nsr_check_freq:0"], "nsr_check_freq must be at least 1"),
    ("nsr_qmix", "imitation_coef:lin_-1.0", "imitation_coef must be at least 0, got -1.0 (its schedule at the start"),
    ("nsr_qmix", "imitation_coef:-1", "imitation_coef must be at least 0"),
    ("nsr_vdn", "expert_margin:0", "expert_margin must be positive"),
    ("nsr_vdn", ["nsr_tau:auto", "nsr_routed_fraction:-0.5"], "nsr_routed_fraction must be at least 0"),
    ("nsr_qmix", "nsr_team_fraction:1.0", "nsr_team_fraction must be in [0, 1)"),
    ("nsr_vdn", "nsr_outlier_fence:-1.0", "nsr_outlier_fence must be above 0"),
    ("nsr_qmix", "nsr_distil_steps:-1", "nsr_distil_steps must be a whole number, at least 0"),
    ("dvft_qmix", "pretrain_steps:-1", "pretrain_steps must be at least 0"),
    ("dvft_qmix", "pretrain_epsilon:1.5", "pretrain_epsilon must be in [0, 1]"),
    ("dvft_vdn", "alpha:2", "alpha must be in [0, 1]"),
]
BAD_STORAGE_AND_FLAGS = [
    (["--storage", "/nonexistent/dir/study.journal"], "the folder '/nonexistent/dir' does not exist"),
    (["--storage", "{log}"], "is a folder; pass the journal file's path"),
    (["--storage", "{log}/study.sqlite3"], "for an SQLite database pass sqlite:///"),
    (["--storage", "not a url://x"], "is not a database URL"),
    (["--heartbeat-interval", "-1"], "--heartbeat-interval and --max-retry must be at least 0"),
    (["--max-retry", "-1"], "--heartbeat-interval and --max-retry must be at least 0"),
    (["--heartbeat-interval", "5", "--grace-period", "5"], "--grace-period must be longer than --heartbeat-interval"),
]


def test_every_range_has_a_bad_input_case():
    from sb3_nsr.common.ranges import RANGES

    assert {([items] if isinstance(items, str) else items)[-1].split(":")[0] for _, items, _ in BAD_RANGES} == set(RANGES)


def _refused_in_one_line(argv, log, capsys) -> str:
    """``zoo.train``'s main in this process (the CLI's path but the interpreter's start): status 2, one line."""
    from zoo.train import main

    before = snapshot(log)
    capsys.readouterr()
    assert main([*map(str, argv), "-f", str(log), "-n", "100", "-v", "0"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    assert snapshot(log) == before
    return err


@pytest.mark.parametrize("algo, items, message", BAD_RANGES, ids=[str(items) for _, items, _ in BAD_RANGES])
def test_a_value_out_of_its_range_is_refused(tmp_path, capsys, algo, items, message):
    items = [items] if isinstance(items, str) else items
    err = _refused_in_one_line(["--algo", algo, "--env", "GridWorldMap1-v0", "-params", *items], tmp_path, capsys)
    assert message in err


@pytest.mark.parametrize("args, message", BAD_STORAGE_AND_FLAGS, ids=[m for _, m in BAD_STORAGE_AND_FLAGS])
def test_a_bad_storage_or_heartbeat_flag_is_refused(tmp_path, capsys, args, message):
    args = [a.format(log=tmp_path) for a in args]
    err = _refused_in_one_line(["--algo", "qmix", "--env", "GridWorldMap1-v0", "-optimize", *args], tmp_path, capsys)
    assert message in err


def test_demo_prints_what_a_person_wants_to_know(tmp_path, capsys):
    from zoo import demo

    demo.main(["--budget", "11000", "--figures", str(tmp_path)])  # at most 10,000 NSR steps, then learning
    out = capsys.readouterr().out
    assert "greedy team return:" in out
    taken = re.search(r"training steps taken: ([\d,]+) \(the first ([\d,]+) fit the NSR model\)", out)
    steps, phase = (int(group.replace(",", "")) for group in taken.groups())
    assert phase <= 10_000 and phase < steps <= 11_000
    assert "routed steps (experts acting):" in out
    assert "the team alone (router off): return" in out
    assert (tmp_path / "similarity_GridWorldMap1-v0.png").is_file()


def test_demo_with_a_budget_inside_the_nsr_phase_says_so(tmp_path, capsys):
    from zoo import demo

    demo.main(["--budget", "300", "--figures", str(tmp_path)])
    out = capsys.readouterr().out
    assert "training steps taken: 300, all in the NSR phase (at most 10,000 steps)" in out
    assert "routed steps" not in out and "nan" not in out


def test_team_alone_evaluation_turns_routing_off(tmp_path):
    from zoo.runs import team_returns

    def router_env(seed):
        return make_vec_env("GridWorldMap1-v0", n_envs=1, seed=seed, wrapper_class=expert_router)

    # tau so large that the router hands every step to the experts, who deadlock at the doorway.
    model = NSRVDN("MlpPolicy", router_env(0), nsr_tau=1e9, nsr_steps=300, learning_starts=100, seed=0,
                   nsr_kwargs=dict(n_epochs=2, net_arch=[8]))  # fmt: skip
    routed_env, alone_env = router_env(10_000), router_env(10_000)
    routed = RoutedEvalCallback(routed_env, n_eval_episodes=1, eval_freq=500, log_path=str(tmp_path / "routed"))
    alone = TeamAloneEvalCallback(alone_env, n_eval_episodes=1, eval_freq=500, log_path=str(tmp_path / "alone"))
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    model.learn(1000, callback=[routed, alone])
    assert routed_env.get_attr("mode") == ["route"] and alone_env.get_attr("mode") == [TEAM]
    with open(tmp_path / "log" / "progress.csv") as f:
        rows = [row for row in csv.DictReader(f) if row["eval/team_alone_mean_reward"]]
    # Both evaluations reach the logger (TensorBoard), each under its own key.
    assert float(rows[-1]["eval/team_alone_mean_reward"]) == alone.last_mean_reward
    assert any(row["eval/mean_reward"] for row in csv.DictReader(open(tmp_path / "log" / "progress.csv")))
    assert routed.last_mean_reward == team_returns("GridWorldMap1-v0", "experts", n_episodes=1)[0]
    team_env = router_env(0)
    team_env.env_method("set_mode", TEAM)
    assert alone.last_mean_reward == evaluate_policy(model, team_env, n_eval_episodes=1)[0]
    assert alone.last_mean_reward != routed.last_mean_reward
    assert len(np.load(tmp_path / "alone" / "evaluations.npz")["timesteps"]) == 2


@pytest.mark.parametrize("objective", ["team_alone", "routed"])
def test_a_trial_of_an_nsr_learner_reports_its_objective(objective):
    from zoo.callbacks import TrialEvalCallback

    def router_env(seed):
        return make_vec_env("GridWorldMap1-v0", n_envs=1, seed=seed, wrapper_class=expert_router)

    # As above: the routed team deadlocks with its experts, the team alone does not.
    model = NSRVDN("MlpPolicy", router_env(0), nsr_tau=1e9, nsr_steps=300, learning_starts=100, seed=0,
                   nsr_kwargs=dict(n_epochs=2, net_arch=[8]))  # fmt: skip
    trial = optuna.create_study(direction="maximize").ask()
    evaluation = TrialEvalCallback(router_env(10_000), trial, n_eval_episodes=1, eval_freq=1000,
                                   team_alone=objective == "team_alone")  # fmt: skip
    model.learn(1000, callback=evaluation)
    team_env = router_env(10_000)
    model.configure_router(team_env)  # routed
    if objective == "team_alone":
        team_env.env_method("set_mode", TEAM)
    assert evaluation.last_mean_reward == evaluate_policy(model, team_env, n_eval_episodes=1)[0]
    assert trial.storage.get_trial(trial._trial_id).intermediate_values == {1: evaluation.last_mean_reward}


def test_the_routing_log_counts_each_interval_of_the_learning_phase(tmp_path):
    env = make_vec_env("GridWorldMap1-v0", n_envs=1, seed=0, wrapper_class=expert_router)
    model = NSRVDN("MlpPolicy", env, nsr_tau=lambda progress: 2.0 * progress, nsr_steps=200, learning_starts=100, seed=0,
                   nsr_kwargs=dict(n_epochs=2, net_arch=[8]))  # fmt: skip
    log = RoutingLogCallback(tmp_path / "routing.npz", log_freq=100)
    model.learn(600, callback=log)
    routing = np.load(tmp_path / "routing.npz")
    np.testing.assert_array_equal(routing["timesteps"], [100, 200, 300, 400, 500, 600])
    fractions = routing["routed_fraction"]
    assert np.isnan(fractions[:2]).all()  # the NSR phase: nothing routed or learned yet
    # Four intervals of 100 team steps each: their mean is the run's routed fraction.
    assert np.mean(fractions[2:]) == pytest.approx(model.routed_fraction)
    # tau as the last step read it: SB3 updates the progress before each step
    np.testing.assert_allclose(routing["nsr_tau"], 2.0 * (1 - (routing["timesteps"] - 1) / 600))
