"""Every shipped hyperparameter entry through the commands a user types.

For each (algorithm, env id) a user can run from the shipped ``hyperparams/*.yml`` (every entry of every file,
and the ``default`` entry on each shipped team id without an entry of its own), ``zoo.train`` runs a few hundred
steps and ``zoo.train -optimize`` one trial, each with the entry exactly as shipped (its ``n_envs`` included:
a check made on fewer envs than the run has once let an entry through the tests that the command refused).
The commands run in this process (``zoo.train.main``, what ``python -m zoo.train`` calls), so that forty of
them do not pay forty interpreter starts; ``tests/test_zoo.py`` runs them as subprocesses.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import yaml

from zoo import hyperparams as hp
from zoo.registry import ALGOS
from zoo.train import main as zoo_train


SHIPPED_TEAM_IDS = ("GridWorldMap1-v0", "GridWorldMap2-v0", "PredatorPrey-v0", "PacMan-v0")


def shipped_pairs() -> list[tuple[str, str]]:
    """Every (algo, env id) of the shipped yaml files, and each team algorithm's ``default`` on the shipped team
    ids it has no entry for."""
    pairs = []
    for algo in sorted(ALGOS):
        entries = yaml.safe_load(hp.hyperparams_file(algo).read_text())
        pairs += [(algo, env_id) for env_id in entries if env_id != "default"]
        if algo != "dqn":
            pairs += [(algo, env_id) for env_id in SHIPPED_TEAM_IDS if env_id not in entries]
    return pairs


PAIRS = shipped_pairs()
COMMON = ["-n", "300", "--seed", "0", "-v", "0", "--eval-episodes", "1"]


def test_every_shipped_team_task_and_algorithm_is_covered():
    team_algos = [algo for algo in ALGOS if algo != "dqn"]
    for env_id in SHIPPED_TEAM_IDS:
        assert {algo for algo, e in PAIRS if e == env_id} == set(team_algos), env_id
    assert sum(algo == "dqn" for algo, _ in PAIRS) == 8  # the shipped experts' and opponents' source ids


@pytest.mark.parametrize("algo, env_id", PAIRS, ids=[f"{a}-{e}" for a, e in PAIRS])
def test_train_runs_the_shipped_entry(tmp_path, algo, env_id):
    assert zoo_train(["--algo", algo, "--env", env_id, "-f", str(tmp_path), "--eval-freq", "200", *COMMON]) == 0
    run = tmp_path / algo / f"{env_id}_1"
    assert (run / f"{env_id}.zip").is_file() and (run / "evaluations.npz").is_file()
    config = yaml.safe_load((run / env_id / "config.yml").read_text())
    assert config["n_envs"] == hp.load_entry(algo, env_id).get("n_envs", 1)  # the entry's own n_envs ran


@pytest.mark.parametrize("algo, env_id", PAIRS, ids=[f"{a}-{e}" for a, e in PAIRS])
def test_optimize_completes_a_trial_of_the_shipped_entry(tmp_path, algo, env_id):
    arguments = ["-optimize", "--n-trials", "1", "--n-evaluations", "1", "--storage", "memory", "--sampler", "random"]
    assert zoo_train(["--algo", algo, "--env", env_id, "-f", str(tmp_path), *arguments, *COMMON]) == 0
    (report,) = Path(tmp_path, algo).glob("report_*/report.csv")
    with open(report) as f:
        states = [row["state"] for row in csv.DictReader(f)]
    assert states == ["COMPLETE"]  # a trial the learner refuses is counted as pruned, so the state says it ran
