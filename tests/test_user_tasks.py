"""A user's own tasks, from outside the package, end to end through the zoo's commands.

A PettingZoo task written here (two walkers on a line) is declared with ``sb3_nsr.register_team_task`` in a module
of the test's folder and reaches every command through ``--gym-packages``; a grid map written here reaches them
through ``--layout``. Budgets are CI-sized: the commands must run through, their numbers mean nothing.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

LINE_TASK = '''
"""Two walkers on a line of 5 cells, both starting in the middle; each must reach its own end."""

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

import sb3_nsr

LENGTH = 5
GOALS = {"left": 0, "right": LENGTH - 1}


class LineEnv(ParallelEnv):
    metadata = {"name": "line_v0", "render_modes": []}

    def __init__(self, walkers=("left", "right"), max_cycles=10, render_mode=None):
        self.possible_agents = list(walkers)
        self.max_cycles = max_cycles
        self.render_mode = render_mode

    def observation_space(self, agent):
        return spaces.Box(0.0, 1.0, (2 * LENGTH,), np.float32)  # its own cell, then the other walker's

    def local_observation_space(self, agent):
        return spaces.Box(0.0, 1.0, (LENGTH,), np.float32)  # what it sees alone: its own cell

    def action_space(self, agent):
        return spaces.Discrete(3)  # stay, left, right

    @property
    def state_space(self):
        return spaces.Box(0.0, 1.0, (2 * LENGTH,), np.float32)

    def state(self):
        return np.concatenate([self._one_hot(self.cells.get(a)) for a in ("left", "right")])

    def _one_hot(self, cell):
        view = np.zeros(LENGTH, np.float32)
        if cell is not None:
            view[cell] = 1.0
        return view

    def _observe(self):
        observations, infos = {}, {}
        for agent in self.agents:
            others = [a for a in self.possible_agents if a != agent]
            other = self._one_hot(self.cells.get(others[0])) if others else np.zeros(LENGTH, np.float32)
            observations[agent] = np.concatenate([self._one_hot(self.cells[agent]), other])
            infos[agent] = {"local_obs": self._one_hot(self.cells[agent])}
        return observations, infos

    def reset(self, seed=None, options=None):
        self.agents = list(self.possible_agents)
        self.cells = {agent: LENGTH // 2 for agent in self.agents}
        self.t = 0
        return self._observe()

    def step(self, actions):
        self.t += 1
        rewards, terminations = {}, {}
        for agent, action in actions.items():
            self.cells[agent] = int(np.clip(self.cells[agent] + (0, -1, 1)[action], 0, LENGTH - 1))
            terminations[agent] = self.cells[agent] == GOALS[agent]
            rewards[agent] = 1.0 if terminations[agent] else 0.0
        truncations = {agent: self.t >= self.max_cycles for agent in self.agents}
        observations, infos = self._observe()
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos


sb3_nsr.register_team_task(
    "Line-v0",
    LineEnv,
    sources={"left": "LineLeft-v0", "right": "LineRight-v0"},
    source_envs={
        "LineLeft-v0": functools.partial(LineEnv, walkers=("left",)),
        "LineRight-v0": functools.partial(LineEnv, walkers=("right",)),
    },
    solved_return=2.0,
)
'''

# Another size than map1 and map2, the doorway off-centre.
LAYOUT = """
##########
#1....#.2#
#.....#..#
#.....D..#
#b....#.a#
##########
"""


def run(command: list[str], folder: Path) -> str:
    result = subprocess.run([sys.executable, "-m", *command], cwd=folder, capture_output=True, text=True)
    assert result.returncode == 0, f"{' '.join(command)}\n{result.stdout}\n{result.stderr}"
    return result.stdout + result.stderr


@pytest.fixture
def line_task(tmp_path):
    (tmp_path / "line_task.py").write_text(LINE_TASK)
    return tmp_path


def test_a_task_of_your_own_trains_experts_and_a_team_and_plays(line_task):
    folder, task = line_task, ["--gym-packages", "line_task"]
    run(["zoo.train_experts", "--team", "Line-v0", "--out", "experts", "-n", "400", "--eval-episodes", "2", *task], folder)
    for source_id in ("LineLeft-v0", "LineRight-v0"):
        metadata = yaml.safe_load((folder / "experts" / source_id / "metadata.yml").read_text())
        assert metadata["env_id"] == source_id and metadata["n_timesteps"] == 400
        assert "--gym-packages line_task" in metadata["regenerate"]

    run(["zoo.train", "--algo", "nsr_qmix", "--env", "Line-v0", "--expert-dir", "experts", "-n", "800",
         "--eval-freq", "400", "--eval-episodes", "2", "-params", "nsr_steps:300", "learning_starts:100", *task], folder)  # fmt: skip
    run_folder = folder / "logs" / "nsr_qmix" / "Line-v0_1"
    assert (run_folder / "Line-v0.zip").is_file()
    assert list(np.load(run_folder / "evaluations.npz")["timesteps"]) == [400, 800]

    played = run(["zoo.enjoy", "--algo", "nsr_qmix", "--env", "Line-v0", "--expert-dir", "experts", "-n", "30",
                  "--no-render", *task], folder)  # fmt: skip
    assert "Episode 1: return" in played


def test_a_layout_of_your_own_trains_experts_and_a_team_and_draws_d(tmp_path):
    (tmp_path / "small_room.txt").write_text(textwrap.dedent(LAYOUT))
    layout = ["--layout", "small_room.txt"]
    out = run(["zoo.train_experts", "--team", "SmallRoom-v0", "--out", "experts", "-n", "400", "--eval-episodes", "2", *layout], tmp_path)
    assert "team id SmallRoom-v0, source ids SmallRoomRobot1-v0, SmallRoomRobot2-v0" in out
    assert (tmp_path / "experts" / "SmallRoomRobot2-v0" / "SmallRoomRobot2-v0.zip").is_file()

    run(["zoo.train", "--algo", "nsr_qmix", "--env", "SmallRoom-v0", "--expert-dir", "experts", "-n", "800",
         "--eval-freq", "-1", "-params", "nsr_steps:400", "learning_starts:100", *layout], tmp_path)  # fmt: skip
    assert (tmp_path / "logs" / "nsr_qmix" / "SmallRoom-v0_1" / "SmallRoom-v0.zip").is_file()

    run(["zoo.similarity", "--env", "SmallRoom-v0", "--expert-dir", "experts", "--nsr-steps", "400", "--out", "figures", *layout], tmp_path)
    rows = (tmp_path / "figures" / "similarity_SmallRoom-v0.csv").read_text().splitlines()
    assert rows[0] == "agent,row,col,visits,D"
    # Every floor cell but the robot's own goal, for each robot: 4 x 5 + 4 x 2 + the doorway, less one.
    assert len(rows) - 1 == 2 * (4 * 5 + 4 * 2 + 1 - 1)


def test_a_bad_layout_or_module_is_one_line_and_status_2(tmp_path):
    (tmp_path / "no_doorway.txt").write_text("#####\n#1.a#\n#####\n")
    for arguments in (["--layout", "no_doorway.txt"], ["--layout", "missing.txt"], ["--gym-packages", "no_such_module"]):
        result = subprocess.run([sys.executable, "-m", "zoo.train", "--algo", "qmix", "--env", "X-v0", *arguments],
                                cwd=tmp_path, capture_output=True, text=True)  # fmt: skip
        assert result.returncode == 2 and result.stderr.startswith("error: ") and result.stderr.count("\n") == 1
