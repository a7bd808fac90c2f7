"""Raw speed of every team task through the joint adapter, beside bare mpe2 ``simple_tag``.

Random joint actions, resets included, one process on one core::

    python -m measure.env_speed --steps 20000

prints a Markdown table (the one in ``BENCHMARKS.md``).
"""

from __future__ import annotations

import argparse
import platform
import time

import gymnasium as gym
import numpy as np

import sb3_nsr


def team_steps_per_second(env_id: str, n_steps: int, seed: int = 0) -> float:
    env = gym.make(env_id)
    env.action_space.seed(seed)
    actions = np.stack([env.action_space.sample() for _ in range(n_steps)])
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def bare_simple_tag_steps_per_second(n_steps: int, seed: int = 0) -> float:
    # The module behind simple_tag_v3 (mpe2 1.1) and simple_tag_v4 (mpe2 1.2) alike.
    from mpe2.simple_tag import simple_tag

    env = simple_tag.parallel_env(continuous_actions=False)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    agents = list(env.possible_agents)
    actions = rng.integers(0, 5, size=(n_steps, len(agents)))
    start = time.perf_counter()
    for row in actions:
        env.step(dict(zip(agents, row.tolist())))
        if not env.agents:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000, help="joint steps per task")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many timings per task")
    args = parser.parse_args()

    rates = {env_id: max(team_steps_per_second(env_id, args.steps) for _ in range(args.repeats)) for env_id in sb3_nsr.team_tasks()}
    bare = max(bare_simple_tag_steps_per_second(args.steps) for _ in range(args.repeats))

    print(f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, {args.steps} steps, best of {args.repeats}")
    print("| task (through `JointEnv`) | joint steps/s |")
    print("|---|---:|")
    for env_id, rate in rates.items():
        print(f"| `{env_id}` | {rate:,.0f} |")
    print(f"| bare mpe2 `simple_tag` (4 agents, random) | {bare:,.0f} |")
    ratio = bare / rates["PredatorPrey-v0"]
    print(f"\n`PredatorPrey-v0` takes {ratio:.2f}x the time per step of bare `simple_tag` (goal: at most 1.3x)")


if __name__ == "__main__":
    main()
