"""Training throughput of the team learners, beside SB3's DQN, with where the time goes.

    python -m zoo.throughput [--steps 20000] [--rounds 3] [--compile]

Markdown tables, one torch thread, one process (the ones in ``BENCHMARKS.md``):

1. env steps per second, learning included, of VDN and QMIX on ``GridWorldMap1-v0`` and ``PredatorPrey-v0``
   beside SB3's ``DQN`` on the matching source task, all with the same network (MLP 64-64), batch size
   (32), train frequency (every 4 steps) and optimizer (Adam, fused), measured in one run: ``--rounds``
   rounds of the three, one after another, so that a slow spell of a shared machine falls on all three of a
   round; the table gives each learner's median and the median and range of the rounds' ratios;
2. QMIX on ``PredatorPrey-v0`` at the reference implementation's sampling rate of 32 sampled transitions per
   env step (``train_freq=25, batch_size=800``), against the task's own random-action step rate, with the
   time split into acting, env, updates and the rest of SB3's loop, and the same loop without updates
   (``gradient_steps=0``); what that leaves for the updates, against this core's matrix-product rate;
3. with ``--compile``: the milliseconds of one VDN and QMIX update with the loss eager and through
   ``torch.compile`` (Inductor's C++ backend; needs a C++ compiler).
"""

from __future__ import annotations

import argparse
import functools
import time
from collections import defaultdict

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from torch.utils.flop_counter import FlopCounterMode

from sb3_nsr import QMIX, VDN

PAIRS = {"GridWorldMap1-v0": "GridWorldMap1Robot1-v0", "PredatorPrey-v0": "PredatorPreySingle-v0"}


def timed(totals: dict[str, float], key: str, method):
    """Wrap ``method`` so that the seconds spent inside it add up in ``totals[key]``."""

    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return method(*args, **kwargs)
        finally:
            totals[key] += time.perf_counter() - start

    return wrapper


def train_and_time(algo, env_id: str, n_steps: int, **kwargs) -> tuple[float, dict[str, float], BaseAlgorithm]:
    """Steps per second of ``algo`` learning ``n_steps`` on ``env_id``, the seconds spent per part, and the model."""
    totals: dict[str, float] = defaultdict(float)
    model = algo("MlpPolicy", make_vec_env(env_id, n_envs=1, seed=0), seed=0, **kwargs)
    model.train = timed(totals, "updates", model.train)
    model._sample_action = timed(totals, "acting", model._sample_action)
    model.env.step_wait = timed(totals, "env", model.env.step_wait)
    start = time.perf_counter()
    model.learn(n_steps)
    totals["total"] = time.perf_counter() - start
    return n_steps / totals["total"], dict(totals), model


def update_flops(model: BaseAlgorithm) -> int:
    """Floating-point operations of the matrix products in one gradient step of ``model``, forward and backward."""
    with FlopCounterMode(display=False) as counter:
        model.compute_loss(model.replay_buffer.sample(model.batch_size)).backward()
    model.policy.optimizer.zero_grad()
    return counter.get_total_flops()


def matmul_gflops(rows: int, inner: int, cols: int, n_products: int = 200) -> float:
    """This core's rate on one float32 product of a (rows, inner) by an (inner, cols) matrix, best of 5 timings."""
    left, right = th.randn(rows, inner), th.randn(inner, cols)
    best = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(n_products):
            th.mm(left, right)
        best = min(best, (time.perf_counter() - start) / n_products)
    return 2 * rows * inner * cols / best / 1e9


def median_and_range(ratios: np.ndarray) -> str:
    """The rounds' ratios as ``median (lowest-highest)``."""
    return f"{np.median(ratios):.2f} ({ratios.min():.2f}-{ratios.max():.2f})"


def update_milliseconds(algo, env_id: str, compiled: bool, n_updates: int = 300, **kwargs) -> float:
    """
    Milliseconds per gradient step of ``algo`` on ``env_id`` after 2,000 steps of learning, with its loss
    eager or through ``torch.compile`` (the first updates, where compilation happens, are not timed).
    """
    model = algo("MlpPolicy", make_vec_env(env_id, n_envs=1, seed=0), seed=0, **kwargs)
    model.learn(2_000)
    if compiled:
        model.compute_loss = th.compile(model.compute_loss, dynamic=False)
    model.train(20, model.batch_size)
    start = time.perf_counter()
    model.train(n_updates, model.batch_size)
    return (time.perf_counter() - start) / n_updates * 1e3


def random_steps_per_second(env_id: str, n_steps: int) -> float:
    env = make_vec_env(env_id, n_envs=1, seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample()[None] for _ in range(n_steps)]
    env.reset()
    start = time.perf_counter()
    for action in actions:
        env.step(action)
    return n_steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000, help="env steps per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of the VDN / QMIX / DQN measurements")
    parser.add_argument("--compile", action="store_true", help="also time one update with torch.compile of the loss")
    args = parser.parse_args()
    th.set_num_threads(1)

    common = dict(learning_starts=1_000, batch_size=32, train_freq=4, policy_kwargs=dict(net_arch=[64, 64]))
    print(f"Training throughput, {args.steps} env steps each, {args.rounds} rounds, 1 torch thread, n_envs=1 "
          f"(MLP 64-64, batch 32, train_freq 4, learning_starts 1000)\n")
    print("| team task | VDN steps/s | QMIX steps/s | DQN steps/s (source task) | VDN / DQN | QMIX / DQN |")
    print("|---|---:|---:|---:|---:|---:|")
    # The team policies default to Adam's fused kernel; DQN gets the same optimizer for a fair comparison.
    dqn_kwargs = {**common, "policy_kwargs": {**common["policy_kwargs"], "optimizer_kwargs": {"fused": True}}}
    for team_id, source_id in PAIRS.items():
        rates = defaultdict(list)
        for _ in range(args.rounds):
            rates["VDN"].append(train_and_time(VDN, team_id, args.steps, **common)[0])
            rates["QMIX"].append(train_and_time(QMIX, team_id, args.steps, **common)[0])
            rates["DQN"].append(train_and_time(DQN, source_id, args.steps, **dqn_kwargs)[0])
        vdn, qmix, dqn = (float(np.median(rates[name])) for name in ("VDN", "QMIX", "DQN"))
        ratios = {name: np.divide(rates[name], rates["DQN"]) for name in ("VDN", "QMIX")}
        spread = {name: median_and_range(r) for name, r in ratios.items()}
        print(f"| `{team_id}` | {vdn:,.0f} | {qmix:,.0f} | {dqn:,.0f} (`{source_id}`) | {spread['VDN']} | {spread['QMIX']} |")

    # At the reference's sampling rate, against the task's random-action rate and against the same loop with
    # gradient_steps=0, which acts greedily (after learning_starts) but never updates: what that loop costs is
    # what no update, however fast, can win back. Rounds again, for the machine's slow spells.
    env_id = "PredatorPrey-v0"
    reference = dict(learning_starts=1_000, batch_size=800, train_freq=25, policy_kwargs=dict(net_arch=[64, 64]))
    measured = defaultdict(list)
    for _ in range(args.rounds):
        measured["random"].append(random_steps_per_second(env_id, args.steps))
        rate, parts, model = train_and_time(QMIX, env_id, args.steps, **reference)
        measured["training"].append(rate)
        for key in ("acting", "env", "updates"):
            measured[key].append(parts[key] / parts["total"])
        measured["rest"].append(1 - sum(measured[key][-1] for key in ("acting", "env", "updates")))
        measured["no updates"].append(train_and_time(QMIX, env_id, args.steps, **{**reference, "gradient_steps": 0})[0])
    median = {key: float(np.median(values)) for key, values in measured.items()}
    ratio = {key: np.divide(measured[key], measured["random"]) for key in ("training", "no updates")}
    spread = {key: median_and_range(r) for key, r in ratio.items()}
    print(f"\nQMIX on `{env_id}` at 32 sampled transitions per env step (train_freq 25, batch 800), {args.rounds} rounds:\n")
    print("| random-action env steps/s | QMIX training steps/s | ratio | acting | env | updates | rest of SB3's loop "
          "| without updates, steps/s | ratio |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    shares = " | ".join(f"{100 * median[key]:.0f}%" for key in ("acting", "env", "updates", "rest"))
    print(f"| {median['random']:,.0f} | {median['training']:,.0f} | {spread['training']} | {shares} | "
          f"{median['no updates']:,.0f} | {spread['no updates']} |")

    budget_us = 2e6 / np.asarray(measured["random"])  # a step's time at 0.5x the random-action rate
    loop_us = 1e6 / np.asarray(measured["no updates"])
    left_ms = float(np.median(budget_us - loop_us)) * reference["train_freq"] / 1e3
    flops = update_flops(model)
    rows, width = reference["batch_size"] * model.action_space.nvec.size, reference["policy_kwargs"]["net_arch"][0]
    needed = f"would need {flops / left_ms / 1e6:,.0f} GFLOP/s" if left_ms > 0 else "have no time left at all"
    print(f"\nAt 0.5x the random-action rate a step may take {np.median(budget_us):.0f} us; the loop without updates "
          f"takes {np.median(loop_us):.0f} us (medians). That leaves {left_ms:.2f} ms (median of the rounds) for each "
          f"update of {reference['batch_size']} transitions. Its matrix products ({flops / 1e6:.0f} MFLOP, counted by "
          f"torch) {needed}; this core does {matmul_gflops(rows, width, width):.0f} GFLOP/s on the "
          f"update's largest product ({rows} x {width} by {width} x {width}, float32).")

    if args.compile:
        print("\nMilliseconds per update (batch 32), the loss eager or through `torch.compile`:\n")
        print("| team task | VDN eager | VDN compiled | QMIX eager | QMIX compiled |")
        print("|---|---:|---:|---:|---:|")
        for team_id in PAIRS:
            times = [update_milliseconds(algo, team_id, compiled, **common) for algo in (VDN, QMIX) for compiled in (False, True)]
            print(f"| `{team_id}` | " + " | ".join(f"{t:.2f}" for t in times) + " |")


if __name__ == "__main__":
    main()
