"""D on the NSR phase's states of each task, and what each rule of tau routes there (issue 30, item 2).

Each run trains NSR-QMIX with its shipped entry through the NSR phase only (tau ``auto``, every state counted,
the phase that ends early), and writes the routing rule's D on the phase's states (each state's largest D, the
joint rule) to ``<out>/<task>_seed<k>.npy`` and one row to ``<out>/results.csv``: D's quantiles and the fraction of
the states that each rule routes, the paper's tau 1 (in reward units), the two-class split of log D
(``nsr_tau: auto``), the outlier fence of D (``nsr_outlier_fence``) at 2, 3 and 5 robust standard deviations,
and the fence on log D at 3, the one first tried. The grid maps' doorway, where the experts deadlock, is the
cluster of D above 2 (``above_2``).

    python benchmarks/distance_probe.py --tasks GridWorldMap1-v0 GridWorldMap2-v0 PredatorPrey-v0 PacMan-v0 \
        --seeds 0 1 --out benchmarks/distance

A rerun skips the rows already there.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from probe_rows import run_missing_rows

QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9, 0.99)
COLUMNS = ("task", "seed", "phase_steps", "states", *(f"q{round(100 * q)}" for q in QUANTILES), "above_2", "tau_1",
           "two_class", "fence_2", "fence_3", "fence_5", "log_fence_3")  # fmt: skip


def log_fence(distances: np.ndarray, n_deviations: float) -> float:
    """The fence of :func:`sb3_nsr.transfer.handover.outlier_fence` on log D, the variant first tried."""
    logs = np.log(distances)
    median = np.median(logs)
    return float(np.exp(median + n_deviations * 1.4826 * np.median(np.abs(logs - median))))


def run(task: str, seed: int, out: Path) -> dict:
    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_nsr.transfer.handover import outlier_fence
    from sb3_nsr.transfer.nsr import two_class_threshold
    from zoo.runs import shipped_run

    th.set_num_threads(1)
    model = shipped_run("nsr_qmix", task, seed, {"nsr_tau": "auto", "nsr_routed_fraction": 1.0, "nsr_outlier_fence": None}).model

    class UntilFitted(BaseCallback):
        def _on_step(self) -> bool:
            return not self.model.nsr_fitted

    model.learn(model.nsr_steps + 1_000, callback=UntilFitted())
    distances = model.nsr_phase_distances
    np.save(out / f"{task}_seed{seed}.npy", distances)
    positive = distances[distances > 0]
    routed = lambda tau: round(float(np.mean(distances <= tau)), 4)  # noqa: E731
    row = {"task": task, "seed": seed, "phase_steps": model.nsr_phase_steps, "states": len(distances),
           **{f"q{round(100 * q)}": round(float(np.quantile(distances, q)), 4) for q in QUANTILES},
           "above_2": round(float(np.mean(distances > 2.0)), 4), "tau_1": routed(1.0),
           "two_class": routed(two_class_threshold(positive)), "log_fence_3": routed(log_fence(positive, 3.0)),
           **{f"fence_{k}": routed(outlier_fence(distances, k)) for k in (2, 3, 5)}}  # fmt: skip
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["GridWorldMap1-v0", "GridWorldMap2-v0", "PredatorPrey-v0", "PacMan-v0"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/distance"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    runs = [(t, s, args.out) for t in args.tasks for s in args.seeds]
    run_missing_rows(args.out / "results.csv", COLUMNS, ("task", "seed"), runs, run, args.workers)

if __name__ == "__main__":
    main()
