"""The runs of a suite: planned as jobs, each trained in a process of a local pool or as a Ray task, its folder
written as it goes; a folder with ``result.json`` is finished, so a killed suite resumes where it stopped."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from zoo.benchmark.suites import N_EVALUATIONS, ROUTING, SMALL_BUDGET, Experiment
from zoo.callbacks import TEAM_ALONE
from zoo.runs import in_fresh_processes, shipped_run


#: A seed batch is saved this many times over its budget (``SeedBatch.save``: its runs whole, their callbacks with
#: them), so that a suite killed mid-batch takes the batch up where it was saved; the file goes once the batch ends.
SAVES_PER_BATCH = 10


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
    #: ``--gym-packages`` and ``--layout``, imported first by the job's fresh process
    task_modules: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())


def run_job(job: Job) -> dict[str, Any]:
    """Train one seed, writing its evaluations as it goes and ``result.json`` at the end."""
    return run_batch((job,))[0]


def run_batch(jobs: tuple[Job, ...]) -> list[dict[str, Any]]:
    """
    Train the seeds of one label (:func:`seed_batches`): one alone, or several in one process as one seed batch
    (:class:`sb3_nsr.common.seed_batch.SeedBatch`). Each seed writes its folder as a run alone writes it: its
    evaluations as it goes, ``result.json`` at the end, with the batch's size and wall time.
    """
    import torch as th

    from sb3_nsr.common.seed_batch import SeedBatch
    from zoo.user_tasks import import_task_modules

    th.set_num_threads(1)
    import_task_modules(*jobs[0].task_modules)
    runs = [_prepared_run(job) for job in jobs]
    n_timesteps = runs[0][0].n_timesteps
    start = time.perf_counter()
    taken_up_at = None
    if len(runs) == 1:
        runs[0][0].model.learn(n_timesteps, callback=runs[0][1])
    else:
        saved = batch_file(jobs)
        save_every = dict(save_path=saved, save_freq=max(n_timesteps // SAVES_PER_BATCH, 1))
        if saved.is_file():  # a batch killed mid-run: taken up where it was saved, as if it had not stopped
            batch = SeedBatch.load(saved)
            taken_up_at = batch.num_timesteps
            runs = [(replace(shipped, model=learner), callbacks) for (shipped, _), learner, callbacks in zip(runs, batch.learners, batch.callbacks)]
            batch.learn(n_timesteps - taken_up_at, callback=batch.callbacks, reset_num_timesteps=False, **save_every)
        else:
            batch = SeedBatch([shipped.model for shipped, _ in runs])
            batch.learn(n_timesteps, callback=[callbacks for _, callbacks in runs], **save_every)
        saved.unlink(missing_ok=True)
    seconds = time.perf_counter() - start
    return [_finished_run(job, shipped, callbacks[0], seconds, len(jobs), taken_up_at) for job, (shipped, callbacks) in zip(jobs, runs)]


def batch_file(jobs: tuple[Job, ...]) -> Path:
    """Where a seed batch of ``jobs`` is saved as it runs (:data:`SAVES_PER_BATCH`): beside its seeds' folders, named
    by them, so that a suite rerun with another ``--seed-batch`` starts its batches anew."""
    return Path(jobs[0].run_dir).parent / f"seed_batch_{'_'.join(str(job.seed) for job in jobs)}.pt"


def _prepared_run(job: Job) -> tuple[Any, list[Any]]:
    """The job's model and its callbacks: the evaluation first, and for NSR-VFT the team alone's and the routing log."""
    from zoo.callbacks import RoutedEvalCallback, RoutingLogCallback, TeamAloneEvalCallback

    run_dir = Path(job.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    shipped = shipped_run(job.algo, job.env_id, job.seed, job.overrides)
    eval_every = max(shipped.n_timesteps // N_EVALUATIONS // shipped.n_envs, 1)
    callbacks = [RoutedEvalCallback(shipped.make_eval_env(job.seed), n_eval_episodes=job.n_eval_episodes,
                                    eval_freq=eval_every, log_path=str(run_dir), verbose=0)]  # fmt: skip
    if hasattr(shipped.model, "configure_router"):  # NSR-VFT: also the team alone, on the same episodes, and its routing
        callbacks.append(TeamAloneEvalCallback(shipped.make_eval_env(job.seed), n_eval_episodes=job.n_eval_episodes,
                                               eval_freq=eval_every, log_path=str(run_dir / TEAM_ALONE), verbose=0))  # fmt: skip
        callbacks.append(RoutingLogCallback(run_dir / ROUTING, eval_every))
    return shipped, callbacks


def _finished_run(job: Job, shipped: Any, evaluation: Any, seconds: float, seed_batch: int, taken_up_at: int | None = None) -> dict[str, Any]:
    run_dir = Path(job.run_dir)
    model = shipped.model
    result = {
        "experiment": job.experiment, "label": job.label, "algo": job.algo, "env": job.env_id, "seed": job.seed,
        "overrides": job.overrides, "steps": model.num_timesteps, "seconds": round(seconds, 1),
        "steps_per_second": round(model.num_timesteps / seconds, 1), "seed_batch": seed_batch,
        "routed_fraction": getattr(model, "routed_fraction", None), "last_return": evaluation.last_mean_reward,
        "nsr_phase_steps": getattr(model, "nsr_phase_steps", None),
    }  # fmt: skip
    if taken_up_at is not None:  # its seconds are its last process's, from this step on
        result["taken_up_at"] = taken_up_at
    if job.seed == 0 and job.label == "nsr_qmix":
        model.save(run_dir / "model.zip")  # the report's similarity and trajectory figures read the grid worlds'
    (run_dir / "result.json").write_text(json.dumps(result, indent=1) + "\n")
    return result


def seed_batches(jobs: list[Job], seed_batch: int) -> list[tuple[Job, ...]]:
    """
    The jobs in batches of up to ``seed_batch`` seeds of one label (one experiment, one variant), in the order of
    their first seeds; a label whose learner cannot train as a seed batch (:func:`sb3_nsr.common.seed_batch.batchable`:
    a registered algorithm with an update of its own) runs seed by seed.
    """
    from sb3_nsr.common.seed_batch import batchable
    from zoo.registry import ALGOS

    by_label: dict[tuple[str, str], list[Job]] = {}
    for job in jobs:
        by_label.setdefault((job.experiment, job.label), []).append(job)
    batches = []
    for label_jobs in by_label.values():
        size = seed_batch if batchable(ALGOS[label_jobs[0].algo].algo_class) else 1
        batches += [tuple(label_jobs[i : i + size]) for i in range(0, len(label_jobs), size)]
    return batches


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
                base = experiment.nsr_start(algo) if algo.startswith("nsr_") else {}
                overrides = {**base, **(params or {}), **variant, **budget_overrides}
                run_dir = out / "runs" / experiment.name / label / f"seed_{seed}"
                jobs.append(Job(experiment.name, label, algo, experiment.env_id, seed, overrides, n_episodes, str(run_dir),
                                task_modules))  # fmt: skip
    return jobs


def run_batch_elsewhere(jobs: tuple[Job, ...]) -> list[tuple[dict[str, Any], dict[str, bytes]]]:
    """
    :func:`run_batch` in scratch folders of the machine it runs on. Returns each seed's result and the files of its
    run folder, for the caller to write where :func:`run_batch` would have: a cluster's nodes need not share a disk.
    """
    with tempfile.TemporaryDirectory(prefix="sb3-nsr-run-") as scratch:
        folders = [Path(scratch) / f"seed_{job.seed}" for job in jobs]
        results = run_batch(tuple(replace(job, run_dir=str(folder)) for job, folder in zip(jobs, folders)))
        return [(result, {str(path.relative_to(folder)): path.read_bytes() for path in folder.rglob("*") if path.is_file()})
                for result, folder in zip(results, folders)]  # fmt: skip


def write_run_files(run_dir: Path, files: dict[str, bytes]) -> None:
    """``result.json`` last: a run folder counts as finished only once everything else is in it."""
    for name in sorted(files, key=lambda name: name == "result.json"):
        path = run_dir / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(files[name])


def local_launcher(batches: list[tuple[Job, ...]], workers: int) -> Iterator[dict[str, Any]]:
    """Each batch of runs (:func:`seed_batches`) in a fresh local process, ``workers`` at a time; results as the
    batches end."""
    for results in in_fresh_processes(run_batch, batches, workers):
        yield from results


def ray_launcher(batches: list[tuple[Job, ...]], workers: int, address: str | None = None) -> Iterator[dict[str, Any]]:
    """
    Each batch of runs (:func:`seed_batches`) as one Ray task of one CPU: on a local Ray instance of ``workers``
    CPUs, or on the cluster at ``address`` (``auto``: the one this machine belongs to), which decides how many run at
    once. Ray retries a task whose worker died (up to three times); the run folders are written here, as the
    batches end.
    """
    import ray

    if address:
        ray.init(address=address)
    else:
        ray.init(num_cpus=workers, include_dashboard=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=3)(run_batch_elsewhere)
        pending = {remote.remote(batch): batch for batch in batches}
        while pending:
            (ready,), _ = ray.wait(list(pending), num_returns=1)
            batch = pending.pop(ready)
            for job, (result, files) in zip(batch, ray.get(ready)):
                write_run_files(Path(job.run_dir), files)
                yield result
    finally:
        ray.shutdown()


def code_version() -> str:
    """The commit of the checkout whose code the runs import, marked when its code has uncommitted changes (a run
    belongs with the code it ran); the installed version outside a checkout."""
    root = Path(__file__).resolve().parents[2]
    git = ["git", "-C", str(root)]
    try:
        commit = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        changed = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no", "--", "sb3_nsr", "wrappers", "zoo",
                                  "hyperparams"], capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        from importlib.metadata import version

        return f"sb3-nsr {version('sb3-nsr')}"
    return f"{commit} with uncommitted changes" if changed else commit


def run_suite(jobs: list[Job], workers: int, log: Path, launcher: str = "local", address: str | None = None,
              seed_batch: int = 1) -> None:  # fmt: skip
    """
    Run the unfinished jobs, ``workers`` batches at a time, reporting each run as it ends.

    :param log: JSON file of this invocation, rewritten after every run (a killed invocation keeps its time)
    :param launcher: ``"local"`` (a process pool) or ``"ray"`` (:func:`ray_launcher`, at ``address``)
    :param seed_batch: up to this many unfinished seeds of a label train in one process (:func:`seed_batches`)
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
    if seed_batch > 1:
        invocation["seed_batch"] = seed_batch
    log.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    batches = seed_batches(todo, seed_batch)
    results = ray_launcher(batches, workers, address) if launcher == "ray" else local_launcher(batches, workers)
    with tqdm(total=len(todo), unit="run") as bar:
        for result in results:
            bar.update()
            invocation.update(finished_runs=bar.n, wall_s=round(time.perf_counter() - start, 1))
            log.write_text(json.dumps(invocation) + "\n")
            bar.write(f"  {result['experiment']} {result['label']} seed {result['seed']}: last evaluation "
                      f"{result['last_return']:.1f}, {result['steps']:,} steps in {result['seconds']:.0f} s")  # fmt: skip
