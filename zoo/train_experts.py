"""Train the policies of the declared team tasks: the opponents first, then the experts trained against them.

    python -m zoo.train_experts [--out sb3_nsr/pretrained] [--tasks ID ... | --team TEAM-ID ...] [--workers 2]
                                [--seed 0] [--gym-packages mymodule] [--layout map.txt]

Without ``--tasks`` or ``--team`` it regenerates every shipped policy from scratch, into the package data
``sb3_nsr/pretrained``. ``--team`` trains what one team task needs (declared with
:func:`sb3_nsr.register_team_task`, by ``--gym-packages`` or ``--layout`` for your own): the opponents its
dynamics use, then its agents' source tasks.

Each policy is an SB3 ``DQN`` trained by ``python -m zoo.train --algo dqn`` with its entry of
``hyperparams/dqn.yml`` (the ``default`` entry for an id without its own), then evaluated
(``zoo.expert_quality.evaluate``) and written to ``<out>/<env-id>/<env-id>.zip`` with ``metadata.yml`` beside
it: the command, steps, seed, hyperparameters, library versions, spaces, the opponents its task reads, the
evaluation and the wall time. Opponents are trained first because a source task may read one (the ghost's
task reads Pac-Man's policy from ``--out``).
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from importlib.metadata import version
from pathlib import Path

import gymnasium as gym
import yaml

from sb3_nsr.envs.opponents import model_path, shipped_expert_dir, use_expert_dir
from sb3_nsr.registration import opponent_ids, policy_ids, team_tasks
from zoo.expert_quality import evaluate, shipped_policy
from zoo.hyperparams import UsageError
from zoo.user_tasks import add_task_arguments, import_task_modules

LIBRARIES = ("stable_baselines3", "torch", "gymnasium", "pettingzoo", "numpy", "mpe2", "sb3_nsr")


def train_one(env_id: str, out: Path, seed: int, n_timesteps: int, eval_episodes: int, task_arguments: list[str]) -> dict:
    """
    Train ``env_id`` with the zoo in a fresh process, then evaluate it and write the zip and its metadata.

    :param task_arguments: the ``--gym-packages`` / ``--layout`` arguments, passed on to the training process
    """
    command = [sys.executable, "-m", "zoo.train", "--algo", "dqn", "--env", env_id, "--seed", str(seed),
               "--eval-freq", "-1", "--expert-dir", str(out), "-v", "0", *task_arguments]  # fmt: skip
    if n_timesteps > 0:
        command += ["-n", str(n_timesteps)]
    with tempfile.TemporaryDirectory() as logs:
        start = time.perf_counter()
        result = subprocess.run([*command, "-f", logs], capture_output=True, text=True, env={**os.environ, "PYTHONHASHSEED": "0"})
        if result.returncode:
            raise RuntimeError(f"training {env_id} failed ({shlex.join(command)}):\n{result.stdout}{result.stderr}")
        seconds = time.perf_counter() - start
        run = Path(logs) / "dqn" / f"{env_id}_1"
        config = yaml.safe_load((run / env_id / "config.yml").read_text())
        target = model_path(env_id, out)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(run / f"{env_id}.zip", target)

    env = gym.make(env_id)
    metadata = {
        "env_id": env_id,
        "algo": "dqn",
        "command": shlex.join(["python", "-m", "zoo.train", *command[3:]]).replace(str(Path.cwd()) + "/", ""),
        "regenerate": shlex.join(["python", "-m", "zoo.train_experts", "--tasks", env_id, *task_arguments]),
        "n_timesteps": config.get("n_timesteps"),
        "seed": seed,
        "reads_policies": sorted(opponents_read(env_id)),
        "hyperparameters": config,
        "observation_space": repr(env.observation_space),
        "action_space": repr(env.action_space),
        "train_seconds": round(seconds, 1),
        "evaluation": evaluate(env_id, shipped_policy(env_id), eval_episodes),
        "versions": {"python": platform.python_version(), **{lib: version(lib.replace("_", "-")) for lib in LIBRARIES}},
    }
    env.close()
    with open(target.parent / "metadata.yml", "w") as f:
        yaml.safe_dump(metadata, f, sort_keys=False)
    return metadata


def opponents_read(env_id: str) -> set[str]:
    """The opponent ids whose policies ``env_id``'s task may read: those of the team tasks it is a source of."""
    return {opponent for task in team_tasks().values() if env_id in task.source_ids for opponent in task.opponents}


def stages(tasks: list[str], out: Path) -> list[list[str]]:
    """
    The tasks in two stages, the opponents first. A task left for the second stage must be able to read every
    policy it needs from ``out`` once the first stage is done: one that reads a missing policy is refused now.

    :raises UsageError: naming the task and the policy it misses
    """
    first = [env_id for env_id in tasks if env_id in opponent_ids()]
    second = [env_id for env_id in tasks if env_id not in first]
    for env_id in second:
        if opponents_read(env_id) <= set(first):
            continue
        try:
            gym.make(env_id).close()  # the task reads its opponents' policies when it is built
        except FileNotFoundError as error:
            raise UsageError(f"{env_id} reads a policy that is neither in --tasks nor in {out}: {error}") from None
    return [stage for stage in (first, second) if stage]


def selected(tasks: list[str] | None, teams: list[str] | None) -> list[str]:
    """``--tasks``, else what the ``--team`` tasks need (their opponents, then their sources), else every policy."""
    if tasks:
        return tasks
    try:
        return list(policy_ids(teams))
    except ValueError as error:
        raise UsageError(str(error)) from None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=None, help="where the policies are written (default: the shipped sb3_nsr/pretrained)")
    parser.add_argument("--tasks", nargs="+", default=None, help="the env ids whose policies to train")
    parser.add_argument("--team", nargs="+", default=None, help="train what these team ids need")
    parser.add_argument("--workers", type=int, default=2, help="training processes at once")
    parser.add_argument("--seed", type=int, default=0, help="training seed")
    parser.add_argument("-n", "--n-timesteps", type=int, default=-1, help="override every n_timesteps (smoke tests)")
    parser.add_argument("--eval-episodes", type=int, default=200, help="evaluation episodes for the metadata")
    add_task_arguments(parser)
    args = parser.parse_args(argv)
    out = args.out or shipped_expert_dir()
    task_arguments = [*(["--gym-packages", *args.gym_packages] if args.gym_packages else []),
                      *(["--layout", *map(str, args.layout)] if args.layout else [])]  # fmt: skip
    try:
        for line in import_task_modules(args.gym_packages, args.layout):
            print(line)
        tasks = selected(args.tasks, args.team)
        unknown = [env_id for env_id in tasks if env_id not in gym.registry]
        if unknown:
            raise UsageError(f"unknown env ids {unknown} (declared policies: {', '.join(policy_ids())})")
        # The tasks trained and evaluated here read their opponents from --out.
        use_expert_dir(out)
        plan = stages(tasks, out)
    except UsageError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2

    start = time.perf_counter()
    for stage in plan:
        print(f"Training {', '.join(stage)}", flush=True)
        with ThreadPoolExecutor(args.workers) as pool:
            jobs = {env_id: pool.submit(train_one, env_id, out, args.seed, args.n_timesteps, args.eval_episodes, task_arguments)
                    for env_id in stage}  # fmt: skip
            for env_id, job in jobs.items():
                result = job.result()["evaluation"]
                print(f"  {env_id}: success {100 * result['success_rate']:.0f}%, mean length {result['mean_length']:.1f} "
                      f"-> {model_path(env_id, out)}", flush=True)  # fmt: skip
    print(f"Done in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
