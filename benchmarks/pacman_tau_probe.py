"""The Pac-Man tau probe's table in BENCHMARKS.md: seeds 0-4 of the NSR learners at four tau, beside VDN and QMIX.

    python benchmarks/pacman_tau_probe.py

Reads the runs of ``benchmarks/paper_full`` (tau 1, VDN, QMIX) and ``benchmarks/pacman_tau<tau>`` (made with
``python -m zoo.benchmark --suite paper --only pacman --algos nsr_vdn nsr_qmix -params nsr_tau:<tau> --seeds 5
--workers 2 --out benchmarks/pacman_tau<tau> --threshold-from benchmarks/paper_full``). The threshold is the main
Pac-Man table's, worked out as ``zoo.benchmark`` does (90% of the way from a random team to the best final
return of ``paper_full``), which is also what ``--threshold-from`` gives each probe folder's ``report.md``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from zoo.benchmark import SUITES, experiment_curves
from zoo.runs import team_returns

HERE = Path(__file__).parent
SEEDS = range(5)
#: tau -> the folder of its runs.
FOLDERS = {"1": "paper_full", "0.5": "pacman_tau0.5", "0.3": "pacman_tau0.3", "0.1": "pacman_tau0.1"}


def main_threshold(folder: Path = HERE / "paper_full") -> float:
    """The steps-to-90% threshold of ``folder``'s Pac-Man table."""
    (pacman,) = (e for e in SUITES["paper"] if e.name == "pacman")
    best = max(float(c.final.mean()) for c in experiment_curves(folder, pacman).values())
    floor = float(team_returns(pacman.env_id, "random").mean())
    return floor + 0.9 * (best - floor)


def table_lines(threshold: float) -> list[str]:
    """The table's Markdown lines: per learner and tau, the routed share, the early and final returns, steps to ``threshold``."""
    rows = [("VDN", "paper_full", "vdn"), ("QMIX", "paper_full", "qmix")]
    for algo, name in (("nsr_vdn", "NSR-VDN"), ("nsr_qmix", "NSR-QMIX")):
        rows += [(f"{name}, tau {tau}", folder, algo) for tau, folder in FOLDERS.items()]
    lines = [f"| seeds 0-{SEEDS[-1]} | routed | return at 15% of the budget | final return | steps to {threshold:.2f} |",
             "|---|---:|---:|---:|---|"]  # fmt: skip
    for label, folder, algo in rows:
        runs = [HERE / folder / "runs" / "pacman" / algo / f"seed_{seed}" for seed in SEEDS]
        curves = [(e["timesteps"], e["results"].mean(axis=1)) for e in (np.load(run / "evaluations.npz") for run in runs)]
        routed = [json.loads((run / "result.json").read_text())["routed_fraction"] for run in runs]
        at_15 = np.mean([returns[np.searchsorted(steps, 15_000)] for steps, returns in curves])
        final = np.mean([returns[-3:].mean() for _, returns in curves])
        reached = [f"{steps[returns >= threshold][0]:,}" if (returns >= threshold).any() else "never" for steps, returns in curves]
        share = ""  # the plain learners route nothing
        if routed[0] is not None:
            low, high = (f"{100 * f:.0f}" for f in (min(routed), max(routed)))
            share = f"{low}%" if low == high else f"{low}-{high}%"
        lines.append(f"| {label} | {share} | {at_15:.1f} | {final:.1f} | {'; '.join(reached)} |")
    return lines


if __name__ == "__main__":
    print("\n".join(table_lines(main_threshold())))
