"""Regenerate every shipped policy from scratch: the opponents first, then the experts trained against them.

    python -m zoo.train_experts [--out zoo/experts] [--tasks ID ...] [--workers 2] [--seed 0]

Each policy is an SB3 ``DQN`` trained by ``python -m zoo.train --algo dqn`` with its entry of
``hyperparams/dqn.yml``, then evaluated (``zoo.expert_quality.evaluate``) and written to
``<out>/<env-id>/<env-id>.zip`` with ``metadata.yml`` beside it: the command, steps, seed, hyperparameters,
library versions, spaces, what it was trained against, the evaluation and the wall time.

Order: the prey (``PredatorPreyEscape-v0``), Pac-Man (``PacManPlayer-v0``), the grid-world experts and the
adversary expert (``PredatorPreySingle-v0``, whose prey moves at random) do not depend on anything and are
trained first; the ghost expert (``PacManSingleGhost-v0``) is trained against the Pac-Man just written to
``--out``.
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

from sb3_nsr.envs.opponents import SHIPPED_EXPERT_DIR, model_path, use_expert_dir
from zoo.expert_quality import SHIPPED, TRAINED_AGAINST, evaluate, shipped_policy

# Which shipped policy each task's dynamics use; it must be trained (or present in --out) first.
DEPENDS_ON = {"PacManSingleGhost-v0": "PacManPlayer-v0"}
LIBRARIES = ("stable_baselines3", "torch", "gymnasium", "pettingzoo", "numpy", "mpe2", "sb3_nsr")


def train_one(env_id: str, out: Path, seed: int, n_timesteps: int, eval_episodes: int) -> dict:
    """Train ``env_id`` with the zoo in a fresh process, then evaluate it and write the zip and its metadata."""
    command = [sys.executable, "-m", "zoo.train", "--algo", "dqn", "--env", env_id, "--seed", str(seed),
               "--eval-freq", "-1", "--expert-dir", str(out), "-v", "0"]  # fmt: skip
    if n_timesteps > 0:
        command += ["-n", str(n_timesteps)]
    with tempfile.TemporaryDirectory() as logs:
        start = time.perf_counter()
        subprocess.run([*command, "-f", logs], check=True, env={**os.environ, "PYTHONHASHSEED": "0"})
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
        "regenerate": f"python -m zoo.train_experts --tasks {env_id}",
        "n_timesteps": config.get("n_timesteps"),
        "seed": seed,
        "trained_against": TRAINED_AGAINST.get(env_id, "nobody (alone in its world)"),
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


def stages(tasks: list[str], out: Path) -> list[list[str]]:
    """The tasks in two stages: what nothing depends on, then what depends on a policy of the first stage."""
    for env_id in tasks:
        needed = DEPENDS_ON.get(env_id)
        if needed and needed not in tasks and not model_path(needed, out).is_file():
            raise SystemExit(
                f"error: {env_id} is trained against {needed}'s policy, which is neither in --tasks nor in {out}"
            )
    return [stage for stage in ([t for t in tasks if t not in DEPENDS_ON], [t for t in tasks if t in DEPENDS_ON]) if stage]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=SHIPPED_EXPERT_DIR, help="where the policies are written")
    parser.add_argument("--tasks", nargs="+", default=list(SHIPPED), choices=SHIPPED, help="which policies")
    parser.add_argument("--workers", type=int, default=2, help="training processes at once")
    parser.add_argument("--seed", type=int, default=0, help="training seed")
    parser.add_argument("-n", "--n-timesteps", type=int, default=-1, help="override every n_timesteps (smoke tests)")
    parser.add_argument("--eval-episodes", type=int, default=200, help="evaluation episodes for the metadata")
    args = parser.parse_args(argv)
    # The tasks trained and evaluated here read their opponents from --out.
    use_expert_dir(args.out)

    start = time.perf_counter()
    for stage in stages(args.tasks, args.out):
        print(f"Training {', '.join(stage)}", flush=True)
        with ThreadPoolExecutor(args.workers) as pool:
            jobs = {env_id: pool.submit(train_one, env_id, args.out, args.seed, args.n_timesteps, args.eval_episodes) for env_id in stage}
            for env_id, job in jobs.items():
                result = job.result()["evaluation"]
                print(f"  {env_id}: success {100 * result['success_rate']:.0f}%, mean length {result['mean_length']:.1f} "
                      f"-> {model_path(env_id, args.out)}", flush=True)  # fmt: skip
    print(f"Done in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
