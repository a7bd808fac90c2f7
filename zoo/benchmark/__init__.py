"""The paper's experiments on our tasks, in one command: learning curves, tables and figures.

    python -m zoo.benchmark --suite paper [--seeds 5] [--budget small|full] [--workers 2] [--seed-batch K] [--out DIR]
                            [--only grid_map1 ...] [--algos nsr_vdn ...] [-params k:v ...] [--report-only]
                            [--threshold-from benchmarks/paper_full] [--launcher local|ray [--address auto]]

Each experiment trains every algorithm on one task, each seed in its own process (``--workers`` at a time;
with ``--seed-batch K``, up to K seeds of a label in one process, as one :class:`sb3_nsr.SeedBatch`),
or as one task of a Ray cluster (``--launcher ray``, :func:`ray_launcher`: the same folders and resuming),
from the algorithm's shipped entry of ``hyperparams/<algo>.yml``. The total steps include the NSR phase and
DVFT's pre-training, as in the paper. Every ``budget / 20`` steps the greedy team plays evaluation episodes;
the transfer learners play under their router, as they act. SB3's ``EvalCallback`` writes the curve to
``DIR/runs/<experiment>/<label>/seed_<k>/evaluations.npz`` as it goes, and ``result.json`` marks a finished
run. The NSR learners' teams are also evaluated alone, router off, on the same episodes (``seed_<k>/team_alone/``):
what a user who deploys the team without its experts gets; ``seed_<k>/routing.npz`` holds their routed fraction and
tau at every evaluation. A rerun skips the finished runs, so a killed suite resumes where it stopped. At the end, or with
``--report-only``, the command writes one figure per experiment and ``DIR/report.md``; each invocation
records its wall time and the commit of its code in ``DIR/invocations/`` as it goes. The report holds:

* steps to 90%: for each seed, the first evaluation whose return is 90% of the way from a random team's mean
  return to the best final return of the experiment (measured from the random team because the returns are
  negative on predator-prey and Pac-Man), averaged over seeds;
* the final return: the mean of a run's last three evaluations, then the mean and std over seeds; for the NSR
  learners also that of the team alone;
* each baseline's steps divided by those of its transfer variants;
* training steps per second, per run, and the suite's wall time.

Every NSR run starts from the paper's NSR-VFT (:data:`PAPER_NSR_VFT`: a fixed tau and NSR phase, no imitation,
every training env routed; tau 1 on predator-prey and Pac-Man, whose entries may ship a routed fraction instead),
so that a label means what it measured whatever the yaml ships. ``-params`` go on top of that, and a label's own keys (the tau sweep's
tau, a handover variant's) on top of those: ``-params`` overrides hyperparameters of every run that takes them
(``nsr_bootstrap:executed`` reaches the NSR learners only); give such a variant its own ``--out``, and
``--threshold-from`` the main suite's folder: its best final returns then set the variant's thresholds, so that
the steps to 90% compare across the folders. A rerun of the suite in a folder of its own, read with
``--threshold-from`` the folder it reruns, also gets each label's final returns beside that folder's
(:func:`rerun_table`).

``--suite handover`` holds issue 18's ways for the router to hand control to the team (:func:`handover_variants`),
on predator-prey and Pac-Man, read against the paper suite: ``--threshold-from benchmarks/paper_full`` makes that
folder's six learners the baselines of its tables, metrics and figures.

``--budget small`` runs the same pipeline with tiny budgets, to check it end to end; its numbers mean nothing.
"""

from zoo.benchmark.launchers import (
    SAVES_PER_BATCH,
    Job,
    batch_file,
    code_version,
    local_launcher,
    plan,
    ray_launcher,
    run_batch,
    run_job,
    run_suite,
    seed_batches,
)
from zoo.benchmark.report import (
    Curves,
    after_the_nsr_phase,
    experiment_curves,
    experiment_table,
    format_ratio,
    format_steps,
    goals_table,
    label_curves,
    metrics_table,
    plot_experiment,
    report,
    rerun_table,
    steps_to_threshold,
)
from zoo.benchmark.suites import (
    ALL_ALGOS,
    BASELINE,
    CRITIC_HANDOVER,
    CRITIC_HANDOVER_LEAD,
    ENTRIES_AS_MEASURED,
    FAMILIES,
    FINAL_EVALUATIONS,
    JUMP_START,
    N_EVALUATIONS,
    PACMAN_ENTRY,
    PAPER_NSR_VFT,
    PAPER_TAU_1,
    PAPER_TAUS,
    ROUTING,
    SCALE_FREE_FENCE,
    SCALE_FREE_Q_FILTER,
    SMALL_BUDGET,
    SUITES,
    Experiment,
    handover_variants,
    tau_label,
)
from zoo.callbacks import TEAM_ALONE
from zoo.benchmark.cli import main

__all__ = [
    "batch_file",
    "SAVES_PER_BATCH",
    "after_the_nsr_phase",
    "ALL_ALGOS",
    "BASELINE",
    "code_version",
    "CRITIC_HANDOVER",
    "CRITIC_HANDOVER_LEAD",
    "ENTRIES_AS_MEASURED",
    "Curves",
    "Experiment",
    "experiment_curves",
    "experiment_table",
    "FAMILIES",
    "FINAL_EVALUATIONS",
    "format_ratio",
    "format_steps",
    "goals_table",
    "handover_variants",
    "Job",
    "JUMP_START",
    "label_curves",
    "local_launcher",
    "main",
    "metrics_table",
    "N_EVALUATIONS",
    "PACMAN_ENTRY",
    "PAPER_NSR_VFT",
    "PAPER_TAU_1",
    "PAPER_TAUS",
    "plan",
    "plot_experiment",
    "ray_launcher",
    "report",
    "rerun_table",
    "ROUTING",
    "run_batch",
    "run_job",
    "run_suite",
    "SCALE_FREE_FENCE",
    "SCALE_FREE_Q_FILTER",
    "seed_batches",
    "SMALL_BUDGET",
    "steps_to_threshold",
    "SUITES",
    "tau_label",
    "TEAM_ALONE",
]
