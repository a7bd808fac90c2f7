"""How good the trained policies are, beside a random and a scripted policy on the same episodes.

    python -m zoo.expert_quality [--episodes 200] [--expert-dir DIR] [--team TEAM-ID ...]
                                 [--gym-packages mymodule] [--layout map.txt]

Prints the Markdown tables of ``BENCHMARKS.md``: every policy of the declared team tasks (their opponents and
their agents' source tasks, :func:`sb3_nsr.register_team_task`; ``--team`` for some) beside a random one and
the hand-written one the task declares (``scripted_policies``: the shipped tasks declare one for each); and for ``PacMan-v0`` the ghost expert from each ghost's start in the
team task. Every policy plays the same seeded episodes of its task.
"Success" is what the task's agent wants: the episode's last ``info["is_success"]`` where the task reports
it (the prey and Pac-Man: not caught before the step limit), else termination (reaching the goal, catching
the prey or Pac-Man).
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable

import gymnasium as gym
import numpy as np

import sb3_nsr  # noqa: F401  (declares the shipped tasks)
from sb3_nsr.envs.opponents import shipped_policy as shipped_greedy_policy
from sb3_nsr.envs.opponents import use_expert_dir
from sb3_nsr.registration import policy_ids, scripted_policy
from zoo.hyperparams import UsageError
from zoo.runs import play_episode
from zoo.user_tasks import add_task_arguments, import_task_modules

Policy = Callable[[np.ndarray], int]


def evaluate(env_id: str, policy: Policy, n_episodes: int, seed: int = 0, **env_kwargs) -> dict[str, float]:
    """
    Play ``n_episodes`` episodes with seeds ``seed, seed + 1, ...``.

    :return: ``episodes``, ``success_rate``, ``mean_return``, ``std_return``, ``mean_length``, ``std_length`` and, for Pac-Man's
        own task, ``mean_pellets``
    """
    env = gym.make(env_id, **env_kwargs)
    episodes = [play_episode(env, policy, seed + episode) for episode in range(n_episodes)]
    returns, lengths = [sum(e.rewards) for e in episodes], [len(e.rewards) for e in episodes]
    successes = [bool(e.last_info.get("is_success", e.terminated)) for e in episodes]
    pellets = [sum(max(r, 0.0) for r in e.rewards) for e in episodes]
    env.close()
    result: dict[str, float] = {
        "episodes": n_episodes,
        "success_rate": float(np.mean(successes)),
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_length": float(np.mean(lengths)),
        "std_length": float(np.std(lengths)),
    }
    if env_id == "PacManPlayer-v0":
        result["mean_pellets"] = float(np.mean(pellets))
    return result


def by_team_ghost_start(policy: Policy, n_episodes: int, seed: int = 0) -> dict[str, dict[str, float]]:
    """
    A ghost policy in the ghost's source task, started from each ghost's start in ``PacMan-v0``.

    Both ghosts of the team share one expert, trained from random starts; the source task with
    ``ghost_starts=(i,)`` is the same world seen from ghost ``i``'s start.
    """
    team = gym.make("PacMan-v0").unwrapped.parallel_env
    return {
        agent: evaluate("PacManSingleGhost-v0", policy, n_episodes, seed, ghost_starts=(start,))
        for agent, start in zip(team.possible_agents, team.ghost_starts)
    }


def shipped_policy(env_id: str) -> Policy:
    """The greedy policy of the shipped zip (read with numpy, as the tasks read their opponents)."""
    image = gym.make(env_id).observation_space.dtype == np.uint8  # SB3 divides uint8 images by 255
    return shipped_greedy_policy(env_id, normalize_images=image)


def random_policy(env_id: str, seed: int = 0) -> Policy:
    n_actions = int(gym.make(env_id).action_space.n)
    rng = np.random.default_rng(seed)
    return lambda obs: int(rng.integers(n_actions))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=200, help="episodes per policy")
    parser.add_argument("--expert-dir", default=None, help="folder of the policies (default: the shipped sb3_nsr/pretrained)")
    parser.add_argument("--team", nargs="+", default=None, help="only the policies these team ids need")
    add_task_arguments(parser)
    args = parser.parse_args(argv)
    try:
        import_task_modules(args.gym_packages, args.layout)
        policies = policy_ids(args.team)
    except (UsageError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.expert_dir:
        use_expert_dir(args.expert_dir)

    print(f"{args.episodes} episodes per policy, seeds 0-{args.episodes - 1}\n")
    print("| task | trained DQN: success, mean length | scripted | random |")
    print("|---|---:|---:|---:|")
    for env_id in policies:
        cells = []
        for policy in (shipped_policy(env_id), scripted_policy(env_id), random_policy(env_id)):
            if policy is None:
                cells.append("")
                continue
            result = evaluate(env_id, policy, args.episodes)
            cell = f"{100 * result['success_rate']:.0f}%, {result['mean_length']:.1f}"
            if "mean_pellets" in result:
                cell += f", {result['mean_pellets']:.1f} pellets"
            cells.append(cell)
        print(f"| `{env_id}` | " + " | ".join(cells) + " |")
    if "PacManSingleGhost-v0" in policies:
        ghost_table(args.episodes)
    return 0


def ghost_table(n_episodes: int) -> None:
    """The ghost expert from each ghost's start in ``PacMan-v0``, beside the scripted chaser."""
    print("\nThe ghosts' policies in `PacManSingleGhost-v0`, started where each ghost of `PacMan-v0` starts\n")
    print("| team agent | shipped DQN: capture, mean return | scripted |")
    print("|---|---:|---:|")
    ghost = "PacManSingleGhost-v0"
    expert, scripted = (by_team_ghost_start(policy, n_episodes) for policy in (shipped_policy(ghost), scripted_policy(ghost)))
    for agent in expert:
        cells = [f"{100 * r[agent]['success_rate']:.0f}%, {r[agent]['mean_return']:.1f}" for r in (expert, scripted)]
        print(f"| `{agent}` | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    sys.exit(main())
