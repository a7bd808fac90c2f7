"""Training throughput of the team learners: this checkout against an older one, in the same run.

    python -m measure.throughput [--baseline ff6a7fd] [--steps 20000] [--rounds 5] [--json rounds.json]
    python -m measure.throughput --dqn [--steps 20000] [--rounds 3] [--json rounds.json]
    python -m measure.throughput --seed-batch 5 [--steps 20000] [--rounds 3] [--json rounds.json]
    python -m measure.throughput --table rounds.json

Markdown tables, one torch thread per process (the ones in ``BENCHMARKS.md``). With ``--json`` every round's
measurements go to that file too, rewritten as each row finishes, with the command and the machine; ``--table``
prints the table of such a file again, measuring nothing, so that a table in ``BENCHMARKS.md`` is made from the
file committed beside it (``benchmarks/throughput/``).

Against ``--baseline`` (a commit, extracted with ``git archive`` into ``.throughput/<commit>/``, or any
checkout with ``--baseline-dir``), each measurement a fresh process of ``measure/throughput_probe.py``, rounds in
turns (baseline first in odd rounds, this checkout first in even ones), so that both sides share the
machine's slow spells; the tables give each side's median and the median and range of the rounds' ratios:

1. env steps per second of ``qmix`` and ``nsr_qmix`` learning ``GridWorldMap1-v0`` at their shipped
   hyperparameters (the yaml entries, each checkout its own: 4 envs, batch 64, an update per env step of the
   VecEnv); ``--steps`` steps each, so NSR-QMIX's first 10,000 are its NSR phase. This checkout's NSR-QMIX runs
   the paper's NSR-VFT (``zoo.benchmark.PAPER_NSR_VFT``): its entry has since gained an NSR phase that ends early
   and the imitation margin, which change what a run computes, and the row measures the code, not the entry;
2. the same for ``qmix`` on ``PredatorPrey-v0`` (an MLP 64-64 shared by the three agents);
3. milliseconds per update of ``qmix`` on ``PredatorPrey-v0`` at EPyMARL's sampling rate, 32 sampled
   transitions per env step (one env, ``train_freq=25``, ``batch_size=800``).

With ``--seed-batch K``: one run alone against K runs (seeds 0 to K-1) as one seed batch in one process
(:class:`sb3_nsr.common.seed_batch.SeedBatch`), each at the shipped hyperparameters, in turns: the ratio of their
wall times (issue 32's goal: at most 2 for K = 5) and the throughput per run that gives.

With ``--dqn``: VDN and QMIX beside SB3's DQN on the matching source task, all with an MLP 64-64, batch 32,
train_freq 4 and Adam's fused kernel, in rounds of the three in one process.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from torch.utils.flop_counter import FlopCounterMode

from sb3_nsr import QMIX, VDN, team_task
from zoo.benchmark import PAPER_NSR_VFT, code_version
from measure.throughput_probe import timed

ROOT = Path(__file__).resolve().parent.parent
PROBE = ROOT / "measure" / "throughput_probe.py"
#: The team tasks timed, each beside DQN on its first agent's source task.
TEAM_IDS = ("GridWorldMap1-v0", "PredatorPrey-v0")
#: The settings of that comparison, the same for the three learners.
DQN_COMPARISON = dict(learning_starts=1_000, batch_size=32, train_freq=4, policy_kwargs=dict(net_arch=[64, 64]))
#: ``-params`` that give this checkout's NSR learners the entries of ff6a7fd: the paper's fixed NSR phase, no margin.
PAPER_NSR_PARAMS = [f"{key}:{value}" for key, value in PAPER_NSR_VFT.items()]
#: What is compared against the baseline: a label, the probe's arguments (both sides), the ``-params`` of this
#: checkout's side only, and the measure read from the probe's output.
COMPARISONS = (
    ("QMIX on `GridWorldMap1-v0`, shipped hyperparameters", ["--algo", "qmix", "--env", "GridWorldMap1-v0"], [],
     "steps_per_second"),
    ("NSR-QMIX on `GridWorldMap1-v0`, shipped hyperparameters (the paper's NSR phase)",
     ["--algo", "nsr_qmix", "--env", "GridWorldMap1-v0"], PAPER_NSR_PARAMS, "steps_per_second"),
    ("QMIX on `PredatorPrey-v0`, shipped hyperparameters", ["--algo", "qmix", "--env", "PredatorPrey-v0"], [],
     "steps_per_second"),
    ("QMIX on `PredatorPrey-v0`, batch 800 every 25 steps",
     ["--algo", "qmix", "--env", "PredatorPrey-v0", "-params", "n_envs:1", "batch_size:800", "train_freq:25"], [], "update_ms"),
)  # fmt: skip


def extracted_checkout(commit: str) -> Path:
    """``commit`` of this repository as files under ``.throughput/<commit>/`` (extracted once)."""
    target = ROOT / ".throughput" / commit
    if not (target / "sb3_nsr").is_dir():
        target.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(target)], input=archive, check=True)
    return target


def probe(checkout: Path, probe_args: list[str], n_steps: int, params: list[str] | None = None) -> dict[str, float]:
    """One measurement of this checkout's ``measure/throughput_probe.py`` in a fresh process, with ``checkout`` first on
    the path; ``params`` (``k:v``) join the overrides of ``probe_args``."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    overrides = ["-params", *params] if params else []
    command = [sys.executable, "-P", str(PROBE), "--steps", str(n_steps), *probe_args, *overrides]
    result = subprocess.run(command, cwd=checkout, env=env, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} in {checkout} failed:\n{result.stderr[-3000:]}")
    measured = json.loads(result.stdout.strip().splitlines()[-1])
    if not Path(measured["checkout"]).resolve().is_relative_to(checkout.resolve()):
        raise RuntimeError(f"the probe imported {measured['checkout']}, not the checkout {checkout}")
    return measured


def median_and_range(ratios: np.ndarray) -> str:
    """The rounds' ratios as ``median (lowest-highest)``."""
    return f"{np.median(ratios):.2f} ({ratios.min():.2f}-{ratios.max():.2f})"


def compare_with_baseline(baseline: Path, label: str, n_steps: int, n_rounds: int, record: Record) -> None:
    """Every comparison's rounds, baseline and this checkout in turns, into ``record``'s rows."""
    record.data.update(kind="baseline", baseline=label, steps=n_steps, rounds=n_rounds)
    for title, probe_args, now_params, measure in COMPARISONS:
        values: dict[str, list[float]] = defaultdict(list)
        for round_index in range(n_rounds):
            sides = [("baseline", baseline, []), ("now", ROOT, now_params)]
            for side, checkout, params in sides if round_index % 2 == 0 else sides[::-1]:
                values[side].append(probe(checkout, probe_args, n_steps, params)[measure])
        record.add_row({"title": title, "measure": measure, **values})


def baseline_table(data: dict[str, Any]) -> str:
    """The markdown table of :func:`compare_with_baseline`'s rounds: each side's median, and the median and range of
    the rounds' speed-ups."""
    label = data["baseline"]
    lines = [f"This checkout against {label}: {data['steps']} env steps per measurement, {data['rounds']} rounds, one "
             "torch thread, a fresh process per measurement", "",
             f"| learner and setting | measure | {label} | this checkout | speed-up: median (range) of the rounds |",
             "|---|---|---:|---:|---:|"]  # fmt: skip
    for row in data["rows"]:
        old, new = np.asarray(row["baseline"]), np.asarray(row["now"])
        per_second = row["measure"] == "steps_per_second"
        speedup = new / old if per_second else old / new  # steps per second grow with speed, ms per update shrink
        unit, fmt = ("env steps/s", "{:,.0f}") if per_second else ("ms per update", "{:.2f}")
        lines.append(f"| {row['title']} | {unit} | {fmt.format(np.median(old))} | {fmt.format(np.median(new))} | "
                     f"{median_and_range(speedup)} |")  # fmt: skip
    return "\n".join(lines)


class Record:
    """The measurements of one command, written to ``path`` (if any) after every row, with the command and the
    machine they came from."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self.data: dict[str, Any] = {
            "command": shlex.join(["python", "-m", "measure.throughput", *sys.argv[1:]]),
            "date": time.strftime("%Y-%m-%d %H:%M"), "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
            "python": platform.python_version(), "torch": th.__version__, "code": code_version(), "rows": [],
        }  # fmt: skip

    def add_row(self, row: dict[str, Any]) -> None:
        self.data["rows"].append(row)
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_text(json.dumps(self.data, indent=1) + "\n")


# ----------------------------------------------------------------------------------------------- --seed-batch
#: The learners timed as seed batches, at their shipped hyperparameters (the probe's arguments).
SEED_BATCH_RUNS = (
    ("QMIX on `GridWorldMap1-v0`", ["--algo", "qmix", "--env", "GridWorldMap1-v0"]),
    ("NSR-QMIX on `GridWorldMap1-v0`", ["--algo", "nsr_qmix", "--env", "GridWorldMap1-v0"]),
    ("QMIX on `PredatorPrey-v0`", ["--algo", "qmix", "--env", "PredatorPrey-v0"]),
    ("NSR-QMIX on `PredatorPrey-v0`", ["--algo", "nsr_qmix", "--env", "PredatorPrey-v0"]),
)


def compare_seed_batches(n_seeds: int, n_steps: int, n_rounds: int, record: Record) -> None:
    """One run alone and ``n_seeds`` runs as a seed batch (``--seeds``), in turns, into ``record``'s rows."""
    record.data.update(kind="seed_batch", seeds=n_seeds, steps=n_steps, rounds=n_rounds)
    for title, probe_args in SEED_BATCH_RUNS:
        seconds: dict[str, list[float]] = defaultdict(list)
        for round_index in range(n_rounds):
            sides = [("one", 1), ("batch", n_seeds)]
            for side, k in sides if round_index % 2 == 0 else sides[::-1]:
                seconds[side].append(probe(ROOT, [*probe_args, "--seeds", str(k)], n_steps)["seconds"])
        record.add_row({"title": title, **seconds})


def seed_batch_table(data: dict[str, Any]) -> str:
    """The markdown table of :func:`compare_seed_batches`'s rounds: each side's median wall time, and the median and
    range of the rounds' ratios of wall time and of throughput per run."""
    k = data["seeds"]
    lines = [f"One run alone against {k} runs as one seed batch: {data['steps']} env steps each run, {data['rounds']} "
             "rounds in turns, one torch thread, a fresh process per measurement", "",
             f"| learner, shipped hyperparameters | one run (s) | {k} runs batched (s) | wall time of {k} over one | "
             "throughput per run, batched over alone |", "|---|---:|---:|---:|---:|"]  # fmt: skip
    for row in data["rows"]:
        one, batch = np.asarray(row["one"]), np.asarray(row["batch"])
        lines.append(f"| {row['title']} | {np.median(one):.1f} | {np.median(batch):.1f} | {median_and_range(batch / one)} | "
                     f"{median_and_range(k * one / batch)} |")  # fmt: skip
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------- --dqn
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


def compare_with_dqn(n_steps: int, n_rounds: int, record: Record) -> None:
    """VDN, QMIX and DQN in rounds of the three, into ``record``'s rows (one per team task)."""
    th.set_num_threads(1)
    record.data.update(kind="dqn", steps=n_steps, rounds=n_rounds)
    # The team policies default to Adam's fused kernel; DQN gets the same optimizer for a fair comparison.
    dqn_kwargs = {**DQN_COMPARISON, "policy_kwargs": {**DQN_COMPARISON["policy_kwargs"], "optimizer_kwargs": {"fused": True}}}
    for team_id in TEAM_IDS:
        source_id = next(iter(team_task(team_id).sources.values()))
        rates = defaultdict(list)
        for _ in range(n_rounds):
            rates["VDN"].append(train_and_time(VDN, team_id, n_steps, **DQN_COMPARISON)[0])
            rates["QMIX"].append(train_and_time(QMIX, team_id, n_steps, **DQN_COMPARISON)[0])
            rates["DQN"].append(train_and_time(DQN, source_id, n_steps, **dqn_kwargs)[0])
        record.add_row({"team_id": team_id, "source_id": source_id, **rates})


def dqn_table(data: dict[str, Any]) -> str:
    """The markdown table of :func:`compare_with_dqn`'s rounds: medians, and the median and range of the ratios."""
    lines = [f"Training throughput beside DQN, {data['steps']} env steps each, {data['rounds']} rounds, 1 torch thread, "
             "n_envs=1 (MLP 64-64, batch 32, train_freq 4, learning_starts 1000)", "",
             "| team task | VDN steps/s | QMIX steps/s | DQN steps/s (source task) | VDN / DQN | QMIX / DQN |",
             "|---|---:|---:|---:|---:|---:|"]  # fmt: skip
    for row in data["rows"]:
        vdn, qmix, dqn = (float(np.median(row[name])) for name in ("VDN", "QMIX", "DQN"))
        spread = {name: median_and_range(np.divide(row[name], row["DQN"])) for name in ("VDN", "QMIX")}
        lines.append(f"| `{row['team_id']}` | {vdn:,.0f} | {qmix:,.0f} | {dqn:,.0f} (`{row['source_id']}`) | "
                     f"{spread['VDN']} | {spread['QMIX']} |")  # fmt: skip
    return "\n".join(lines)


TABLES = {"baseline": baseline_table, "dqn": dqn_table, "seed_batch": seed_batch_table}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000, help="env steps per measurement")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of the measurements")
    parser.add_argument("--baseline", default="ff6a7fd", help="commit to compare with (git archive of this repository)")
    parser.add_argument("--baseline-dir", type=Path, default=None, help="a checkout to compare with, instead of --baseline")
    parser.add_argument("--dqn", action="store_true", help="measure VDN and QMIX beside SB3's DQN instead")
    parser.add_argument("--seed-batch", type=int, default=None, metavar="K",
                        help="measure K runs as one seed batch against one run alone instead")
    parser.add_argument("--json", type=Path, default=None, help="write every round to this file too, as it goes")
    parser.add_argument("--table", type=Path, default=None, help="print the table of such a file; measure nothing")
    args = parser.parse_args()
    if args.table:
        data = json.loads(args.table.read_text())
        print(TABLES[data["kind"]](data))
        print(f"\n(`{data['command']}`, {data['date']}, {data['machine']}, code {data['code']})")
        return
    record = Record(args.json)
    if args.dqn:
        compare_with_dqn(args.steps, args.rounds, record)
    elif args.seed_batch:
        compare_seed_batches(args.seed_batch, args.steps, args.rounds, record)
    else:
        label = f"`{args.baseline_dir}`" if args.baseline_dir else f"commit {args.baseline}"
        compare_with_baseline(args.baseline_dir or extracted_checkout(args.baseline), label, args.steps, args.rounds, record)
    print(TABLES[record.data["kind"]](record.data))


if __name__ == "__main__":
    main()
