"""How good the trained policies are, beside a random and a scripted policy on the same episodes.

    python -m zoo.expert_quality [--episodes 200] [--expert-dir DIR] [--team TEAM-ID ...]
                                 [--gym-packages mymodule] [--layout map.txt]

Prints the Markdown tables of ``BENCHMARKS.md``: every policy of the declared team tasks (their opponents and
their agents' source tasks, :func:`sb3_nsr.register_team_task`; ``--team`` for some) beside a random one and
the hand-written one the task declares (``scripted_policies``: the shipped tasks declare one for each), with
the extra measures it declares (``policy_metrics``: Pac-Man's pellets); and where agents share a source task
and the team task declares their starts (``source_kwargs``: ``PacMan-v0``'s ghosts), each agent's expert from
its own start. Every policy plays the same seeded episodes of its task.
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
from sb3_nsr.registration import policy_ids, policy_metrics, scripted_policy, team_task, team_tasks
from zoo.hyperparams import UsageError
from zoo.runs import play_episode
from zoo.user_tasks import add_task_arguments, import_task_modules

Policy = Callable[[np.ndarray], int]


def evaluate(env_id: str, policy: Policy, n_episodes: int, seed: int = 0, **env_kwargs) -> dict[str, float]:
    """
    Play ``n_episodes`` episodes with seeds ``seed, seed + 1, ...``.

    :return: ``episodes``, ``success_rate``, ``mean_return``, ``std_return``, ``mean_length``, ``std_length`` and,
        for every extra measure its team task declares (``policy_metrics``: Pac-Man's pellets), ``mean_<name>``
    """
    env = gym.make(env_id, **env_kwargs)
    episodes = [play_episode(env, policy, seed + episode) for episode in range(n_episodes)]
    env.close()
    returns, lengths = [sum(e.rewards) for e in episodes], [len(e.rewards) for e in episodes]
    successes = [bool(e.last_info.get("is_success", e.terminated)) for e in episodes]
    result: dict[str, float] = {
        "episodes": n_episodes,
        "success_rate": float(np.mean(successes)),
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_length": float(np.mean(lengths)),
        "std_length": float(np.std(lengths)),
    }
    for name, measure in policy_metrics(env_id).items():
        result[f"mean_{name}"] = float(np.mean([measure(e.rewards) for e in episodes]))
    return result


def by_agent_start(team_id: str, policy: Policy, n_episodes: int, seed: int = 0) -> dict[str, dict[str, float]]:
    """
    A source task's policy started as each agent of ``team_id`` starts, for the agents that share a source and
    whose starts the task declares (``source_kwargs``: Pac-Man's ghosts share one expert, trained from random
    starts, and each starts from its own ``G``).
    """
    task = team_task(team_id)
    return {agent: evaluate(task.sources[agent], policy, n_episodes, seed, **kwargs) for agent, kwargs in task.source_kwargs.items()}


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
            cell += "".join(f", {result[f'mean_{name}']:.1f} {name}" for name in policy_metrics(env_id))
            cells.append(cell)
        print(f"| `{env_id}` | " + " | ".join(cells) + " |")
    for team_id in args.team or team_tasks():
        if team_task(team_id).source_kwargs:
            start_table(team_id, args.episodes)
    return 0


def start_table(team_id: str, n_episodes: int) -> None:
    """Each agent's expert from the agent's own start in ``team_id`` (:func:`by_agent_start`), beside the scripted
    policy of its source task."""
    task = team_task(team_id)
    for source_id in dict.fromkeys(task.sources[agent] for agent in task.source_kwargs):
        print(f"\nThe policies of `{source_id}`, started where each agent of `{team_id}` starts\n")
        print("| team agent | shipped DQN: success, mean return | scripted |")
        print("|---|---:|---:|")
        scripted = scripted_policy(source_id)
        expert = by_agent_start(team_id, shipped_policy(source_id), n_episodes)
        alike = by_agent_start(team_id, scripted, n_episodes) if scripted else {}
        for agent in (a for a in expert if task.sources[a] == source_id):
            cells = [f"{100 * r[agent]['success_rate']:.0f}%, {r[agent]['mean_return']:.1f}" if agent in r else "" for r in (expert, alike)]
            print(f"| `{agent}` | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    sys.exit(main())
