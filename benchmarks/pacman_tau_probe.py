"""The Pac-Man tau probe's table in BENCHMARKS.md: seeds 0-4 of the NSR learners at four tau, beside VDN and QMIX.

    python benchmarks/pacman_tau_probe.py

Reads the runs of ``benchmarks/paper_full`` (tau 1, VDN, QMIX) and ``benchmarks/pacman_tau<tau>`` (made with
``python -m zoo.benchmark --suite paper --only pacman --algos nsr_vdn nsr_qmix -params nsr_tau:<tau> --seeds 5
--workers 2 --out benchmarks/pacman_tau<tau> --threshold-from benchmarks/paper_full``). The threshold is the main
Pac-Man table's (-15.65), which is also what ``--threshold-from`` gives each probe folder's ``report.md``.
"""

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
THRESHOLD = -15.65
SEEDS = range(5)
SUITES = {"1": "paper_full", "0.5": "pacman_tau0.5", "0.3": "pacman_tau0.3", "0.1": "pacman_tau0.1"}

rows = [("VDN", "paper_full", "vdn"), ("QMIX", "paper_full", "qmix")]
for algo, name in (("nsr_vdn", "NSR-VDN"), ("nsr_qmix", "NSR-QMIX")):
    rows += [(f"{name}, tau {tau}", suite, algo) for tau, suite in SUITES.items()]

print(f"| seeds 0-{SEEDS[-1]} | routed | return at 15% of the budget | final return | steps to {THRESHOLD} |")
print("|---|---:|---:|---:|---|")
for label, suite, algo in rows:
    runs = [HERE / suite / "runs" / "pacman" / algo / f"seed_{seed}" for seed in SEEDS]
    curves = [(e["timesteps"], e["results"].mean(axis=1)) for e in (np.load(run / "evaluations.npz") for run in runs)]
    routed = [json.loads((run / "result.json").read_text())["routed_fraction"] for run in runs]
    at_15 = np.mean([returns[np.searchsorted(steps, 15_000)] for steps, returns in curves])
    final = np.mean([returns[-3:].mean() for _, returns in curves])
    reached = [f"{steps[returns >= THRESHOLD][0]:,}" if (returns >= THRESHOLD).any() else "never" for steps, returns in curves]
    share = ""  # the plain learners route nothing
    if routed[0] is not None:
        low, high = (f"{100 * f:.0f}" for f in (min(routed), max(routed)))
        share = f"{low}%" if low == high else f"{low}-{high}%"
    print(f"| {label} | {share} | {at_15:.1f} | {final:.1f} | {'; '.join(reached)} |")
