"""The paper's experiments on our tasks, in one command: learning curves, tables and figures.

    python -m zoo.benchmark --suite paper [--seeds 5] [--budget small|full] [--workers 2] [--out DIR]
                            [--only grid_map1 ...] [--algos nsr_vdn ...] [-params k:v ...] [--report-only]
                            [--threshold-from benchmarks/paper_full] [--launcher local|ray [--address auto]]

Each experiment trains every algorithm on one task, each seed in its own process (``--workers`` at a time),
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

from __future__ import annotations

import argparse
import importlib.util
import json
import multiprocessing
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from zoo import transfer_metrics
from zoo.callbacks import TEAM_ALONE
from zoo.runs import shipped_run, team_returns

FAMILIES = {"VDN": ("vdn", "dvft_vdn", "nsr_vdn"), "QMIX": ("qmix", "dvft_qmix", "nsr_qmix")}
ALL_ALGOS = (*FAMILIES["VDN"], *FAMILIES["QMIX"])
BASELINE = {algo: family[0] for family in FAMILIES.values() for algo in family}
#: The paper's thresholds (Figure 7(g-h)). Our predator-prey rewards are the paper's (-1 a step, +10 a capture),
#: so they are used as they are.
PAPER_TAUS = (2.0, 3.0, 5.0, 7.0)
#: The paper's NSR-VFT: a fixed tau and NSR phase, no margin on the routed steps, every env routed. Every NSR run
#: of a suite starts from it (:attr:`Experiment.nsr_base`), ``-params`` and then its label's own keys on top, so
#: that a label means what it measured whatever a yaml entry ships.
PAPER_NSR_VFT = {"nsr_routed_fraction": None, "imitation_coef": 0.0, "nsr_patience": None, "nsr_team_fraction": 0.0}
N_EVALUATIONS = 20
FINAL_EVALUATIONS = 3
#: The jump start is read at this fraction of the budget: just after the 10,000-step NSR / pre-training phase.
JUMP_START = 0.15
#: File, in an NSR learner's run, of its routed fraction and tau at every evaluation (:class:`zoo.callbacks.RoutingLogCallback`).
ROUTING = "routing.npz"


@dataclass(frozen=True)
class Experiment:
    """
    :param name: folder and ``--only`` name
    :param figure: the paper's figure it reproduces
    :param env_id: team task
    :param n_timesteps: the full budget of every run, transfer phases included
    :param n_eval_episodes: evaluation episodes at each point of the curve (1 on the deterministic grid worlds)
    :param variants: ``label -> (algo, overrides)``; by default every algorithm with its shipped hyperparameters
    :param nsr_base: what the NSR runs' overrides start from: the paper's NSR-VFT, at the yaml entry's tau unless
        it holds ``nsr_tau``
    :param speed_goal: the time ratio (plain over the team alone) the speed goal asks for on this task
    """

    name: str
    figure: str
    env_id: str
    n_timesteps: int
    n_eval_episodes: int
    variants: dict[str, tuple[str, dict[str, Any]]] = field(default_factory=lambda: {a: (a, {}) for a in ALL_ALGOS})
    nsr_base: dict[str, Any] = field(default_factory=lambda: PAPER_NSR_VFT)
    speed_goal: float = 2.0


def tau_label(algo: str, tau: float) -> str:
    return f"{algo}_tau{tau:g}"


def handover_variants(start_tau: float) -> dict[str, tuple[str, dict[str, Any]]]:
    """
    Issue 18's ways for the router to hand control to the team, for NSR-VDN and NSR-QMIX: tau decaying from
    ``start_tau`` (where the shipped router hands nearly every step to the experts) to 0, without and with DQfD's
    imitation on the routed steps (``imitation_coef``); and tau from the NSR phase's own D, by the two-class
    split (``auto``) or by a routed fraction decaying from 90% of the phase's states to none, with imitation of a
    constant weight or one decaying to none with it (``_decay``: by the end TD alone decides every action), the
    latter with the team's exploration decaying over the whole budget as the fraction does (``_explore``: the team
    still explores when it takes the states over), and with an NSR phase that ends once its held-out loss stops
    improving (``_early``), the fraction also from all the states (``fraction_all``) or held at all of them for
    the first sixth of the budget before it decays (``fraction_held``, ``lin_1.2``: the jump start is read at 15%),
    or for the first eleventh (``fraction_held_briefly``, ``lin_1.1``: more of the budget for the team alone);
    and the held fraction with half the training envs run by the team alone and no imitation (``team_envs``: the
    team explores as its plain learner does beside the routed envs, instead of learning to be its experts), with
    imitation on the routed envs too (``team_envs_imitation``), or with neither (``fraction_held_early``: the
    control that tells the team envs' part from the held fraction's).
    Each learner's paper NSR-VFT at tau 1 (``nsr_vdn_tau1``) is there too: the paper suite's runs of it predate the
    evaluation of the team alone.
    """
    variants = {}
    for algo in ("nsr_vdn", "nsr_qmix"):
        variants[tau_label(algo, 1.0)] = (algo, {"nsr_tau": 1.0})
        decaying = {"nsr_tau": f"lin_{start_tau}"}
        variants[f"{algo}_lin{start_tau:g}"] = (algo, decaying)
        variants[f"{algo}_lin{start_tau:g}_imitation"] = (algo, {**decaying, "imitation_coef": 1.0})
        variants[f"{algo}_auto"] = (algo, {"nsr_tau": "auto"})
        fraction = {"nsr_tau": "auto", "nsr_routed_fraction": "lin_0.9"}
        variants[f"{algo}_fraction_imitation"] = (algo, {**fraction, "imitation_coef": 1.0})
        decay = {**fraction, "imitation_coef": "lin_1.0"}
        variants[f"{algo}_fraction_imitation_decay"] = (algo, decay)
        variants[f"{algo}_fraction_imitation_decay_explore"] = (algo, {**decay, "exploration_fraction": 1.0})
        variants[f"{algo}_fraction_imitation_early"] = (algo, {**fraction, "imitation_coef": 1.0, "nsr_patience": 2})
        from_all = {**fraction, "nsr_routed_fraction": "lin_1.0", "imitation_coef": 1.0, "nsr_patience": 2}
        variants[f"{algo}_fraction_all_imitation_early"] = (algo, from_all)
        variants[f"{algo}_fraction_held_imitation_early"] = (algo, {**from_all, "nsr_routed_fraction": "lin_1.2"})
        variants[f"{algo}_fraction_held_briefly_imitation_early"] = (algo, {**from_all, "nsr_routed_fraction": "lin_1.1"})
        held = {"nsr_tau": "auto", "nsr_routed_fraction": "lin_1.2", "nsr_patience": 2}
        variants[f"{algo}_fraction_held_early"] = (algo, held)
        variants[f"{algo}_fraction_held_team_envs_early"] = (algo, {**held, "nsr_team_fraction": 0.5})
        variants[f"{algo}_fraction_held_team_envs_imitation_early"] = (algo, {**held, "nsr_team_fraction": 0.5, "imitation_coef": 1.0})
    return variants


#: The NSR learners with an NSR phase that ends once its held-out loss stops improving, without and with imitation
#: on the routed steps (so that the team alone acts as its experts where they acted), and each of those with two
#: of the four training envs run by the team alone after the phase (``_team_envs``, as on predator-prey and Pac-Man).
EARLY_NSR_PHASE = {
    f"{algo}_early{suffix}{envs_suffix}": (algo, {"nsr_patience": 2, **extra, **envs})
    for algo in ("nsr_vdn", "nsr_qmix")
    for suffix, extra in (("", {}), ("_imitation", {"imitation_coef": 1.0}))
    for envs_suffix, envs in (("", {}), ("_team_envs", {"nsr_team_fraction": 0.5}))
}

#: A candidate for issue 30's one default, the same keys on every task and none in reward units: tau from a routed
#: fraction of the NSR phase's states held for the first sixth of the budget and then decaying, the early phase,
#: half the training episodes the team's own, and the margin only where the team's own critic values the
#: expert's action best (the Q-filter), with the classes' executed bootstrap.
SCALE_FREE_Q_FILTER = {"nsr_tau": "auto", "nsr_routed_fraction": "lin_1.2", "nsr_patience": 2, "nsr_team_fraction": 0.5,
                       "imitation_coef": 1.0, "imitation_q_filter": True, "nsr_bootstrap": "executed"}  # fmt: skip
SCALE_FREE = {f"{algo}_scale_free_q_filter": (algo, SCALE_FREE_Q_FILTER) for algo in ("nsr_vdn", "nsr_qmix")}

#: Issue 30's handover by the team's own critic (``nsr_handover="critic"``): the router routes only where, besides
#: ``D <= tau``, the team's target critic agrees with the expert, and the critic starts from the experts
#: (``nsr_distil_steps``: fitted to their q-values), with no margin, the early phase, half the training episodes the
#: team's and the executed bootstrap. ``_lead``: only the experts' greedy actions' lead is distilled
#: (``nsr_distil_target="lead"``), so that the team's values stay its own; on the deadlock corridor it solved 4 of
#: 5 seeds where the distilled values solved 2 (``benchmarks/deadlock_probe.py``).
CRITIC_HANDOVER = {"nsr_handover": "critic", "nsr_distil_steps": 10_000, "imitation_coef": 0.0, "nsr_patience": 2,
                   "nsr_team_fraction": 0.5, "nsr_bootstrap": "executed"}  # fmt: skip
CRITIC_HANDOVER_LEAD = {**CRITIC_HANDOVER, "nsr_distil_target": "lead"}
CRITIC_HANDOVERS = {f"{algo}_handover_critic_lead": (algo, CRITIC_HANDOVER_LEAD) for algo in ("nsr_vdn", "nsr_qmix")}

#: The paper's tau on predator-prey and Pac-Man, whose yaml entries ship the routed fraction instead.
PAPER_TAU_1 = {**PAPER_NSR_VFT, "nsr_tau": 1.0}

SUITES: dict[str, tuple[Experiment, ...]] = {
    "paper": (
        Experiment("grid_map1", "Figure 7(a-b)", "GridWorldMap1-v0", 100_000, 1, speed_goal=3.0),
        Experiment("predator_prey", "Figure 7(e-f)", "PredatorPrey-v0", 100_000, 10, nsr_base=PAPER_TAU_1),
        Experiment("tau", "Figure 7(g-h)", "PredatorPrey-v0", 100_000, 10,
                   {tau_label(a, t): (a, {"nsr_tau": t}) for a in ("nsr_vdn", "nsr_qmix") for t in PAPER_TAUS}),
        Experiment("pacman", "Figure 8", "PacMan-v0", 100_000, 10, nsr_base=PAPER_TAU_1, speed_goal=1.0),
        Experiment("grid_map2", "Figure 7(c-d)", "GridWorldMap2-v0", 200_000, 1, speed_goal=3.0),
    ),
    # Read against the paper suite's folder (--threshold-from): its learners are the baselines.
    "handover": (
        Experiment("predator_prey", "Handing control over (issue 18)", "PredatorPrey-v0", 100_000, 10,
                   {**handover_variants(7.0), **SCALE_FREE, **CRITIC_HANDOVERS}),
        Experiment("pacman", "Handing control over (issue 18)", "PacMan-v0", 100_000, 10,
                   {**handover_variants(1.0), **SCALE_FREE, **CRITIC_HANDOVERS}, speed_goal=1.0),
        # The grid worlds' shipped NSR learners, whose phase ends early, with their teams alone evaluated too.
        Experiment("grid_map1", "Handing control over (issue 18)", "GridWorldMap1-v0", 100_000, 1,
                   {**EARLY_NSR_PHASE, **SCALE_FREE, **CRITIC_HANDOVERS}, speed_goal=3.0),
        Experiment("grid_map2", "Handing control over (issue 18)", "GridWorldMap2-v0", 200_000, 1,
                   {**EARLY_NSR_PHASE, **SCALE_FREE, **CRITIC_HANDOVERS}, speed_goal=3.0),
    ),
    # Issue 30's held-out tasks, never used to choose a default: a user's task, declared by a module of
    # --gym-packages, its experts in $SB3_NSR_EXPERT_DIR. Each learner as a user gets it, the yaml `default`
    # entry (nothing on top), beside the paper's NSR-VFT at tau 1 and the handover by the team's critic.
    "held_out": tuple(
        Experiment(name, f"Held-out: mpe2 simple_spread, {n} agents (docs/examples/spread_task.py)", env_id, 100_000, 10,
                   {"qmix": ("qmix", {}), "dvft_qmix": ("dvft_qmix", {}), "nsr_qmix": ("nsr_qmix", {}),
                    "nsr_qmix_paper": ("nsr_qmix", PAPER_TAU_1),
                    "nsr_qmix_handover_critic_lead": ("nsr_qmix", CRITIC_HANDOVER_LEAD)}, nsr_base={})
        for name, n, env_id in (("spread", 2, "Spread-v0"), ("spread3", 3, "Spread3-v0"))
    ),
}  # fmt: skip
#: ``--budget small``: every run this long, with phases and learning starts to match.
SMALL_BUDGET = {"n_timesteps": 2_000, "nsr_steps": 800, "pretrain_steps": 800, "learning_starts": 200}


@dataclass(frozen=True)
class Job:
    experiment: str
    label: str
    algo: str
    env_id: str
    seed: int
    overrides: dict[str, Any]
    n_eval_episodes: int
    run_dir: str
    #: ``--gym-packages`` and ``--layout``, imported first by the spawned worker
    task_modules: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())


def run_job(job: Job) -> dict[str, Any]:
    """Train one seed, writing its evaluations as it goes and ``result.json`` at the end."""
    import torch as th

    from zoo.callbacks import RoutedEvalCallback, RoutingLogCallback, TeamAloneEvalCallback
    from zoo.user_tasks import import_task_modules

    th.set_num_threads(1)
    import_task_modules(*job.task_modules)
    run_dir = Path(job.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    shipped = shipped_run(job.algo, job.env_id, job.seed, job.overrides)
    eval_every = max(shipped.n_timesteps // N_EVALUATIONS // shipped.n_envs, 1)
    evaluation = RoutedEvalCallback(shipped.make_eval_env(job.seed), n_eval_episodes=job.n_eval_episodes,
                                    eval_freq=eval_every, log_path=str(run_dir), verbose=0)  # fmt: skip
    callbacks = [evaluation]
    if hasattr(shipped.model, "configure_router"):  # NSR-VFT: also the team alone, on the same episodes, and its routing
        callbacks.append(TeamAloneEvalCallback(shipped.make_eval_env(job.seed), n_eval_episodes=job.n_eval_episodes,
                                               eval_freq=eval_every, log_path=str(run_dir / TEAM_ALONE), verbose=0))  # fmt: skip
        callbacks.append(RoutingLogCallback(run_dir / ROUTING, eval_every))
    start = time.perf_counter()
    shipped.model.learn(shipped.n_timesteps, callback=callbacks)
    seconds = time.perf_counter() - start
    model = shipped.model
    result = {
        "experiment": job.experiment, "label": job.label, "algo": job.algo, "env": job.env_id, "seed": job.seed,
        "overrides": job.overrides, "steps": model.num_timesteps, "seconds": round(seconds, 1),
        "steps_per_second": round(model.num_timesteps / seconds, 1),
        "routed_fraction": getattr(model, "routed_fraction", None), "last_return": evaluation.last_mean_reward,
        "nsr_phase_steps": getattr(model, "nsr_phase_steps", None),
    }  # fmt: skip
    if job.seed == 0 and job.env_id.startswith("GridWorld") and job.label == "nsr_qmix":
        model.save(run_dir / "model.zip")  # the similarity and trajectory figures read it
    (run_dir / "result.json").write_text(json.dumps(result, indent=1) + "\n")
    return result


def plan(
    experiments: tuple[Experiment, ...],
    seeds: int,
    budget: str,
    out: Path,
    params: dict[str, Any] | None = None,
    algos: list[str] | None = None,
    task_modules: tuple[tuple[str, ...], tuple[str, ...]] = ((), ()),
    labels: list[str] | None = None,
) -> list[Job]:
    """Every run of the suite, finished or not; ``params`` override every run's hyperparameters, ``algos`` keeps
    the runs of those algorithms only, ``labels`` those of these variants."""
    jobs = []
    for experiment in experiments:
        n_episodes = min(experiment.n_eval_episodes, 2) if budget == "small" else experiment.n_eval_episodes
        for seed in range(seeds):  # seed by seed, so that a suite stopped early has every label's first seeds
            for label, (algo, variant) in experiment.variants.items():
                if (algos and algo not in algos) or (labels and label not in labels):
                    continue
                budget_overrides = SMALL_BUDGET if budget == "small" else {"n_timesteps": experiment.n_timesteps}
                base = experiment.nsr_base if algo.startswith("nsr_") else {}
                overrides = {**base, **(params or {}), **variant, **budget_overrides}
                run_dir = out / "runs" / experiment.name / label / f"seed_{seed}"
                jobs.append(Job(experiment.name, label, algo, experiment.env_id, seed, overrides, n_episodes, str(run_dir),
                                task_modules))  # fmt: skip
    return jobs


def run_job_elsewhere(job: Job) -> tuple[dict[str, Any], dict[str, bytes]]:
    """
    :func:`run_job` in a scratch folder of the machine it runs on. Returns its result and the files of its run
    folder, for the caller to write where :func:`run_job` would have: a cluster's nodes need not share a disk.
    """
    with tempfile.TemporaryDirectory(prefix="sb3-nsr-run-") as scratch:
        result = run_job(replace(job, run_dir=scratch))
        files = {str(path.relative_to(scratch)): path.read_bytes() for path in Path(scratch).rglob("*") if path.is_file()}
    return result, files


def write_run_files(run_dir: Path, files: dict[str, bytes]) -> None:
    """``result.json`` last: a run folder counts as finished only once everything else is in it."""
    for name in sorted(files, key=lambda name: name == "result.json"):
        path = run_dir / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(files[name])


def _init_worker() -> None:
    import torch as th

    th.set_num_threads(1)


def local_launcher(jobs: list[Job], workers: int) -> Iterator[dict[str, Any]]:
    """Each run in a process of a local pool, ``workers`` at a time; results as the runs end."""
    context = multiprocessing.get_context("spawn")  # fresh interpreters: one torch thread each
    with context.Pool(workers, initializer=_init_worker) as pool:
        yield from pool.imap_unordered(run_job, jobs)


def ray_launcher(jobs: list[Job], workers: int, address: str | None = None) -> Iterator[dict[str, Any]]:
    """
    Each run as one Ray task of one CPU: on a local Ray instance of ``workers`` CPUs, or on the cluster at
    ``address`` (``auto``: the one this machine belongs to), which decides how many run at once. Ray retries a
    task whose worker died (up to three times); the run folders are written here, as the runs end.
    """
    import ray

    if address:
        ray.init(address=address)
    else:
        ray.init(num_cpus=workers, include_dashboard=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=3)(run_job_elsewhere)
        pending = {remote.remote(job): job for job in jobs}
        while pending:
            (ready,), _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(ready)
            result, files = ray.get(ready)
            write_run_files(Path(job.run_dir), files)
            yield result
    finally:
        ray.shutdown()


def code_version() -> str:
    """The commit of the checkout whose code the runs import, marked when its code has uncommitted changes (a run
    belongs with the code it ran); the installed version outside a checkout."""
    root = Path(__file__).resolve().parents[1]
    git = ["git", "-C", str(root)]
    try:
        commit = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        changed = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no", "--", "sb3_nsr", "wrappers", "zoo",
                                  "hyperparams"], capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        from importlib.metadata import version

        return f"sb3-nsr {version('sb3-nsr')}"
    return f"{commit} with uncommitted changes" if changed else commit


def run_suite(jobs: list[Job], workers: int, log: Path, launcher: str = "local", address: str | None = None) -> None:
    """
    Run the unfinished jobs, ``workers`` at a time, reporting each as it ends.

    :param log: JSON file of this invocation, rewritten after every run (a killed invocation keeps its time)
    :param launcher: ``"local"`` (a process pool) or ``"ray"`` (:func:`ray_launcher`, at ``address``)
    """
    from tqdm import tqdm

    todo = [job for job in jobs if not (Path(job.run_dir) / "result.json").is_file()]
    print(f"{len(jobs)} runs, {len(jobs) - len(todo)} already finished, {len(todo)} to go", flush=True)
    if not todo:
        return
    invocation = {"date": time.strftime("%Y-%m-%d %H:%M"), "workers": workers, "launcher": launcher, "finished_runs": 0,
                  "wall_s": 0.0, "machine": f"{os.cpu_count()} CPUs, {platform.machine()}, {platform.python_version()}",
                  "code": code_version()}  # fmt: skip
    if address:
        invocation["address"] = address
    log.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    results = ray_launcher(todo, workers, address) if launcher == "ray" else local_launcher(todo, workers)
    with tqdm(total=len(todo), unit="run") as bar:
        for result in results:
            bar.update()
            invocation.update(finished_runs=bar.n, wall_s=round(time.perf_counter() - start, 1))
            log.write_text(json.dumps(invocation) + "\n")
            bar.write(f"  {result['experiment']} {result['label']} seed {result['seed']}: last evaluation "
                      f"{result['last_return']:.1f}, {result['steps']:,} steps in {result['seconds']:.0f} s")  # fmt: skip


# ------------------------------------------------------------------------------------------------ report
@dataclass
class Curves:
    """The finished seeds of one label: evaluation steps and returns (seeds, points); for an NSR learner whose
    runs logged it, the fraction of the steps routed since the previous evaluation (seeds, points)."""

    timesteps: np.ndarray
    returns: np.ndarray
    results: list[dict[str, Any]]
    routed: np.ndarray | None = None

    @property
    def mean(self) -> np.ndarray:
        return self.returns.mean(axis=0)

    @property
    def final(self) -> np.ndarray:
        """Per seed: the mean of the last evaluations."""
        return self.returns[:, -FINAL_EVALUATIONS:].mean(axis=1)


def load_curves(out: Path, experiment: str, label: str, team_alone: bool = False) -> Curves | None:
    """The finished seeds' evaluations; with ``team_alone``, an NSR learner's team without its router (None
    where the runs have none: those made before these evaluations existed)."""
    folder = out / "runs" / experiment / label
    runs = sorted(p for p in folder.glob("seed_*") if (p / "result.json").is_file()) if folder.is_dir() else []
    files = [p / TEAM_ALONE / "evaluations.npz" if team_alone else p / "evaluations.npz" for p in runs]
    if not runs or not all(f.is_file() for f in files):
        return None
    data = [np.load(f) for f in files]
    length = min(len(d["timesteps"]) for d in data)
    returns = np.stack([d["results"][:length].mean(axis=1) for d in data])
    results = [json.loads((p / "result.json").read_text()) for p in runs]
    routed = None
    if not team_alone and all((p / ROUTING).is_file() for p in runs):
        routed = np.stack([np.load(p / ROUTING)["routed_fraction"][:length] for p in runs])
    return Curves(data[0]["timesteps"][:length], returns, results, routed)


def jump_index(curves: Curves) -> int:
    """The evaluation at which the jump start is read: the first at or after ``JUMP_START`` of the budget."""
    return int(np.searchsorted(curves.timesteps, JUMP_START * curves.timesteps[-1]))


def steps_to_threshold(curves: Curves, threshold: float) -> list[int | None]:
    """Per seed: the first evaluation step at which the return reaches ``threshold`` (None: never)."""
    first = transfer_metrics.first_reached(curves.timesteps, curves.returns, threshold)
    return [None if np.isnan(step) else int(step) for step in first]


def experiment_curves(out: Path, experiment: Experiment, team_alone: bool = False) -> dict[str, Curves]:
    """The experiment's finished labels (with ``team_alone``: the NSR learners' teams without their router); the
    tau sweep also shows predator-prey's baselines and shipped tau."""
    sources = [(experiment.name, label) for label in experiment.variants]
    if experiment.name == "tau":
        sources = [("predator_prey", label) for label in ("vdn", "nsr_vdn", "qmix", "nsr_qmix")] + sources
    loaded = {label: load_curves(out, name, label, team_alone) for name, label in sources}
    return {label: curves for label, curves in loaded.items() if curves is not None}


def mean_steps(steps: list[int | None], budget: int) -> tuple[float, bool]:
    """The mean over seeds, a seed that never reached counting as the budget; and whether one did not."""
    return float(np.mean([budget if s is None else s for s in steps])), None in steps


def format_steps(steps: list[int | None], budget: int) -> str:
    mean, censored = mean_steps(steps, budget)
    reached = sum(s is not None for s in steps)
    return f"{'>= ' if censored else ''}{mean:,.0f} ({reached}/{len(steps)})"


def format_ratio(baseline: tuple[float, bool], transfer: tuple[float, bool]) -> str:
    """Baseline steps over transfer steps; a censored mean makes the ratio a bound (or unknown)."""
    (theirs, theirs_censored), (mine, mine_censored) = baseline, transfer
    bound = {(True, False): ">= ", (False, True): "<= ", (True, True): "~ "}.get((theirs_censored, mine_censored), "")
    return f"{bound}{theirs / mine:.2f}"


def experiment_table(
    experiment: Experiment,
    curves: dict[str, Curves],
    floor: float,
    experts: float,
    best: tuple[float, str] | None = None,
    team_alone: dict[str, Curves] | None = None,
) -> list[str]:
    """
    :param floor: a random team's mean return, the 0% of the threshold (the best final return is 100%)
    :param experts: the experts' mean return when they act alone (every step routed)
    :param best: the 100% of the threshold and where it comes from; by default the best final return in ``curves``
    :param team_alone: the NSR learners' evaluations without their router: their final return gets a column
    """
    team_alone = team_alone or {}
    best, source = best or (max(float(c.final.mean()) for c in curves.values()), "")
    threshold = floor + 0.9 * (best - floor)
    steps = {label: steps_to_threshold(c, threshold) for label, c in curves.items()}
    budget = {label: int(c.results[0]["steps"]) for label, c in curves.items()}
    lines = [
        f"A random team's mean return {floor:.2f}, the best final return{source} {best:.2f}, so the 90% threshold is "
        f"{threshold:.2f}. The experts alone (every step routed): {experts:.2f}. Steps to 90%: the mean over seeds "
        "of each seed's first evaluation at or above it (a seed that never got there counts as the budget, marked "
        ">=), with the number of seeds that got there.", "",
        f"| run | seeds | return at {JUMP_START:.0%} of the budget | final return | steps to 90% "
        f"| baseline steps / these steps | steps/s | final return, team alone | routed steps, at {JUMP_START:.0%} / in all |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]  # fmt: skip
    for label, c in curves.items():
        baseline = BASELINE[c.results[0]["algo"]]
        ratio = ""
        if baseline != label and baseline in steps:
            ratio = format_ratio(mean_steps(steps[baseline], budget[baseline]), mean_steps(steps[label], budget[label]))
        speed = np.median([r["steps_per_second"] for r in c.results])
        early = c.mean[jump_index(c)]
        alone = team_alone.get(label)
        alone_final = f"{alone.final.mean():.2f} +- {alone.final.std():.2f}" if alone is not None else ""
        lines.append(f"| {label} | {len(c.results)} | {early:.2f} | {c.final.mean():.2f} +- {c.final.std():.2f} | "
                     f"{format_steps(steps[label], budget[label])} | {ratio} | {speed:,.0f} | {alone_final} | "
                     f"{routed_steps(c)} |")  # fmt: skip
    return lines


def rerun_table(curves: dict[str, Curves], reference: dict[str, Curves], source: Path | None) -> list[str]:
    """
    The labels run in both folders, side by side: a rerun of a suite (``curves``) against the folder it reruns
    (``reference``, from ``source``). A rerun's final return is "within the spread" where its mean over seeds lies
    between the lowest and the highest of the reference's seeds. A mean can leave that range through one seed, so
    each row also gives the two-sided Mann-Whitney U test's p-value of the two folders' seeds (scipy's exact test
    where no return is tied, its normal approximation otherwise). With 5 seeds a side it reaches 0.008, where every
    seed of one folder ends above every seed of the other. Seconds per run compare across folders only where both
    ran on the same machine on the same day: this machine's speed moves between days.
    """
    from scipy.stats import mannwhitneyu

    rows = []
    for label, c in curves.items():
        if (old := reference.get(label)) is None:
            continue
        new_mean, low, high = float(c.final.mean()), float(old.final.min()), float(old.final.max())
        seconds = [np.mean([r["seconds"] for r in runs.results]) for runs in (old, c)]
        p_value = mannwhitneyu(c.final, old.final).pvalue
        rows.append(f"| {label} | {len(old.results)} / {len(c.results)} | {old.final.mean():.2f} +- {old.final.std():.2f} "
                    f"| {low:.2f} to {high:.2f} | {new_mean:.2f} +- {c.final.std():.2f} "
                    f"| {'yes' if low <= new_mean <= high else 'no'} | {p_value:.2f} "
                    f"| {seconds[0]:.0f} / {seconds[1]:.0f} |")  # fmt: skip
    if not rows:
        return []
    return [
        f"Against `{source}`, the runs of both folders: the final return there (mean +- std over its seeds, and its "
        "seeds' lowest to highest) and here; within the spread where this folder's mean lies in that range; the "
        "two-sided Mann-Whitney U test of the two folders' seeds (a small p: the final returns moved).", "",
        "| run | seeds there / here | final return there | its seeds | final return here | within the spread "
        "| rank test p | mean seconds per run, there / here |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
        *rows,
    ]  # fmt: skip


def routed_steps(curves: Curves) -> str:
    """The routed fraction of the agents' steps just before the jump-start evaluation and over the whole run, as
    means over seeds ("" for a learner that does not route; the first part only where the runs logged it)."""
    overall = [r.get("routed_fraction") for r in curves.results]
    if None in overall:
        return ""
    at_jump = ""
    if curves.routed is not None:
        fractions = curves.routed[:, jump_index(curves)]
        at_jump = "NSR phase / " if np.isnan(fractions).all() else f"{np.nanmean(fractions):.0%} / "
    return f"{at_jump}{np.mean(overall):.0%}"


#: Fewer seeds than this give no confidence intervals worth printing.
MIN_SEEDS_FOR_INTERVALS = 3


def metrics_table(
    curves: dict[str, Curves],
    floor: float,
    best: float,
    team_alone: dict[str, Curves] | None = None,
    baselines: dict[str, Curves] | None = None,
    reps: int = transfer_metrics.REPS,
) -> list[str]:
    """
    Taylor and Stone's transfer metrics of every transfer learner in ``curves`` against its plain learner
    (:mod:`zoo.transfer_metrics`: IQMs over seeds with 95% stratified-bootstrap intervals, through rliable).

    :param best: the best final return: the 100% of the threshold and the 1 of the normalised area
    :param team_alone: the NSR learners' teams without their router: their final return is that one
    :param baselines: plain learners to compare with where ``curves`` has none (the main suite's, for a variant folder)
    """
    team_alone, baselines = team_alone or {}, {**(baselines or {}), **curves}
    threshold = floor + 0.9 * (best - floor)
    rows = []
    for label, c in curves.items():
        plain = baselines.get(BASELINE[c.results[0]["algo"]])
        if plain is None or plain is c or not np.array_equal(plain.timesteps, c.timesteps):
            continue
        if min(len(c.results), len(plain.results)) < MIN_SEEDS_FOR_INTERVALS:
            rows.append(f"| {label} | {plain.results[0]['algo']} | fewer than {MIN_SEEDS_FOR_INTERVALS} seeds |||||||")
            continue
        alone = team_alone.get(label)
        m = transfer_metrics.transfer_metrics(c.timesteps, plain.returns, c.returns, floor, best, threshold, jump_index(c),
                                              None if alone is None else alone.returns, FINAL_EVALUATIONS, reps)  # fmt: skip
        mine, theirs = m["steps to threshold"], m["plain steps to threshold"]
        bound = {(True, False): ">= ", (False, True): "<= ", (True, True): "~ "}.get((theirs.censored, mine.censored), "")
        cells = [m["jump start"], m["final return"], m["plain final return"], m["final return difference"],
                 f"{'>= ' * mine.censored}{mine}", f"{'>= ' * theirs.censored}{theirs}", f"{bound}{m['time ratio']}",
                 m["area ratio"]]  # fmt: skip
        name = f"{label} (team alone)" if alone is not None else label
        rows.append(f"| {name} | {plain.results[0]['algo']} | " + " | ".join(map(str, cells)) + " |")
    if not rows:
        return []
    return [
        f"Transfer metrics (Taylor and Stone): the interquartile mean over seeds, [95% stratified-bootstrap interval] "
        f"(rliable, {reps:,} resamples). Jump start: the return at {JUMP_START:.0%} of the budget minus the plain "
        "learner's. The final return of an NSR learner marked team alone is its team's, router off. Steps to 90%: a "
        "seed that never got there counts as the budget (>=), so where the plain learner has such seeds the time "
        "ratio is a lower bound (>=), where the transfer learner has them an upper bound (<=). Area ratio: the areas under the normalised curves (0 a random team, 1 the best final "
        "return), transfer over plain.", "",
        "| run | against | jump start | final return | plain final return | difference | steps to 90% "
        "| plain steps to 90% | time ratio | area ratio |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        *rows,
    ]  # fmt: skip


def after_the_nsr_phase(curves: Curves) -> int:
    """The first evaluation after every seed's NSR phase (the jump start of the yardstick)."""
    phase = max(int(r.get("nsr_phase_steps") or 0) for r in curves.results)
    return int(np.searchsorted(curves.timesteps, phase, side="right"))


def goals_table(
    experiment: Experiment,
    curves: dict[str, Curves],
    team_alone: dict[str, Curves],
    floor: float,
    baselines: dict[str, Curves] | None = None,
    reps: int = transfer_metrics.REPS,
) -> list[str]:
    """
    Every NSR learner with a team-alone curve judged by the one yardstick (:func:`zoo.transfer_metrics.yardstick`):
    the jump start under its router, the final return and the speed of its team alone.

    :param baselines: plain and DVFT learners where ``curves`` has none (the main suite's, for a variant folder)
    """
    everything = {**(baselines or {}), **curves}
    finals = [transfer_metrics.final_iqm(c.returns, FINAL_EVALUATIONS) for c in [*everything.values(), *team_alone.values()]]
    best = max(finals)
    threshold = transfer_metrics.yardstick_threshold(floor, best)
    rows = []
    for label, c in curves.items():
        algo = c.results[0]["algo"]
        plain, dvft = everything.get(BASELINE[algo]), everything.get(f"dvft_{BASELINE[algo]}")
        if not algo.startswith("nsr_") or plain is None or dvft is None:
            continue
        alone = team_alone.get(label)
        if alone is None:
            rows.append(f"| {label} | {len(c.results)} | no team-alone curve (run before it was evaluated) ||||")
            continue
        if any(not np.array_equal(x.timesteps, c.timesteps) for x in (plain, dvft, alone)):
            continue
        if min(len(c.results), len(plain.results), len(dvft.results)) < MIN_SEEDS_FOR_INTERVALS:
            rows.append(f"| {label} | {len(c.results)} | fewer than {MIN_SEEDS_FOR_INTERVALS} seeds ||||")
            continue
        better = max((plain, dvft), key=lambda b: transfer_metrics.final_iqm(b.returns, FINAL_EVALUATIONS))
        jump = after_the_nsr_phase(c)
        verdicts = transfer_metrics.yardstick(c.timesteps, plain.returns, c.returns, alone.returns, better.returns, floor,
                                              best, jump, experiment.speed_goal, FINAL_EVALUATIONS, reps)  # fmt: skip
        rows.append(f"| {label} | {len(c.results)} | {verdicts['jump start']} (at {int(c.timesteps[jump]):,}) | "
                    f"{verdicts['final']} (against {better.results[0]['algo']}) | {verdicts['speed']} |")  # fmt: skip
    if not rows:
        return []
    tolerance = transfer_metrics.FINAL_TOLERANCE * (best - floor)
    return [
        f"Goals by the one yardstick (`zoo.transfer_metrics`, docs/design.md): IQMs over seeds [95% intervals]. A "
        f"random team {floor:.2f}, the best final IQM of any learner here {best:.2f}, so the threshold is "
        f"{threshold:.2f}. Jump start: under the router, minus the plain learner, at the first evaluation after every "
        f"seed's NSR phase; met when the whole interval lies above 0. Final: the team alone (router off) minus the "
        f"better of plain and DVFT; met when the interval's lower end lies above {-tolerance:.2f} (5% of best - "
        f"random). Speed: the plain learner's steps to the threshold over the team alone's, goal "
        f"{experiment.speed_goal:g}; a seed that never got there makes the ratio a bound (at least: plain censored; "
        "at most: the team censored), and both sides censored is not measured.", "",
        "| run | seeds | jump start | final, team alone | speed, team alone |",
        "|---|---:|---|---|---|",
        *rows,
    ]  # fmt: skip


def plot_experiment(
    experiment: Experiment,
    curves: dict[str, Curves],
    path: Path,
    linear_range: float,
    experts: float,
    team_alone: dict[str, Curves] | None = None,
) -> Path:
    """
    One panel per family, mean and one std over seeds; the NSR learners' teams alone (``team_alone``) dotted,
    in their learner's colour. Where a curve goes far below ``-linear_range`` (a random
    team's and the best final return), the return axis is linear within it and logarithmic beyond, so that a
    collapse to a large negative return (a routed deadlock on the grid world) does not squash the others flat.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Each curve in its algorithm's family's panel: the six learners, the tau sweep's and any other variant.
    panels = {name: [lab for lab, c in curves.items() if c.results[0]["algo"] in family] for name, family in FAMILIES.items()}
    crowded = max(len(labels) for labels in panels.values()) > 4  # a variant suite: the legends go below the panels
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for ax, (name, labels) in zip(axes, panels.items()):
        if crowded:  # more curves than the default cycle has colours
            ax.set_prop_cycle(color=plt.cm.tab20.colors)
        for label in labels:
            c = curves[label]
            std = c.returns.std(axis=0)
            shipped_tau = experiment.name == "tau" and label in ("nsr_vdn", "nsr_qmix")
            legend = f"{label}{' (shipped tau)' if shipped_tau else ''} ({len(c.results)} seeds)"
            (line,) = ax.plot(c.timesteps, c.mean, "--" if label in BASELINE.values() else "-", label=legend)
            ax.fill_between(c.timesteps, c.mean - std, c.mean + std, color=line.get_color(), alpha=0.15)
            alone = (team_alone or {}).get(label)
            if alone is not None:
                ax.plot(alone.timesteps, alone.mean, ":", color=line.get_color(), label=f"{label}, team alone (router off)")
        if abs(experts) <= 1.25 * linear_range:  # the grid worlds' experts deadlock at the doorway: far off
            ax.axhline(experts, color="gray", linestyle=":", linewidth=1, label="experts alone (all routed)")
        # A family with no finished run yet (a partial --report-only) leaves its panel empty.
        lowest = min((float((curves[lab].mean - curves[lab].returns.std(axis=0)).min()) for lab in labels), default=0.0)
        if lowest < -3 * linear_range:
            ax.set_yscale("symlog", linthresh=1.25 * linear_range, linscale=3)
        ax.set_title(f"{experiment.env_id}: {name} family")
        ax.set_xlabel("env steps (transfer phases included)")
        if crowded:
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2))
        else:
            ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("greedy team return per episode")
    fig.suptitle(f"{experiment.figure} on our tasks: mean and one std over seeds", fontsize=10, y=1.0 if crowded else 0.98)
    if not crowded:  # tight_layout would shrink the panels to fit legends below them; the tight bbox takes those in
        fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def similarity_figures(out: Path) -> list[str]:
    """Figures 5 and 6(b): D per cell and the greedy routed episode of each grid world's seed-0 NSR-QMIX."""
    from zoo.similarity import main as similarity

    lines = []
    for experiment, env_id in (("grid_map1", "GridWorldMap1-v0"), ("grid_map2", "GridWorldMap2-v0")):
        model = out / "runs" / experiment / "nsr_qmix" / "seed_0" / "model.zip"
        if model.is_file():
            similarity(["--env", env_id, "--trained-agent", str(model), "--out", str(out / "figures")])
            lines.append(f"![D per cell, {env_id}](figures/similarity_{env_id}.png)")
            lines.append(f"![trained NSR-QMIX episode, {env_id}](figures/trajectory_{env_id}.png)")
    return lines


def time_table(out: Path, experiments: tuple[Experiment, ...]) -> list[str]:
    """Training steps per second of every algorithm on every task (median over its runs), where the suite's
    process time went, and the wall time of its invocations."""
    results = [json.loads(p.read_text()) for p in sorted(out.glob("runs/*/*/seed_*/result.json"))]
    envs = list(dict.fromkeys(e.env_id for e in experiments))
    lines = ["| algo | " + " | ".join(f"`{env}`" for env in envs) + " |", "|---|" + "---:|" * len(envs)]
    for algo in ALL_ALGOS:
        speeds = [[r["steps_per_second"] for r in results if r["algo"] == algo and r["env"] == env] for env in envs]
        lines.append(f"| {algo} | " + " | ".join(f"{np.median(s):,.0f}" if s else "" for s in speeds) + " |")
    lines += ["", "| experiment | finished runs | process-hours |", "|---|---:|---:|"]
    for experiment in experiments:
        seconds = [r["seconds"] for r in results if r["experiment"] == experiment.name]
        lines.append(f"| {experiment.name} | {len(seconds)} | {sum(seconds) / 3600:.2f} |")
    wall = [json.loads(p.read_text()) for p in sorted(out.glob("invocations/*.json"))]
    sessions = ", ".join(f"{w['wall_s'] / 60:.0f} min, {w['finished_runs']} runs, {launched_by(w)} ({w['date']}"
                         + (f", code {w['code']})" if "code" in w else ")") for w in wall)  # fmt: skip
    total = sum(r["seconds"] for r in results) / 3600
    lines += ["", f"{len(results)} runs, {total:.2f} process-hours of training; the invocations took "
              f"{sum(w['wall_s'] for w in wall) / 3600:.2f} h of wall time in all "
              f"({sessions or 'none recorded'})."]  # fmt: skip
    return lines


def launched_by(invocation: dict[str, Any]) -> str:
    if invocation.get("launcher") == "ray":
        return f"Ray cluster at {invocation['address']}" if invocation.get("address") else f"local Ray, {invocation['workers']} CPUs"
    return f"{invocation['workers']} workers on {invocation['machine']}"


def report(suite: str, experiments: tuple[Experiment, ...], out: Path, threshold_from: Path | None = None) -> Path:
    """Tables and figures of whatever runs have finished; returns the path of ``report.md``. With ``threshold_from``,
    each experiment's best final return, the 100% of its threshold, is that folder's where it has the experiment."""
    (out / "figures").mkdir(parents=True, exist_ok=True)
    lines = [f"# Suite `{suite}`", ""]
    for experiment in experiments:
        curves = experiment_curves(out, experiment)
        if not curves:
            continue
        floor, experts = (float(team_returns(experiment.env_id, team).mean()) for team in ("random", "experts"))
        linear_range = max(abs(floor), *(abs(float(c.final.mean())) for c in curves.values() if c.final.mean() > floor), 1.0)
        team_alone = experiment_curves(out, experiment, team_alone=True)
        # The main folder's six learners of this experiment: the baselines of a variant folder's metrics and figure.
        main = {label: c for label in ALL_ALGOS if threshold_from and (c := load_curves(threshold_from, experiment.name, label))}
        reference = {**main, **experiment_curves(threshold_from, experiment)} if threshold_from else {}
        shown = {**{label: c for label, c in main.items() if label not in curves}, **curves}
        figure = plot_experiment(experiment, shown, out / "figures" / f"{experiment.name}.png", linear_range, experts, team_alone)
        lines += [f"## {experiment.figure}: `{experiment.env_id}` ({experiment.name})", ""]
        best = (max(float(c.final.mean()) for c in reference.values()), f" of `{threshold_from}`") if reference else None
        lines += experiment_table(experiment, curves, floor, experts, best, team_alone)
        table_best = best[0] if best else max(float(c.final.mean()) for c in curves.values())
        metrics = metrics_table(curves, floor, table_best, team_alone, reference)
        lines += ["", *metrics] if metrics else []
        goals = goals_table(experiment, curves, team_alone, floor, reference)
        lines += ["", *goals] if goals else []
        rerun = rerun_table(curves, reference, threshold_from)
        lines += ["", *rerun] if rerun else []
        lines += ["", f"![{experiment.figure}](figures/{figure.name})", ""]
    lines += ["## Figures 5 and 6(b): similarity and a trained team's routed episode", ""] + similarity_figures(out)
    lines += ["", "## Time", ""] + time_table(out, experiments)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    from zoo.hyperparams import UsageError
    from zoo.cli import StoreDict
    from zoo.user_tasks import add_task_arguments, import_task_modules

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", choices=sorted(SUITES), default="paper")
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds (0, 1, ...)")
    parser.add_argument("--budget", choices=("small", "full"), default="full")
    parser.add_argument("--workers", type=int, default=2, help="runs at a time (with --launcher ray, the local instance's CPUs)")
    parser.add_argument("--launcher", choices=("local", "ray"), default="local",
                        help="a local process pool, or one Ray task per run (pip install 'sb3-nsr[distributed]')")
    parser.add_argument("--address", default=None, help="with --launcher ray: the cluster (auto, or host:port); "
                        "default a local Ray instance")
    parser.add_argument("--out", type=Path, default=None, help="results folder (default benchmarks/<suite>_<budget>)")
    parser.add_argument("--only", nargs="+", default=None, help="experiment names")
    parser.add_argument("--algos", nargs="+", choices=ALL_ALGOS, default=None, help="run only these algorithms")
    parser.add_argument("--labels", nargs="+", default=None, help="run only these variants (a suite's labels, e.g. nsr_qmix_auto)")
    parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default={}, help="overrides k:v")
    parser.add_argument("--report-only", action="store_true", help="tables and figures of the finished runs")
    parser.add_argument("--threshold-from", type=Path, default=None, help="the folder whose best final returns set the thresholds")
    add_task_arguments(parser)
    args = parser.parse_args(argv)
    if args.address and args.launcher != "ray":
        parser.error("--address needs --launcher ray")
    if args.launcher == "ray" and importlib.util.find_spec("ray") is None:
        parser.error("--launcher ray needs Ray: pip install 'sb3-nsr[distributed]'")
    task_modules = (tuple(args.gym_packages), tuple(map(str, args.layout)))
    try:
        import_task_modules(*task_modules)  # algorithms a user registers (zoo.registry.register_algo) too
    except UsageError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2

    experiments = SUITES[args.suite]
    if args.only:
        unknown = set(args.only) - {e.name for e in experiments}
        if unknown:
            parser.error(f"unknown experiments {sorted(unknown)}; the suite has {[e.name for e in experiments]}")
        experiments = tuple(e for e in experiments if e.name in args.only)
    if args.labels and (unknown := set(args.labels) - {label for e in experiments for label in e.variants}):
        known = sorted({label for e in experiments for label in e.variants})
        parser.error(f"unknown labels {sorted(unknown)}; the experiments have {known}")
    out = args.out or Path("benchmarks") / f"{args.suite}_{args.budget}"
    out.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        log = out / "invocations" / f"{time.strftime('%Y%m%d-%H%M%S')}.json"
        jobs = plan(experiments, args.seeds, args.budget, out, args.hyperparams, args.algos, task_modules, args.labels)
        run_suite(jobs, args.workers, log, args.launcher, args.address)
    path = report(args.suite, SUITES[args.suite], out, args.threshold_from)
    print(path.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
