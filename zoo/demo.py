"""The project's main job in one command: an NSR-QMIX team learns the two-robot doorway grid world.

    python -m zoo.demo [--algo nsr_qmix|nsr_vdn|qmix|vdn] [--budget STEPS] [--seed 0]

The two robots start from the shipped single-robot experts (``sb3_nsr/pretrained``). NSR-QMIX first fits its N-step
return model under the experts, then learns as QMIX while the router lets the experts act wherever the
team task looks like their own (the paper's Algorithm 2). Training stops as soon as the greedy team solves
the task (both robots at their goals, no collision: team return 20), or at the budget. The end prints what a
person wants to know: the greedy return, the steps it took (the NSR phase included), the fraction of routed
steps, the greedy episode as text, the team's return without its experts (router off), a random team for comparison, and where the similarity picture (D per
cell for each robot, the paper's Figure 5a) was written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import StopTrainingOnRewardThreshold

from sb3_nsr import team_task
from wrappers.info_keys import TEAM
from zoo.callbacks import RoutedEvalCallback
from zoo.runs import play_episode, shipped_run, team_returns

ENV_ID = "GridWorldMap1-v0"


def play(model, vec_env, seed: int = 0) -> tuple[float, int, float, list[str]]:
    """One greedy episode on a (routed) VecEnv's one env: return, length, routed fraction, text frames."""
    frames: list[str] = []
    episode = play_episode(vec_env.envs[0], lambda obs: model.predict(obs, deterministic=True)[0], seed,
                           watch=lambda env: frames.append(env.render()))  # fmt: skip
    routed = [bool(np.any(info.get("routed", False))) for info in episode.infos]
    return sum(episode.rewards), len(routed), float(np.mean(routed)), frames


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=["nsr_qmix", "nsr_vdn", "qmix", "vdn"], default="nsr_qmix")
    parser.add_argument("--budget", type=int, default=None, help="most env steps to train (default: the yaml's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--figures", type=Path, default=Path("logs/demo"), help="where the picture goes")
    args = parser.parse_args(argv)
    th.set_num_threads(1)

    overrides = {"n_timesteps": args.budget} if args.budget else {}
    shipped = shipped_run(args.algo, ENV_ID, args.seed, overrides)
    model, budget = shipped.model, shipped.n_timesteps
    transfer = hasattr(model, "configure_router")
    eval_env = shipped.make_eval_env(args.seed, render_mode="ansi")
    task = team_task(ENV_ID)
    solved_return = task.solved_return
    solved = StopTrainingOnRewardThreshold(reward_threshold=task.solved_threshold)
    evaluation = RoutedEvalCallback(
        eval_env, callback_on_new_best=solved, eval_freq=max(1_000 // shipped.n_envs, 1), n_eval_episodes=1, verbose=0
    )
    name = args.algo.upper().replace("_", "-")
    print(f"Training {name} on {ENV_ID} (two robots, one doorway), hyperparameters from hyperparams/{args.algo}.yml"
          f"{', experts from sb3_nsr/pretrained' if transfer else ''}, at most {budget:,} steps:")  # fmt: skip
    model.learn(budget, callback=evaluation, progress_bar=True)

    if transfer:
        model.configure_router(eval_env)
    team_return, length, routed, frames = play(model, eval_env)
    random_returns = team_returns(ENV_ID, "random", action_seed=args.seed)
    print(f"\nGreedy {name} episode, first and last frames (1, 2: robots; a, b: their goals):")
    print(frames[0], "\n", frames[-1], sep="")
    verdict = "solved" if team_return == solved_return else "not solved"
    print(f"\n  greedy team return: {team_return:.0f} of {solved_return:.0f} ({verdict}), episode length {length}")
    if transfer and not model.nsr_fitted:  # a budget inside the NSR phase: nothing routed or learned yet
        print(f"  training steps taken: {model.num_timesteps:,}, all in the NSR phase (at most {model.nsr_steps:,} steps)")
    else:
        print(f"  training steps taken: {model.num_timesteps:,}" + (f" (the first {model.nsr_phase_steps:,} fit the NSR model)" if transfer else ""))
    if transfer and model.nsr_fitted:
        print(f"  routed steps (experts acting): {100 * model.routed_fraction:.0f}% of the agents' steps in training "
              f"after the NSR phase, {100 * routed:.0f}% of the greedy episode's steps")  # fmt: skip
        eval_env.env_method("set_mode", TEAM)  # every action the team's: what it does without its experts
        alone_return, alone_length, _, _ = play(model, eval_env)
        print(f"  the team alone (router off): return {alone_return:.0f}, episode length {alone_length}")
        from zoo.similarity import write_similarity

        picture = write_similarity(model, ENV_ID, args.figures)
        print(f"  similarity picture (D per cell for each robot, the paper's Figure 5a): {picture}")
    print(f"  random team, 100 episodes: {np.mean(random_returns):.1f} +- {np.std(random_returns):.1f}")


if __name__ == "__main__":
    main()
