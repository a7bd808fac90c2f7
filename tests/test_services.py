"""The zoo on real engines (marker ``services``, run by CI like every other test): Optuna studies on a PostgreSQL
server of the session's own, workers SIGKILLed mid-trial on PostgreSQL and on the journal file, and the small
suite on a local Ray instance."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import pytest
from optuna.storages import JournalStorage, RDBStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import TrialState

from zoo import benchmark

pytestmark = pytest.mark.services

ROOT = Path(__file__).resolve().parents[1]
# Small trials: learning starts early, a small buffer, one env; every trial runs to its end (no pruner).
TRIAL = ["--algo", "qmix", "--env", "GridWorldMap1-v0", "-optimize", "--study-name", "s", "--n-evaluations", "2",
         "--eval-episodes", "1", "--sampler", "random", "--pruner", "none", "-v", "0",
         "-params", "n_envs:1", "learning_starts:50", "buffer_size:1000"]  # fmt: skip


def worker(log: Path, storage: str | None, *args: str) -> subprocess.Popen:
    storage_args = ["--storage", storage] if storage else []
    return subprocess.Popen([sys.executable, "-m", "zoo.train", *TRIAL, "-f", str(log), *storage_args, *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip


def test_two_workers_share_a_study_on_postgresql(postgres, tmp_path):
    url = postgres.create_database("two_workers")
    workers = [worker(tmp_path, url, "-n", "200", "--n-trials", "2", "--seed", seed) for seed in ("1", "2")]
    outputs = [w.communicate(timeout=300) for w in workers]
    assert [w.returncode for w in workers] == [0, 0], [err for _, err in outputs]
    assert all(f"Study 's' in {url}" in out for out, _ in outputs)  # where the study lives, printed
    study = optuna.load_study(study_name="s", storage=RDBStorage(url))
    assert len(study.trials) == 4 and all(t.state == TrialState.COMPLETE for t in study.trials)
    assert len({t.number for t in study.trials}) == 4
    report = tmp_path / "qmix" / "report_GridWorldMap1-v0_s" / "report.csv"
    assert len(report.read_text().splitlines()) == 1 + 4


def _open(storage_kind: str, postgres, tmp_path: Path) -> tuple[str, object]:
    if storage_kind == "postgresql":
        url = postgres.create_database("sigkill")
        return url, RDBStorage(url)
    path = tmp_path / "study.journal"
    return str(path), JournalStorage(JournalFileBackend(str(path)))


def _trials(storage) -> list[optuna.trial.FrozenTrial]:
    try:
        return optuna.load_study(study_name="s", storage=storage).trials
    except KeyError:  # the worker has not created the study yet
        return []


@pytest.mark.timeout(600)
@pytest.mark.parametrize("storage_kind", ["postgresql", "journal"])
def test_a_killed_workers_trial_is_failed_and_retried(storage_kind, request, tmp_path):
    postgres = request.getfixturevalue("postgres") if storage_kind == "postgresql" else None
    storage, reader = _open(storage_kind, postgres, tmp_path)
    beats = ["--heartbeat-interval", "1", "--grace-period", "4"]
    doomed = worker(tmp_path, storage, "-n", "1000", "--n-trials", "50", "--seed", "1", *beats)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:  # until one trial has finished and the next is under way
        trials = _trials(reader)
        if any(t.state == TrialState.COMPLETE for t in trials) and any(t.state == TrialState.RUNNING for t in trials):
            break
        assert doomed.poll() is None, doomed.communicate()
        time.sleep(0.2)
    os.kill(doomed.pid, signal.SIGKILL)
    doomed.communicate()
    before = _trials(reader)
    (killed,) = [t for t in before if t.state == TrialState.RUNNING]  # left RUNNING by the dead worker
    finished = {t.number: (t.state, t.value, t.params) for t in before if t.state.is_finished()}
    assert finished

    time.sleep(5)  # past the grace period since the killed trial's last heartbeat
    rescuer = worker(tmp_path, storage, "-n", "1000", "--n-trials", "1", "--seed", "2", *beats)
    out, err = rescuer.communicate(timeout=240)
    assert rescuer.returncode == 0, err

    after = {t.number: t for t in _trials(reader)}
    assert after[killed.number].state == TrialState.FAIL  # marked failed by the next worker to start a trial
    (retry,) = [t for t in after.values() if t.system_attrs.get("failed_trial") == killed.number]
    # Run again with the killed trial's parameters (a kill while the sampler was still choosing leaves the rest
    # to be chosen again).
    assert retry.state == TrialState.COMPLETE and killed.params.items() <= retry.params.items()
    assert {n: (after[n].state, after[n].value, after[n].params) for n in finished} == finished  # nothing finished is lost
    assert len(after) == len(before) + 1


def suite(*args: str) -> subprocess.CompletedProcess:
    """``python -m zoo.benchmark``, as a user runs it: each Ray invocation starts and ends its own Ray instance."""
    return subprocess.run([sys.executable, "-m", "zoo.benchmark", *args], cwd=ROOT, capture_output=True, text=True, timeout=500)


@pytest.mark.timeout(900)
def test_the_small_suite_on_a_local_ray_instance(tmp_path):
    """Ray's run folders hold what the local launcher's hold, file for file and value for value."""
    # The seeds of a label as one seed batch: a batch is one Ray task, whose folders come back one per seed.
    argv = ["--only", "grid_map1", "--algos", "vdn", "nsr_vdn", "--budget", "small", "--seeds", "2", "--workers", "2",
            "--seed-batch", "2"]  # fmt: skip
    on_ray = suite(*argv, "--launcher", "ray", "--out", str(tmp_path / "ray"))
    assert on_ray.returncode == 0, on_ray.stderr
    assert benchmark.main([*argv, "--out", str(tmp_path / "local")]) == 0
    runs = {folder: sorted(p.relative_to(tmp_path / folder) for p in (tmp_path / folder / "runs").rglob("*") if p.is_file())
            for folder in ("ray", "local")}  # fmt: skip
    assert runs["ray"] == runs["local"] and len(runs["ray"]) == 2 * (2 + 4)  # vdn: 2 files a seed; nsr_vdn: 4 (+ team alone, routing)
    for name in runs["ray"]:
        ray_file, local_file = tmp_path / "ray" / name, tmp_path / "local" / name
        if name.suffix == ".npz":
            ray_data, local_data = np.load(ray_file), np.load(local_file)
            assert all(np.array_equal(ray_data[key], local_data[key], equal_nan=True) for key in local_data.files), name
        else:
            ray_result, local_result = json.loads(ray_file.read_text()), json.loads(local_file.read_text())
            for timing in ("seconds", "steps_per_second"):
                ray_result.pop(timing), local_result.pop(timing)
            assert ray_result == local_result, name
    (invocation,) = [json.loads(p.read_text()) for p in (tmp_path / "ray" / "invocations").glob("*.json")]
    assert invocation["launcher"] == "ray" and invocation["finished_runs"] == 4

    # A rerun resumes the same way as the local launcher's: only the unfinished run goes to Ray again.
    (tmp_path / "ray" / "runs" / "grid_map1" / "vdn" / "seed_1" / "result.json").unlink()
    rerun = suite(*argv, "--launcher", "ray", "--out", str(tmp_path / "ray"))
    assert rerun.returncode == 0, rerun.stderr
    assert "4 runs, 3 already finished, 1 to go" in rerun.stdout
    assert (tmp_path / "ray" / "runs" / "grid_map1" / "vdn" / "seed_1" / "result.json").is_file()
