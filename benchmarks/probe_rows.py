"""The probes' results file (``benchmarks/*_probe.py``): one CSV row per finished run, appended as each run ends,
so that a probe stopped midway keeps what it ran and a rerun runs only the rows still missing."""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any


def run_missing_rows(path: Path, columns: Sequence[str], key: Sequence[str], runs: Sequence[tuple],
                     run: Callable[..., dict[str, Any]], workers: int) -> None:  # fmt: skip
    """
    ``run(*args)`` for each ``args`` of ``runs`` whose row is not in ``path`` yet, ``workers`` at a time.

    :param key: the columns that name a run, the first ``len(key)`` of its ``args`` (compared as strings)
    """
    done = set()
    if path.is_file():
        with open(path) as f:
            done = {tuple(row[column] for column in key) for row in csv.DictReader(f)}
    todo = [args for args in runs if tuple(map(str, args[: len(key)])) not in done]
    with ProcessPoolExecutor(workers) as pool:
        for future in [pool.submit(run, *args) for args in todo]:
            row = future.result()
            new = not path.is_file()
            with open(path, "a", newline="") as f:
                writer = csv.DictWriter(f, columns)
                if new:
                    writer.writeheader()
                writer.writerow(row)
            print(row, flush=True)
