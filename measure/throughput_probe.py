"""Time one learner of whichever sb3-nsr checkout is first on ``sys.path``; prints one line of JSON.

    PYTHONPATH=CHECKOUT python -P measure/throughput_probe.py --algo qmix --env GridWorldMap1-v0 --steps 20000 [--seeds K]

(``-P``: the folder of this file stays off ``sys.path``, so that every module comes from the checkout.)
``measure.throughput`` runs this file against the working tree and against an older commit, in turns, so that both
are timed in the same minutes of the machine. It uses only what every checkout since the zoo's first release
has: ``zoo.train.get_parser`` and ``zoo.exp_manager.ExperimentManager``, so each checkout builds the learner from
its own yaml entry (``-params`` overrides it), as ``python -m zoo.train`` would.
"""

from __future__ import annotations

import argparse
import functools
import json
import time


def timed(totals: dict[str, float], key: str, method):
    """Wrap ``method`` so that the seconds spent inside it add up in ``totals[key]``."""

    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return method(*args, **kwargs)
        finally:
            totals[key] += time.perf_counter() - start

    return wrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", required=True)
    parser.add_argument("--env", required=True)
    parser.add_argument("--steps", type=int, required=True, help="env steps of learning, timed")
    parser.add_argument("-params", "--hyperparams", nargs="*", action="extend", default=[],
                        help="k:v overrides of the yaml entry (may be given more than once)")
    parser.add_argument("--seeds", type=int, default=1,
                        help="runs (seeds 0, 1, ...) trained in one process as a seed batch (sb3_nsr.common.seed_batch)")
    args = parser.parse_args()

    import torch as th

    import sb3_nsr
    from zoo.exp_manager import ExperimentManager
    from zoo.train import get_parser

    th.set_num_threads(1)
    models = []
    for seed in range(args.seeds):
        train_args = ["--algo", args.algo, "--env", args.env, "--seed", str(seed), "--eval-freq", "-1", "-v", "0"]
        if args.hyperparams:
            train_args += ["-params", *args.hyperparams]
        manager = ExperimentManager(get_parser().parse_args(train_args))
        manager.setup()
        models.append(manager._new_model(manager.create_envs(manager.n_envs)))
    totals = {"updates": 0.0}
    if args.seeds == 1:
        model = learner = models[0]
    else:
        from sb3_nsr.common.seed_batch import SeedBatch

        learner, model = SeedBatch(models), models[0]
    learner.train = timed(totals, "updates", learner.train)
    start = time.perf_counter()
    learner.learn(args.steps)
    seconds = time.perf_counter() - start
    print(json.dumps({
        "checkout": sb3_nsr.__file__,
        "steps_per_second": args.steps / seconds,
        "update_ms": 1e3 * totals["updates"] / max(model._n_updates, 1),
        "n_updates": model._n_updates,
        "seconds": seconds,
    }))  # fmt: skip


if __name__ == "__main__":
    main()
