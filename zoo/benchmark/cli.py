"""``python -m zoo.benchmark``: run a suite's unfinished runs, then write its report."""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path

from zoo.benchmark import __doc__ as DESCRIPTION
from zoo.benchmark.launchers import plan, run_suite
from zoo.benchmark.report import report
from zoo.benchmark.suites import ALL_ALGOS, SUITES
from zoo.cli import StoreDict
from zoo.hyperparams import UsageError
from zoo.user_tasks import add_task_arguments, import_task_modules


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", choices=sorted(SUITES), default="paper")
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds (0, 1, ...)")
    parser.add_argument("--budget", choices=("small", "full"), default="full")
    parser.add_argument("--workers", type=int, default=2, help="runs at a time (with --launcher ray, the local instance's CPUs)")
    parser.add_argument("--seed-batch", type=int, default=1, metavar="K",
                        help="train up to K seeds of a label in one process, as one seed batch "
                        "(sb3_nsr.SeedBatch), saved at every tenth of its budget: a killed suite takes a batch up "
                        "where it was saved (local launcher)")
    parser.add_argument("--launcher", choices=("local", "ray"), default="local",
                        help="a local process pool, or one Ray task per run (pip install 'sb3-nsr[distributed]')")
    parser.add_argument("--address", default=None, help="with --launcher ray: the cluster (auto, or host:port); "
                        "default a local Ray instance")
    parser.add_argument("--out", type=Path, default=None, help="results folder (default benchmarks/<suite>_<budget>)")
    parser.add_argument("--only", nargs="+", default=None, help="experiment names")
    parser.add_argument("--algos", nargs="+", choices=ALL_ALGOS, default=None, help="run only these algorithms")
    parser.add_argument("--labels", nargs="+", default=None, help="run only these variants (a suite's labels, e.g. nsr_qmix_auto)")
    parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default={}, help="overrides k:v")
    parser.add_argument("--report-only", action="store_true", help="tables and figures of the finished runs")
    parser.add_argument("--threshold-from", type=Path, default=None, help="the folder whose best final returns set the thresholds")
    add_task_arguments(parser)
    args = parser.parse_args(argv)
    if args.address and args.launcher != "ray":
        parser.error("--address needs --launcher ray")
    if args.launcher == "ray" and importlib.util.find_spec("ray") is None:
        parser.error("--launcher ray needs Ray: pip install 'sb3-nsr[distributed]'")
    task_modules = (tuple(args.gym_packages), tuple(map(str, args.layout)))
    try:
        import_task_modules(*task_modules)  # algorithms a user registers (zoo.registry.register_algo) too
    except UsageError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2

    experiments = SUITES[args.suite]
    if args.only:
        unknown = set(args.only) - {e.name for e in experiments}
        if unknown:
            parser.error(f"unknown experiments {sorted(unknown)}; the suite has {[e.name for e in experiments]}")
        experiments = tuple(e for e in experiments if e.name in args.only)
    if args.labels and (unknown := set(args.labels) - {label for e in experiments for label in e.variants}):
        known = sorted({label for e in experiments for label in e.variants})
        parser.error(f"unknown labels {sorted(unknown)}; the experiments have {known}")
    out = args.out or Path("benchmarks") / f"{args.suite}_{args.budget}"
    out.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        # Named by its start and its process: two invocations started in the same second keep a file each.
        log = out / "invocations" / f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.json"
        jobs = plan(experiments, args.seeds, args.budget, out, args.hyperparams, args.algos, task_modules, args.labels)
        run_suite(jobs, args.workers, log, args.launcher, args.address, args.seed_batch)
    path = report(args.suite, SUITES[args.suite], out, args.threshold_from)
    print(path.read_text())
    return 0
