"""Learning curves from SB3's ``EvalCallback`` files, read, aligned and drawn one way for every command.

A run's curve is the mean return over the evaluation episodes of each evaluation point. Alignment rule: when
runs were evaluated at different timesteps, every run is linearly interpolated onto the union of all runs' eval
timesteps restricted to the range all runs cover (``[max of first timesteps, min of last timesteps]``). Runs
evaluated at the same timesteps are thus used as they are, and runs that only differ in length are truncated to
the shortest one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


class CurveError(Exception):
    """An ``evaluations.npz`` that cannot be read as a curve, or runs that share no timesteps."""


def read_evaluations(path: str | Path, max_timesteps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One run's curve: eval timesteps and the mean return over the episodes of each evaluation.

    :param max_timesteps: drop the evaluations after this many steps.
    :raises CurveError: when the file is unreadable or not shaped like ``EvalCallback``'s.
    """
    try:
        with np.load(path) as data:
            timesteps = np.asarray(data["timesteps"], dtype=np.int64)
            results = np.asarray(data["results"], dtype=np.float64)
    except Exception as exc:  # noqa: BLE001  zipfile, pickle, OSError, KeyError, ...: all mean "corrupt"
        raise CurveError(f"corrupt {str(path)!r}: {type(exc).__name__}: {exc}".rstrip(": ")) from None
    if timesteps.ndim != 1 or len(timesteps) == 0 or len(results) != len(timesteps) or results.size == 0:
        raise CurveError(f"corrupt {str(path)!r}: timesteps {timesteps.shape} and results {results.shape} do not match")
    if np.any(np.diff(timesteps) <= 0):
        raise CurveError(f"corrupt {str(path)!r}: timesteps are not increasing")
    returns = results.reshape(len(timesteps), -1).mean(axis=1)
    if max_timesteps is not None:
        keep = timesteps <= max_timesteps
        timesteps, returns = timesteps[keep], returns[keep]
    return timesteps, returns


def align(curves: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Put runs on common timesteps (the module's alignment rule).

    :param curves: ``(timesteps, returns)`` per run.
    :return: the common timesteps ``(n_points,)`` and the returns ``(n_runs, n_points)``; empty
        arrays when the runs share no range.
    """
    start = max(t[0] if len(t) else np.inf for t, _ in curves)
    end = min(t[-1] if len(t) else -np.inf for t, _ in curves)
    grid = np.unique(np.concatenate([t for t, _ in curves]))
    grid = grid[(grid >= start) & (grid <= end)]
    if len(grid) == 0:
        return grid, np.empty((len(curves), 0))
    return grid, np.array([np.interp(grid, t, r) for t, r in curves]).reshape(len(curves), len(grid))


def draw_mean_std(ax: Any, timesteps: np.ndarray, returns: np.ndarray, label: str, style: str = "-", alpha: float = 0.2) -> Any:
    """The mean over seeds (``returns``: seeds x points) with a band of one standard deviation (``ddof=0``).

    :return: the mean's line, whose colour a caller may reuse.
    """
    mean, std = returns.mean(axis=0), returns.std(axis=0)
    (line,) = ax.plot(timesteps, mean, style, label=label)
    ax.fill_between(timesteps, mean - std, mean + std, color=line.get_color(), alpha=alpha, linewidth=0)
    return line
