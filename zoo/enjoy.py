"""Play a trained agent greedily, the rl-baselines3-zoo way; print each episode, optionally record a GIF.

    python -m zoo.enjoy --algo vdn --env GridWorldMap1-v0 -f logs --exp-id 0 -n 500 --gif doorway.gif
    python -m zoo.enjoy --algo nsr_qmix --env GridWorldMap1-v0 --team-alone   # the team without its experts
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sb3_nsr.envs.opponents import use_expert_dir
from wrappers.info_keys import TEAM
from zoo.cli import Parser, StoreDict, exit_status
from zoo.hyperparams import UsageError
from zoo.runs import EnvMethods, play_episode
from zoo.user_tasks import add_task_arguments, import_task_modules


def get_parser() -> Parser:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add = parser.add_argument
    add("--algo", required=True, help="algorithm of zoo.registry.ALGOS")
    add("--env", required=True, help="environment id")
    add("-f", "--log-folder", default="logs", help="log folder (as given to zoo.train)")
    add("--exp-id", type=int, default=0, help="run id: logs/<algo>/<env>_<exp-id>/ (0: the latest)")
    add("--load-best", action="store_true", default=False, help="load best_model.zip (EvalCallback's)")
    add("--load-checkpoint", type=int, default=None, help="load the checkpoint rl_model_<N>_steps.zip")
    add("-n", "--n-timesteps", type=int, default=1000, help="number of steps to play")
    add("--gif", default=None, help="write the frames (render_mode='rgb_array') to this GIF file")
    add("--seed", type=int, default=0, help="seed of the first reset")
    add("--no-render", action="store_true", default=False, help="do not render")
    add("--team-alone", action="store_true", default=False, help="an NSR learner's team without its experts "
        "(router off): what is deployed without them (default: the routed policy, as trained and evaluated)")
    add("--env-kwargs", nargs="+", action=StoreDict, help="keyword arguments of gym.make (k:v ...), over config.yml's")
    add("--device", default="auto", help="PyTorch device")
    add("--expert-dir", default=None, help="folder of the experts and opponents (default: the shipped sb3_nsr/pretrained)")
    add_task_arguments(parser)
    return parser


def find_run(log_folder: Path, algo: str, env_id: str, exp_id: int) -> Path:
    parent = log_folder / algo
    runs = {int(m[1]): p for p in (parent.iterdir() if parent.is_dir() else [])
            if (m := re.fullmatch(re.escape(env_id) + r"_(\d+)", p.name))}  # fmt: skip
    if not runs:
        raise UsageError(f"no run of {algo} on {env_id} under {str(parent)!r}")
    exp_id = exp_id or max(runs)
    if exp_id not in runs:
        raise UsageError(f"no run {env_id}_{exp_id} under {str(parent)!r} (there are: {', '.join(map(str, sorted(runs)))})")
    return runs[exp_id]


def model_path(run: Path, env_id: str, load_best: bool, checkpoint: int | None) -> Path:
    name = "best_model.zip" if load_best else f"rl_model_{checkpoint}_steps.zip" if checkpoint is not None else f"{env_id}.zip"
    path = run / name
    if not path.is_file():
        zips = ", ".join(sorted(p.name for p in run.glob("*.zip"))) or "none"
        raise UsageError(f"no {name} in {str(run)!r} (zips there: {zips})")
    return path


def play(args: Any) -> list[tuple[float, int]]:
    import yaml
    from stable_baselines3.common.utils import check_for_correct_spaces

    import_task_modules(args.gym_packages, args.layout)
    from zoo import hyperparams as hp
    from zoo.exp_manager import check_env_id, get_algo, make_env

    entry = get_algo(args.algo)
    check_env_id(args.env)
    run = find_run(Path(args.log_folder), args.algo, args.env, args.exp_id)
    path = model_path(run, args.env, args.load_best, args.load_checkpoint)
    config_path = run / args.env / "config.yml"
    config = yaml.safe_load(config_path.read_text()) if config_path.is_file() else {}
    env_kwargs = {**(config.get("env_kwargs") or {}), **(args.env_kwargs or {})}
    wrapper = hp.EnvWrapper(hp.wrapper_list(config.get("env_wrapper")))

    render_mode = "rgb_array" if args.gif else None
    probe = make_env(args.env, **env_kwargs)
    if not args.gif and not args.no_render:
        if "human" in probe.metadata.get("render_modes", []):
            render_mode = "human"
        else:
            print(f"{args.env} has no 'human' render mode; use --gif out.gif to see it")
    probe.close()
    try:
        env = wrapper(make_env(args.env, render_mode=render_mode, **env_kwargs))
    except Exception as exc:
        raise UsageError(f"cannot make {args.env} with env_kwargs {env_kwargs}: {exc}") from None
    try:
        model = entry.algo_class.load(path, device=args.device)
        check_for_correct_spaces(env, model.observation_space, model.action_space)
    except Exception as exc:
        raise UsageError(f"cannot play {str(path)!r} on {args.env}: {exc}") from None
    if hasattr(model, "configure_router"):  # NSR-VFT: play the routed policy, as in training and evaluation
        try:
            model.configure_router(EnvMethods(env))
            if args.team_alone:
                env.get_wrapper_attr("set_mode")(TEAM)
            mode = env.get_wrapper_attr("mode")
        except Exception as exc:  # no NSRRouter in the config's env_wrapper
            raise UsageError(f"cannot route {str(path)!r} on {args.env} (env_wrapper {config.get('env_wrapper')!r}): {exc}") from None
        print(f"Router: mode {mode!r}, tau {env.get_wrapper_attr('tau')}, rule {env.get_wrapper_attr('rule')!r}")

    print(f"Playing {path} on {args.env} for {args.n_timesteps} steps")
    frames, episodes, steps, seed = [], [], 0, args.seed
    watch = (lambda played: frames.append(played.render())) if args.gif else None
    while steps < args.n_timesteps:
        episode = play_episode(env, lambda obs: model.predict(obs, deterministic=True)[0], seed, args.n_timesteps - steps, watch)
        steps, seed = steps + len(episode.rewards), None  # the first episode is seeded, the next ones go on from it
        if episode.ended:
            episodes.append((sum(episode.rewards), len(episode.rewards)))
            end = "terminated" if episode.terminated else "truncated"
            print(f"Episode {len(episodes)}: return {episodes[-1][0]:.2f}, length {episodes[-1][1]} ({end})")
    env.close()
    if episodes:
        returns, lengths = np.array(episodes).T
        print(f"{len(episodes)} episodes: mean return {returns.mean():.2f} +/- {returns.std():.2f}, mean length {lengths.mean():.1f}")
    else:
        print(f"No episode ended within {args.n_timesteps} steps (pass a larger -n)")
    if args.gif:
        write_gif(frames, Path(args.gif), fps=env.metadata.get("render_fps", 10))
        print(f"Wrote {len(frames)} frames to {args.gif}")
    return episodes


def write_gif(frames: list[np.ndarray], path: Path, fps: float) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def main(argv: list[str] | None = None) -> int:
    args = get_parser().parse_args(argv)
    import torch as th

    th.set_num_threads(1)
    if args.expert_dir:
        use_expert_dir(args.expert_dir)
    return exit_status(lambda: play(args), UsageError)


if __name__ == "__main__":
    sys.exit(main())
