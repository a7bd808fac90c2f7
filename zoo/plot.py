"""Learning curves from EvalCallback logs, the rl-baselines3-zoo way (its ``all_plots.py``, for teams).

    python -m zoo.plot -f logs --algos vdn qmix --env GridWorldMap1-v0 -o curves.png
    python -m zoo.plot -f logs --algos vdn qmix --envs GridWorldMap1-v0 GridWorldMap2-v0 \\
        -o curves.png --title "Doorway maps" --max-timesteps 200000 --labels VDN QMIX

Each run ``<log-folder>/<algo>/<env>_<n>/evaluations.npz`` (written by SB3's ``EvalCallback``) is one seed.
Per run, the curve is the mean return over the evaluation episodes of each evaluation point; per
(env, algo) the figure shows the mean over seeds with a band of one standard deviation (``np.std``,
``ddof=0``), x = env steps. One axis per env, side by side; one line per algo, labelled with its
number of seeds. A table of the final mean +- std per (env, algo) is printed, then the path written.

Runs evaluated at different timesteps are aligned by :mod:`zoo.curves`' rule: interpolated onto the
timesteps of the range all of them cover.

Bad input (missing log folder, no run for an algo/env, a corrupt ``evaluations.npz``) prints one line
``error: ...`` on stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import NoReturn

import numpy as np

from zoo.cli import exit_status
from zoo.curves import CurveError, align, draw_mean_std, read_evaluations

Y_LABEL = "average team return per episode"


class PlotError(CurveError):
    """Bad input: the CLI prints ``error: <message>`` and exits with status 2."""


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``error: ...``, exit status 2)."""

    def error(self, message: str) -> NoReturn:
        print(f"error: {message}", file=sys.stderr)
        sys.exit(2)


def get_parser() -> Parser:
    """:return: the parser of ``python -m zoo.plot``."""
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add = parser.add_argument
    add("-f", "--log-folder", default="logs", help="log folder (as given to zoo.train)")
    add("--algos", nargs="+", required=True, help="algorithms to plot, one line each")
    add("--env", "--envs", dest="envs", nargs="+", required=True, help="environment ids, one axis each")
    add("-o", "--output", default="curves.png", help="image file to write (PNG)")
    add("--title", default=None, help="title of the figure")
    add("--max-timesteps", type=int, default=None, help="drop evaluations after this many env steps")
    add("--labels", nargs="+", default=None, help="legend names of the algos (one per --algos)")
    return parser


def find_runs(log_folder: str | Path, algo: str, env: str) -> list[Path]:
    """The run folders ``<log_folder>/<algo>/<env>_<n>`` that hold an ``evaluations.npz``, by ``n``.

    :raises PlotError: when the log folder is missing or no such run exists.
    """
    log_folder = Path(log_folder)
    if not log_folder.is_dir():
        raise PlotError(f"log folder {str(log_folder)!r} not found")
    parent = log_folder / algo
    runs = {int(m[1]): p for p in (parent.iterdir() if parent.is_dir() else [])
            if (m := re.fullmatch(re.escape(env) + r"_(\d+)", p.name)) and (p / "evaluations.npz").is_file()}  # fmt: skip
    if not runs:
        raise PlotError(f"no runs of {algo} on {env} (no {env}_<n>/evaluations.npz under {str(parent)!r})")
    return [runs[n] for n in sorted(runs)]


def load_curves(log_folder: str | Path, algo: str, env: str, max_timesteps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """All seeds of ``algo`` on ``env``, aligned.

    :return: ``(timesteps, returns_per_seed)`` with shapes ``(n_points,)`` and ``(n_seeds, n_points)``.
    :raises PlotError: on a missing folder, no runs, a corrupt file, or runs sharing no timesteps.
    """
    runs = find_runs(log_folder, algo, env)
    try:
        timesteps, returns = align([read_evaluations(run / "evaluations.npz", max_timesteps) for run in runs])
    except CurveError as error:
        raise PlotError(str(error)) from None
    if len(timesteps) == 0:
        limit = "" if max_timesteps is None else f" up to {max_timesteps} steps"
        raise PlotError(f"the {len(runs)} runs of {algo} on {env} share no evaluation timesteps{limit}")
    return timesteps, returns


def seeds_label(name: str, n_seeds: int) -> str:
    """``"vdn (3 seeds)"``."""
    return f"{name} ({n_seeds} seed{'' if n_seeds == 1 else 's'})"


def plot(curves: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]], output: str | Path,
         labels: dict[str, str] | None = None, title: str | None = None) -> Path:  # fmt: skip
    """Draw mean +- std per algo, one axis per env, and save the figure.

    :param curves: ``curves[env][algo] = (timesteps, returns_per_seed)``.
    :param labels: legend names by algo (the algo itself by default).
    :return: the path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    labels = labels or {}
    fig, axes = plt.subplots(1, len(curves), figsize=(6.4 * len(curves), 4.6), squeeze=False)
    for ax, (env, by_algo) in zip(axes[0], curves.items()):
        for algo, (timesteps, returns) in by_algo.items():
            draw_mean_std(ax, timesteps, returns, seeds_label(labels.get(algo, algo), len(returns)))
        ax.set(title=env, xlabel="env steps", ylabel=Y_LABEL)
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))
        ax.grid(alpha=0.3)
        ax.legend()
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    output = Path(output)
    try:
        output.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(output, dpi=120)
    except (OSError, ValueError) as exc:
        raise PlotError(f"cannot write {str(output)!r}: {exc}") from None
    finally:
        plt.close(fig)
    return output


def table(curves: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]) -> str:
    """One line per (env, algo): seeds, last common timestep, final mean +- std over seeds."""
    rows = [("env", "algo", "seeds", "timesteps", "final mean +- std")]
    for env, by_algo in curves.items():
        for algo, (timesteps, returns) in by_algo.items():
            final = returns[:, -1]
            rows.append((env, algo, str(len(returns)), str(timesteps[-1]), f"{final.mean():.4f} +- {final.std():.4f}"))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows)


def main(argv: list[str] | None = None) -> int:
    """``python -m zoo.plot``: print the table and the path written; 2 on bad input."""
    args = get_parser().parse_args(argv)
    return exit_status(lambda: show(args), PlotError)


def show(args: argparse.Namespace) -> None:
    """Print the table of final returns and the path of the figure written."""
    if args.labels is not None and len(args.labels) != len(args.algos):
        raise PlotError(f"--labels has {len(args.labels)} names for {len(args.algos)} algos")
    curves = {env: {algo: load_curves(args.log_folder, algo, env, args.max_timesteps) for algo in args.algos}
              for env in dict.fromkeys(args.envs)}  # fmt: skip
    labels = dict(zip(args.algos, args.labels)) if args.labels else None
    print(table(curves))
    print(plot(curves, args.output, labels, args.title))


if __name__ == "__main__":
    sys.exit(main())
