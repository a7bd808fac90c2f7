"""The two ways every zoo command learns of tasks of yours: ``--gym-packages`` and ``--layout``.

``--gym-packages mymodule`` imports a module that registers env ids or declares team tasks
(:func:`sb3_nsr.register_team_task`); ``--layout FILE`` declares a grid world from a layout file
(:func:`sb3_nsr.register_layout`), its ids named after the file: ``small_room.txt`` gives ``SmallRoom-v0``
and the source ids ``SmallRoomRobot1-v0`` and ``SmallRoomRobot2-v0``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from pathlib import Path

from zoo.hyperparams import UsageError


def add_task_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gym-packages", nargs="+", default=[], help="modules to import first (that register envs, tasks or algos)")
    parser.add_argument("--layout", nargs="+", default=[], type=Path, help="grid-world layout files to declare as team tasks")


def layout_name(path: Path) -> str:
    """The ids' prefix of a layout file: its name in CamelCase (``small_room.txt`` -> ``SmallRoom``)."""
    return "".join(part[:1].upper() + part[1:] for part in path.stem.replace("-", "_").split("_") if part)


def import_task_modules(gym_packages: list[str], layouts: list[Path]) -> list[str]:
    """
    Import the ``--gym-packages`` modules and declare the ``--layout`` files. A process the command starts
    (a ``SubprocVecEnv`` worker, a training subprocess) is given the same arguments and calls this again.

    :return: for each layout, one line that names its team id and source ids
    :raises UsageError: a module that does not import, a layout file that is missing or that the grid world refuses
    """
    import sb3_nsr

    # The current folder is where a user's module lies; `python -m` puts it on the path, a console script does not.
    if "" not in sys.path and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    for module in gym_packages:
        try:
            importlib.import_module(module)
        except ImportError as error:
            raise UsageError(f"cannot import --gym-packages module {module!r}: {error}") from None
    declared = []
    for path in map(Path, layouts):
        if not path.is_file():
            raise UsageError(f"layout file {str(path)!r} not found")
        try:
            task = sb3_nsr.register_layout(layout_name(path), path.read_text())
        except ValueError as error:
            raise UsageError(f"layout {str(path)!r}: {error}") from None
        declared.append(f"Layout {path}: team id {task.env_id}, source ids {', '.join(task.source_ids)}")
    return declared
