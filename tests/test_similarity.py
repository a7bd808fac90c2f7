"""``python -m zoo.similarity``: D per cell of the NSR model fitted under the shipped experts (Figure 5a)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np

from sb3_nsr.envs.gridworld_v0 import MAPS, bfs_distances, parse_layout
from zoo.similarity import CSV_COLUMNS, Row, episode_lines, largest, median_lines, similarity_table, write_csv

ENV = "GridWorldMap1-v0"
ROOT = Path(__file__).resolve().parents[1]
LAYOUT = parse_layout(MAPS["map1"])
FLOOR = {tuple(int(x) for x in c) for c in np.argwhere(~LAYOUT.walls)}
# Measured (bootstrapped, delta 0.8, gamma 0.9, random NSR-phase starts, seeds 0-2, 10k and 20k NSR steps; BENCHMARKS.md,
# "Which NSR target"): with N = 2 (the paper's Definition 3 takes N > 1) robot 1's four largest D lie within two
# steps of the doorway, as in Figure 5a; with N = 1, D looks one step ahead, and only the doorway and the cell
# before it stand out.
CI_NSR_STEPS = 10_000


def _rows(n_step: int):
    return similarity_table(ENV, nsr_steps=CI_NSR_STEPS, n_step=n_step, delta=0.8, target="bootstrapped", gamma=0.9, seed=0)


def test_csv_columns_and_rows(tmp_path: Path) -> None:
    rows = similarity_table(ENV, nsr_steps=600, n_step=1, delta=0.8, target="bootstrapped", gamma=0.9, seed=0)
    path = write_csv(rows, tmp_path / "s.csv")
    with open(path, newline="") as file:
        reader = csv.DictReader(file)
        assert tuple(reader.fieldnames) == CSV_COLUMNS
        read = list(reader)
    # Every floor cell but the robot's own goal, where its episode ends and D is not defined.
    assert len(read) == 2 * (len(FLOOR) - 1)
    for agent in ("robot_1", "robot_2"):
        cells = [(int(r["row"]), int(r["col"])) for r in read if r["agent"] == agent]
        assert len(cells) == len(set(cells)) and set(cells) == FLOOR - {LAYOUT.goals[agent]}
    assert all(float(r["D"]) >= 0 and int(r["visits"]) >= 0 for r in read)
    # One start view per robot per step, less the steps robot 1 spent on its goal (not in the table)
    assert 0 < sum(int(r["visits"]) for r in read if r["agent"] == "robot_1") <= 600
    doorway = bfs_distances(LAYOUT.walls, LAYOUT.doorways[0])
    assert all(r.doorway_distance == doorway[r.row, r.col] for r in rows)


def test_issue_check_four_largest_within_two_steps() -> None:
    """The issue: on GridWorldMap1-v0 robot 1's four largest D lie within two steps of the doorway (Figure 5a)."""
    top = largest(_rows(n_step=2), "robot_1")
    assert all(r.doorway_distance <= 2 for r in top), [(r.row, r.col, r.D, r.doorway_distance) for r in top]


def test_one_step_distances_single_out_the_doorway_and_its_approach() -> None:
    top = largest(_rows(n_step=1), "robot_1")
    assert all(r.doorway_distance <= 1 for r in top[:2]), [(r.row, r.col, r.D, r.doorway_distance) for r in top]
    assert top[2].D < top[1].D / 4


def test_median_lines() -> None:
    rows = [Row("robot_1", 0, c, 1, d, dist) for c, (d, dist) in enumerate([(4.0, 0), (2.0, 2), (1.0, 1), (0.5, 3), (0.3, 6)])]
    assert median_lines(rows) == "robot_1: median D 2.00 within 2 steps of the doorway, 0.40 elsewhere"


def test_episode_lines() -> None:
    episode = {"paths": [[(3, 4), (2, 4), (5, 9)], [(3, 6), (4, 6), (4, 7)]],
               "distances": np.array([[4.31, 4.57], [np.nan, 0.4]]), "routed": np.array([[False, False], [False, True]])}
    assert episode_lines(episode).splitlines() == [
        "step 0: cells (3,4), (3,6)  D 4.31, 4.57  acting team, team",
        "step 1: cells (2,4), (4,6)  D -, 0.40  acting team, expert",
    ]


def test_command_writes_the_three_files(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "zoo.similarity", "--nsr-steps", "300", "--out", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    for name in (f"similarity_{ENV}.png", f"similarity_{ENV}.csv", f"trajectory_{ENV}.png"):
        assert (tmp_path / name).is_file() and (tmp_path / name).stat().st_size > 0
        assert f"wrote {tmp_path / name}" in proc.stdout
    assert "robot_1" in proc.stdout and "doorway distance" in proc.stdout
    assert "robot_1: median D" in proc.stdout and "within 2 steps of the doorway" in proc.stdout


def test_a_task_neither_a_grid_world_nor_with_a_view_measure_is_refused(tmp_path: Path, capsys) -> None:
    from zoo.similarity import main

    assert main(["--env", "PacMan-v0", "--out", str(tmp_path)]) == 2
    assert "view_measure" in capsys.readouterr().err and not list(tmp_path.iterdir())


def test_a_task_s_view_measure_profiles_d(monkeypatch) -> None:
    import dataclasses

    import sb3_nsr
    from sb3_nsr.registration import _TEAM_TASKS
    from zoo.similarity import view_measure_profile

    # Predator-prey's profile, by each adversary's own x position instead of its distance to the prey.
    task = sb3_nsr.team_task("PredatorPrey-v0")
    by_x = sb3_nsr.ViewMeasure("x", lambda views: views[..., 2], (-np.inf, 0.0, np.inf))
    monkeypatch.setitem(_TEAM_TASKS, "PredatorPrey-v0", dataclasses.replace(task, view_measure=by_x))
    rows = view_measure_profile("PredatorPrey-v0", nsr_steps=300, n_step=1, delta=0.8, target="bootstrapped", gamma=0.95, seed=0)
    assert [row["bin"] for row in rows] == ["-inf-0", "0-inf"]
    samples = sum(row["samples"] for row in rows)  # every adversary's view of every step of a finished episode
    assert 0 < samples <= 3 * 300 and samples % 3 == 0 and all(row["D_mean"] >= 0 for row in rows)
