"""``python -m zoo.plot`` on fake ``EvalCallback`` logs: the figure, the table, alignment, bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zoo.curves import align
from zoo.plot import load_curves

ENV = "GridWorldMap1-v0"
ROOT = Path(__file__).resolve().parents[1]


def write_run(folder: Path, timesteps: list[int], results: np.ndarray) -> Path:
    """``folder/evaluations.npz`` with the keys SB3's EvalCallback writes."""
    folder.mkdir(parents=True, exist_ok=True)
    results = np.asarray(results, dtype=np.float64)
    np.savez(folder / "evaluations.npz", timesteps=np.asarray(timesteps), results=results,
             ep_lengths=np.full(results.shape, 10))  # fmt: skip
    return folder / "evaluations.npz"


def fake_logs(root: Path, env: str = ENV) -> dict[str, np.ndarray]:
    """2 algos x 3 seeds, 5 evaluations of 4 episodes each; :return: the results by algo, (seed, eval, episode)."""
    rng = np.random.default_rng(0)
    timesteps = [1000, 2000, 3000, 4000, 5000]
    out = {}
    for offset, algo in enumerate(["vdn", "qmix"]):
        out[algo] = rng.normal(np.arange(5)[None, :, None] + offset, 1.0, size=(3, 5, 4))
        for seed in range(3):
            write_run(root / algo / f"{env}_{seed + 1}", timesteps, out[algo][seed])
    return out


def run_plot(*args: str | Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "zoo.plot", *map(str, args)], cwd=ROOT, capture_output=True, text=True, timeout=120)


def table_rows(stdout: str) -> dict[tuple[str, str], list[str]]:
    rows = [line.split() for line in stdout.splitlines()[1:] if "+-" in line]
    return {(row[0], row[1]): row[2:] for row in rows}


def test_plot_figure_and_table(tmp_path: Path) -> None:
    import matplotlib.image

    results = fake_logs(tmp_path / "logs")
    out = tmp_path / "figs" / "curves.png"
    proc = run_plot("-f", tmp_path / "logs", "--algos", "vdn", "qmix", "--env", ENV, "-o", out, "--title", "T")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == str(out)
    image = matplotlib.image.imread(out)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100 and image.shape[2] in (3, 4)
    rows = table_rows(proc.stdout)
    assert set(rows) == {(ENV, "vdn"), (ENV, "qmix")}
    for algo, res in results.items():
        final = res[:, -1, :].mean(axis=1)  # per seed: mean over the episodes of the last evaluation
        seeds, timesteps, mean, _, std = rows[(ENV, algo)]
        assert (seeds, timesteps) == ("3", "5000")
        assert float(mean) == pytest.approx(final.mean(), abs=1e-4)
        assert float(std) == pytest.approx(final.std(), abs=1e-4)


def test_two_envs_labels_max_timesteps(tmp_path: Path) -> None:
    results = fake_logs(tmp_path / "logs")
    fake_logs(tmp_path / "logs", "GridWorldMap2-v0")
    out = tmp_path / "two.png"
    proc = run_plot("-f", tmp_path / "logs", "--algos", "vdn", "qmix", "--envs", ENV, "GridWorldMap2-v0",
                    "-o", out, "--labels", "VDN", "QMIX", "--max-timesteps", "3500")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = table_rows(proc.stdout)
    assert len(rows) == 4 and {row[1] for row in rows.values()} == {"3000"}
    assert float(rows[(ENV, "vdn")][2]) == pytest.approx(results["vdn"][:, 2, :].mean(axis=1).mean(), abs=1e-4)
    assert out.is_file()


def test_alignment_truncates_to_shortest_and_interpolates(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    write_run(logs / "vdn" / f"{ENV}_1", [100, 200, 300, 400], [[1.0], [2.0], [3.0], [4.0]])
    write_run(logs / "vdn" / f"{ENV}_2", [100, 200, 300], [[10.0, 20.0], [30.0, 30.0], [50.0, 50.0]])
    write_run(logs / "vdn" / f"{ENV}_3", [150, 350], [[0.0], [2.0]])
    timesteps, returns = load_curves(logs, "vdn", ENV)
    # common range [150, 300] over the union grid {100, 150, 200, 300, 350, 400}
    np.testing.assert_array_equal(timesteps, [150, 200, 300])
    np.testing.assert_allclose(returns, [[1.5, 2.0, 3.0], [22.5, 30.0, 50.0], [0.0, 0.5, 1.5]])
    # same eval timesteps, different lengths: plain truncation
    t, r = align([(np.array([1, 2, 3]), np.array([1.0, 2.0, 3.0])), (np.array([1, 2]), np.array([5.0, 6.0]))])
    np.testing.assert_array_equal(t, [1, 2])
    np.testing.assert_array_equal(r, [[1.0, 2.0], [5.0, 6.0]])
    proc = run_plot("-f", logs, "--algos", "vdn", "--env", ENV, "-o", tmp_path / "a.png")
    assert proc.returncode == 0, proc.stderr
    seeds, last, mean, _, std = table_rows(proc.stdout)[(ENV, "vdn")]
    assert (seeds, last) == ("3", "300")
    assert float(mean) == pytest.approx(np.mean([3.0, 50.0, 1.5]), abs=1e-4)
    assert float(std) == pytest.approx(np.std([3.0, 50.0, 1.5]), abs=1e-4)


def bad_inputs(tmp_path: Path) -> list[tuple[list[str | Path], str]]:
    logs = tmp_path / "logs"
    fake_logs(logs)
    corrupt = logs / "qmix" / f"{ENV}_2" / "evaluations.npz"
    out = tmp_path / "x.png"
    common = ["--env", ENV, "-o", out]
    return [
        (["-f", tmp_path / "nope", "--algos", "vdn", *common], "log folder"),
        (["-f", logs, "--algos", "vdn", "iql", *common], f"no runs of iql on {ENV}"),
        (["-f", logs, "--algos", "vdn", "--env", "Other-v0", "-o", out], "no runs of vdn on Other-v0"),
        (["-f", logs, "--algos", "qmix", *common], f"corrupt {str(corrupt)!r}"),
        (["-f", logs, "--algos", "vdn", "qmix", "--labels", "A", *common], "--labels"),
        (["-f", logs, "--algos", "vdn", "--max-timesteps", "10", *common], "share no evaluation timesteps"),
        (["-f", logs, *common], "--algos"),
    ]


@pytest.mark.parametrize("case", range(7))
def test_bad_input(tmp_path: Path, case: int) -> None:
    args, message = bad_inputs(tmp_path)[case]
    (tmp_path / "logs" / "qmix" / f"{ENV}_2" / "evaluations.npz").write_bytes(b"PK\x03\x04 not a zip")
    proc = run_plot(*args)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], proc.stderr
    assert not (tmp_path / "x.png").exists()


def test_missing_keys_is_corrupt(tmp_path: Path) -> None:
    folder = tmp_path / "logs" / "vdn" / f"{ENV}_1"
    folder.mkdir(parents=True)
    np.savez(folder / "evaluations.npz", timesteps=np.array([1, 2]))
    proc = run_plot("-f", tmp_path / "logs", "--algos", "vdn", "--env", ENV, "-o", tmp_path / "x.png")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "corrupt" in proc.stderr and "results" in proc.stderr
