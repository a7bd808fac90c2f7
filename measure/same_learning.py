"""Whether this checkout's learners compute what an older checkout's computed: each learner trained at its
shipped hyperparameters, in a fresh process under each checkout, its weights compared bit for bit.

    python -m measure.same_learning --baseline c51eb83 [--steps 5000] [--json same_learning.json]

A change that should leave a run alone (issue 32's seed batch at K = 1, a faster layout) is checked here more
strictly than by the spread of many seeds' steps to solve: the same seed's weights after ``--steps`` steps,
through the NSR phase or DVFT's pre-training and the first updates after it, are equal or they are not. Each run
is one process of one torch thread with the checkout first on the path (``-P``: not the working directory), so
each side imports only its own code; a run that differs gives its largest weight difference.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from measure.throughput import ROOT, extracted_checkout

TASKS = ("GridWorldMap1-v0", "PredatorPrey-v0")
ALGOS = ("vdn", "qmix", "dvft_vdn", "dvft_qmix", "nsr_vdn", "nsr_qmix")
#: What each side runs: the shipped entry at a short budget, its phases scaled into it, and its final weights.
RUN = """
import json, sys, torch as th
th.set_num_threads(1)
from zoo.runs import shipped_run
algo, env_id, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
phase = dict(nsr_steps=steps // 2, pretrain_steps=steps // 2, learning_starts=steps // 5)
model = shipped_run(algo, env_id, 0, {"n_timesteps": steps, **phase}).model.learn(steps)
weights = th.cat([p.detach().reshape(-1) for p in model.q_net.parameters()])
print(json.dumps({"steps": model.num_timesteps, "updates": model._n_updates, "weights": weights.tolist()}))
"""


def trained_weights(checkout: Path, algo: str, env_id: str, steps: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    command = [sys.executable, "-P", "-c", RUN, algo, env_id, str(steps)]
    result = subprocess.run(command, cwd=checkout, env=env, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{algo} on {env_id} in {checkout} failed:\n{result.stderr[-3000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def compare(baseline: Path, steps: int, algos: tuple[str, ...] = ALGOS, tasks: tuple[str, ...] = TASKS) -> list[dict]:
    """One row per (task, learner): whether the two checkouts' weights are equal, and if not by how much at most."""
    rows = []
    for env_id in tasks:
        for algo in algos:
            old, new = (trained_weights(checkout, algo, env_id, steps) for checkout in (baseline, ROOT))
            same_shape = len(old["weights"]) == len(new["weights"])
            largest = max((abs(a - b) for a, b in zip(old["weights"], new["weights"])), default=0.0) if same_shape else None
            rows.append({"env": env_id, "algo": algo, "steps": new["steps"], "updates": [old["updates"], new["updates"]],
                         "equal": same_shape and old["weights"] == new["weights"], "largest_difference": largest})  # fmt: skip
            print(f"{algo:>9} on {env_id}: {'equal' if rows[-1]['equal'] else f'differs by up to {largest}'} "
                  f"after {new['steps']:,} steps, {new['updates']:,} updates", flush=True)  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--baseline", default="c51eb83", help="commit to compare with (git archive of this repository)")
    parser.add_argument("--baseline-dir", type=Path, default=None, help="a checkout to compare with, instead of --baseline")
    parser.add_argument("--steps", type=int, default=5_000)
    parser.add_argument("--json", type=Path, default=None, help="write the rows to this file")
    args = parser.parse_args()
    baseline = args.baseline_dir or extracted_checkout(args.baseline)
    rows = compare(baseline, args.steps)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        baseline_name = str(args.baseline_dir) if args.baseline_dir else args.baseline
        record = {"command": " ".join(["python -m measure.same_learning", *sys.argv[1:]]), "baseline": baseline_name, "rows": rows}
        args.json.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
