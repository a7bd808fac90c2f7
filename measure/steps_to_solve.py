"""How many env steps each learner needs to solve a team task, transfer phases included.

    python -m measure.steps_to_solve [--env GridWorldMap1-v0] [--algos vdn qmix nsr_vdn nsr_qmix] [--seeds 0 1 2]
                                 [--workers 2] [--seed-batch K] [--out benchmarks/steps_to_solve_<env>] [-params k:v ...]
                                 [--team-alone] [--expert-dir DIR] [--gym-packages mymodule] [--layout map.txt]

Every run uses its algorithm's shipped entry of ``hyperparams/<algo>.yml`` (``-params`` overrides, for all
algorithms that accept them) and stops when one greedy episode reaches the return of a solved episode that the
task declares (:func:`sb3_nsr.register_team_task`'s ``solved_return``; on a grid world both robots at their
goals, no collision: 20); the grid worlds and the greedy policy are deterministic, so one episode decides. The
transfer learners are evaluated as they act: the team under the router, with their experts and NSR networks;
with ``--team-alone`` the NSR learners' team is evaluated on its own instead (router off: what a user deploying
it without the experts gets), and a run stops only once the team alone solves the task.
Runs go in separate processes, ``--workers`` at a time (with ``--seed-batch K``, up to K seeds of an algorithm
in one process, as one seed batch); each finished run is appended to ``<out>.csv`` at
once (a rerun skips the runs already there), and the end writes ``<out>.png`` and prints the table.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

FIELDS = ["env", "algo", "seed", "solved", "steps", "budget", "routed_fraction", "seconds", "nsr_phase_steps", "evaluated",
          "seed_batch"]


def evaluated(algo: str, team_alone: bool) -> str:
    """What a run's evaluations see: the team alone (``--team-alone``, for a learner with a router to switch
    off), or the learner as it acts."""
    from zoo.registry import ALGOS

    return "team alone" if team_alone and hasattr(ALGOS[algo].algo_class, "configure_router") else "as it acts"


def run(env_id: str, algo: str, seed: int, overrides: dict, task_modules: tuple = ((), ()), team_alone: bool = False) -> dict:
    """
    One learning run until solved or out of budget; returns its CSV row.

    :param task_modules: the ``--gym-packages`` and ``--layout`` to import first (a fresh worker process knows no id)
    :param team_alone: evaluate an NSR learner's team without its router (others are their team already)
    """
    return run_seeds(env_id, algo, (seed,), overrides, task_modules, team_alone)[0]


def run_seeds(env_id: str, algo: str, seeds: tuple[int, ...], overrides: dict, task_modules: tuple = ((), ()),
              team_alone: bool = False) -> list[dict]:  # fmt: skip
    """:func:`run` of several seeds in one process, as one seed batch (:class:`sb3_nsr.common.seed_batch.SeedBatch`):
    a run that solves the task stops there, the others go on. Returns their CSV rows, with the batch's wall time."""
    import torch as th
    from stable_baselines3.common.callbacks import StopTrainingOnRewardThreshold

    from sb3_nsr import team_task
    from sb3_nsr.common.seed_batch import SeedBatch
    from zoo.callbacks import RoutedEvalCallback, TeamAloneEvalCallback
    from zoo.runs import shipped_run
    from zoo.user_tasks import import_task_modules

    th.set_num_threads(1)
    import_task_modules(*task_modules)
    solved_threshold = team_task(env_id).solved_threshold
    seen = evaluated(algo, team_alone)
    evaluation_class = TeamAloneEvalCallback if seen == "team alone" else RoutedEvalCallback
    shipped_runs, evaluations = [], []
    for seed in seeds:
        shipped = shipped_run(algo, env_id, seed, overrides)
        shipped_runs.append(shipped)
        evaluations.append(evaluation_class(shipped.make_eval_env(seed), eval_freq=max(1_000 // shipped.n_envs, 1), n_eval_episodes=1,
                                            callback_on_new_best=StopTrainingOnRewardThreshold(reward_threshold=solved_threshold),
                                            verbose=0))  # fmt: skip
    models = [shipped.model for shipped in shipped_runs]
    start = time.perf_counter()
    if len(models) == 1:
        models[0].learn(shipped_runs[0].n_timesteps, callback=evaluations[0])
    else:
        SeedBatch(models).learn(shipped_runs[0].n_timesteps, callback=evaluations)
    seconds = round(time.perf_counter() - start, 1)
    return [{
        "env": env_id, "algo": algo, "seed": seed, "solved": evaluation.best_mean_reward >= solved_threshold,
        "steps": model.num_timesteps, "budget": shipped.n_timesteps,
        "routed_fraction": round(getattr(model, "routed_fraction", float("nan")), 3), "seconds": seconds,
        "nsr_phase_steps": getattr(model, "nsr_phase_steps", ""), "evaluated": seen, "seed_batch": len(models),
    } for seed, model, shipped, evaluation in zip(seeds, models, shipped_runs, evaluations)]  # fmt: skip


def _run_job(job: tuple) -> list[dict]:
    return run_seeds(*job)


def read_rows(path: Path) -> list[dict]:
    """The CSV's rows; one written before the ``evaluated`` column existed was evaluated as its learner acts."""
    if not path.is_file():
        return []
    with open(path) as f:
        return [{**row, "evaluated": row.get("evaluated") or "as it acts"} for row in csv.DictReader(f)]


def append_row(path: Path, row: dict) -> None:
    """Add a finished run; the file is rewritten whole, so that one written before a column existed gets it (empty)."""
    rows = [*read_rows(path), row]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, FIELDS, restval="")
        writer.writeheader()
        writer.writerows(rows)


def plot(rows: list[dict], algos: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for x, algo in enumerate(algos):
        steps = [int(r["steps"]) for r in rows if r["algo"] == algo]
        solved = [r["solved"] == "True" for r in rows if r["algo"] == algo]
        if not steps:
            continue
        ax.bar(x, np.mean(steps), color="tab:blue" if algo.startswith("nsr") else "tab:gray", alpha=0.6)
        ax.scatter([x] * len(steps), steps, c=["black" if s else "red" for s in solved], zorder=3, s=14)
    ax.set_xticks(range(len(algos)), algos)
    ax.set_ylabel("env steps to solve (red: not solved)")
    ax.set_title(f"{rows[0]['env']}: steps to the optimal greedy return" if rows else "")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from sb3_nsr import team_task
    from sb3_nsr.envs.opponents import use_expert_dir
    from zoo.hyperparams import UsageError
    from zoo.runs import in_fresh_processes
    from zoo.cli import StoreDict
    from zoo.user_tasks import add_task_arguments, import_task_modules

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="GridWorldMap1-v0")
    parser.add_argument("--algos", nargs="+", default=["vdn", "qmix", "nsr_vdn", "nsr_qmix"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed-batch", type=int, default=1, metavar="K",
                        help="train up to K seeds of an algorithm in one process, as one seed batch (sb3_nsr.common.seed_batch)")
    parser.add_argument("--out", type=Path, default=None, help="path without suffix (default benchmarks/steps_to_solve_<env>)")
    parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default={}, help="overrides k:v")
    parser.add_argument("--team-alone", action="store_true", help="stop when the NSR learners' team alone (router off) solves")
    parser.add_argument("--expert-dir", default=None, help="folder of the experts (default: the shipped sb3_nsr/pretrained)")
    add_task_arguments(parser)
    args = parser.parse_args(argv)
    task_modules = (tuple(args.gym_packages), tuple(map(str, args.layout)))
    try:
        import_task_modules(*task_modules)
        if team_task(args.env).solved_return is None:
            raise UsageError(f"{args.env} declares no solved_return (sb3_nsr.register_team_task): nothing to stop at")
    except (UsageError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.expert_dir:
        use_expert_dir(args.expert_dir)  # the worker processes inherit the environment

    out = args.out or Path("benchmarks") / f"steps_to_solve_{args.env}"
    csv_path, png_path = Path(f"{out}.csv"), Path(f"{out}.png")
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    done = {(r["env"], r["algo"], int(r["seed"]), r["evaluated"]) for r in read_rows(csv_path)}
    todo = {a: [s for s in args.seeds if (args.env, a, s, evaluated(a, args.team_alone)) not in done] for a in args.algos}
    jobs = [(args.env, a, tuple(seeds[i : i + args.seed_batch]), args.hyperparams, task_modules, args.team_alone)
            for a, seeds in todo.items() for i in range(0, len(seeds), args.seed_batch)]  # fmt: skip
    print(f"{sum(map(len, todo.values()))} runs to go ({len(done)} already in {csv_path})", flush=True)
    for rows_of_batch in in_fresh_processes(_run_job, jobs, args.workers):
        for row in rows_of_batch:
            append_row(csv_path, row)
            print(f"  {row['algo']} seed {row['seed']}: {'solved' if row['solved'] else 'not solved'} at "
                  f"{row['steps']:,} steps ({row['seconds']:.0f} s)", flush=True)  # fmt: skip

    rows = [r for r in read_rows(csv_path) if r["env"] == args.env and r["evaluated"] == evaluated(r["algo"], args.team_alone)]
    plot(rows, args.algos, png_path)
    solver = "the team alone" if args.team_alone else "as it acts"
    print(f"\n| algo | steps to solve ({solver}), per seed | mean | solved |\n|---|---|---:|---:|")
    for algo in args.algos:
        mine = sorted((r for r in rows if r["algo"] == algo), key=lambda r: int(r["seed"]))
        steps = [int(r["steps"]) for r in mine]
        if steps:
            solved = sum(r["solved"] == "True" for r in mine)
            print(f"| {algo} | {', '.join(f'{s:,}' for s in steps)} | {np.mean(steps):,.0f} | {solved}/{len(mine)} |")
    for algo in args.algos:
        phases = [r.get("nsr_phase_steps") or "?" for r in sorted(rows, key=lambda r: int(r["seed"])) if r["algo"] == algo]
        if algo.startswith("nsr_") and phases:
            print(f"{algo}: NSR phase steps per seed {', '.join(phases)}")
    print(f"\nWrote {csv_path} and {png_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
