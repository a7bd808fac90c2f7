"""The deadlock corridor (issue 30, item 4): does an NSR learner hand the states where its experts block each
other to the team, and does the team alone then solve the task?

``gridworld_v0.MAPS["corridor"]`` with exact experts (``gridworld_v0.OptimalExpert``): alone they collide at the
doorway at every step. Each run trains one learner for ``--steps`` steps and records the team alone's greedy
return (router off; 20 is solved), and, for the NSR learners, the fraction of the 8 states before either robot
has crossed that the router hands to the experts, at every ``--check-every`` steps after the NSR phase.

    python benchmarks/deadlock_probe.py --seeds 0 1 2 3 4 --steps 20000 --out benchmarks/deadlock

One row per run is appended to ``<out>/results.csv`` as it ends; a rerun skips the rows already there.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from probe_rows import run_missing_rows
from zoo.benchmark import CRITIC_HANDOVER, CRITIC_HANDOVER_LEAD, SCALE_FREE_Q_FILTER
from zoo.runs import EVAL_SEED_OFFSET

CORRIDOR_ID = "DeadlockCorridor-v0"
#: The NSR-QMIX variants, as overrides of the classes' defaults (``nsr_qmix_default``); plain QMIX is ``qmix``.
#: ``_route_nothing`` (tau 0: after the NSR phase the experts never act) tells what the NSR learner's own machinery
#: costs from what its routing does; ``_plain_losses`` also drops the margin and the executed bootstrap (QMIX's own
#: loss after the NSR phase); ``_window_4`` is N = 4, a window that reaches the collision from the start (the
#: robots meet at the doorway on their second step); ``_long_exploration`` explores to 12,000 steps
#: (``exploration_fraction`` 0.6); the scale-free candidate is ``zoo.benchmark.SCALE_FREE_Q_FILTER``.
#: ``_critic_handover`` rows were measured with a prototype of the handover by the team's own values (issue 30,
#: item 3), in this file at commit da62102: the router routed only where the team's target critic valued no action
#: above the expert's greedy one, with the Q-filtered margin (or none) and half the episodes the team's; with
#: ``_distilled`` the team's agent networks started the learning phase fitted to the experts' q-values of the NSR
#: phase's states, and an action the expert valued as high as its own counted as agreeing. ``_handover_critic``
#: is that handover as the library has it (``nsr_handover="critic"``, ``nsr_distil_steps``), at tau 1, and with tau
#: from a routed fraction of the NSR phase's states, all of them (``_all``) or held and then decaying
#: (``_fraction_held``), and with only the experts' greedy actions' lead distilled (``_lead``,
#: ``zoo.benchmark.CRITIC_HANDOVER_LEAD``).
#: The rows of ``results_exploration_from_step_0.csv`` were measured before the team's exploration schedule began
#: at the NSR phase's end (the NSR learners' exploration then ran from step 0).
#: The classes' handover defaults when the rows above were measured (before the one default of 2026-12-22): every
#: variant starts from them, so that a row keeps its meaning; ``nsr_qmix_one_default`` is the one default as first
#: measured, with DQfD's margin of 0.8, ``_no_margin`` the same without the margin (Pac-Man's entry),
#: ``_auto_margin`` with the margin of each expert's own lead: the classes' defaults now.
DEFAULTS_AS_MEASURED = {"nsr_tau": 1.0, "nsr_routed_fraction": None, "nsr_outlier_fence": None, "nsr_team_fraction": 0.0,
                        "expert_margin": 0.8}  # fmt: skip
ROUTE_NOTHING = {"nsr_tau": 0.0}
NSR_VARIANTS: dict[str, dict] = {
    "nsr_qmix_default": {},
    "nsr_qmix_default_no_margin": {"imitation_coef": 0.0},
    "nsr_qmix_default_q_filter": {"imitation_q_filter": True},
    "nsr_qmix_default_team_fraction": {"nsr_team_fraction": 0.5},
    "nsr_qmix_window_4": {"n_step": 4},
    "nsr_qmix_route_nothing": ROUTE_NOTHING,
    "nsr_qmix_route_nothing_long_exploration": {**ROUTE_NOTHING, "exploration_fraction": 0.6},
    "nsr_qmix_route_nothing_plain_losses": {**ROUTE_NOTHING, "nsr_bootstrap": "greedy", "imitation_coef": 0.0},
    "nsr_qmix_handover_critic": CRITIC_HANDOVER,
    "nsr_qmix_handover_critic_all": {**CRITIC_HANDOVER, "nsr_tau": "auto", "nsr_routed_fraction": 1.0},
    "nsr_qmix_handover_critic_fraction_held": {**CRITIC_HANDOVER, "nsr_tau": "auto", "nsr_routed_fraction": "lin_1.2"},
    "nsr_qmix_handover_critic_lead": CRITIC_HANDOVER_LEAD,
    "nsr_qmix_scale_free_q_filter": {"scale_free": True},
    "nsr_qmix_scale_free_q_filter_long_exploration": {"scale_free": True, "exploration_fraction": 0.6},
    "nsr_qmix_one_default": {"one_default": True, "expert_margin": 0.8},
    "nsr_qmix_one_default_no_margin": {"one_default": True, "imitation_coef": 0.0},
    "nsr_qmix_one_default_auto_margin": {"one_default": True, "expert_margin": "auto"},
}
VARIANTS = ("qmix", *NSR_VARIANTS)
COLUMNS = ("variant", "seed", "steps", "team_alone_return", "nsr_phase_steps", "routed_fraction",
           "routed_before_crossing_first", "routed_before_crossing_last")  # fmt: skip
LEFT, RIGHT = [(1, 1), (2, 1), (3, 1)], [(1, 3), (2, 3), (3, 3)]


def corridor_env(seed: int, n_envs: int, routed: bool):
    import sb3_nsr
    from sb3_nsr.envs import gridworld_v0
    from stable_baselines3.common.env_util import make_vec_env
    from wrappers import NSRRouter

    if CORRIDOR_ID not in sb3_nsr.team_tasks():
        sb3_nsr.register_layout(CORRIDOR_ID.removesuffix("-v0"), gridworld_v0.MAPS["corridor"])
    if not routed:
        return make_vec_env(CORRIDOR_ID, n_envs=n_envs, seed=seed)
    experts = [gridworld_v0.OptimalExpert("corridor", robot, 0.95) for robot in gridworld_v0.ROBOTS]
    return make_vec_env(CORRIDOR_ID, n_envs=n_envs, seed=seed, wrapper_class=NSRRouter, wrapper_kwargs=dict(experts=experts))


def routed_before_crossing(model) -> float:
    """Of the states with robot 1 still in the left room and robot 2 in the right one (8: not both on the
    other's goal), the fraction the router hands to the experts at the model's tau now."""
    env = corridor_env(0, 1, routed=True)
    model.configure_router(env)
    router = env.envs[0]  # make_vec_env puts the router outermost
    routed = []
    for left in LEFT:
        for right in RIGHT:
            if (left, right) == ((3, 1), (3, 3)):
                continue
            obs, info = router.reset(options={"positions": {"robot_1": left, "robot_2": right}})
            views = info["local_obs"]
            decision = router.routing(views, np.zeros(2, dtype=bool), router.expert_q_values(views), obs["obs"])
            routed.append(bool(decision[1].any()))
    return float(np.mean(routed))


def run(variant: str, seed: int, steps: int, check_every: int) -> dict:
    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_nsr import NSRQMIX, QMIX
    from wrappers.info_keys import TEAM
    from zoo import hyperparams as hp

    th.set_num_threads(1)
    row = {"variant": variant, "seed": seed, "steps": steps}
    if variant == "qmix":
        model = QMIX("MlpPolicy", corridor_env(seed, 4, routed=False), seed=seed)
        model.learn(steps)
        row["team_alone_return"] = evaluate_policy(model, corridor_env(EVAL_SEED_OFFSET + seed, 1, routed=False), n_eval_episodes=1)[0]
        return row
    params = dict(NSR_VARIANTS[variant])
    if params.pop("scale_free", False):
        params = {**SCALE_FREE_Q_FILTER, **params}
    if not params.pop("one_default", False):
        params = {**DEFAULTS_AS_MEASURED, **params}
    params = hp.preprocess(params, NSRQMIX, "nsr_qmix", "probe")  # lin_<x> schedules, as in a yaml entry
    params.pop("env_wrapper")  # the router is built here, with the exact experts
    model = NSRQMIX("MlpPolicy", corridor_env(seed, 4, routed=True), seed=seed, **params)

    class Checks(BaseCallback):
        fractions: list[float] = []

        def _on_step(self) -> bool:
            if self.model.nsr_fitted and self.num_timesteps % check_every < self.model.n_envs:
                self.fractions.append(routed_before_crossing(self.model))
            return True

    checks = Checks()
    model.learn(steps, callback=checks)
    team_env = corridor_env(EVAL_SEED_OFFSET + seed, 1, routed=True)
    team_env.env_method("set_mode", TEAM)
    row.update(team_alone_return=evaluate_policy(model, team_env, n_eval_episodes=1)[0], nsr_phase_steps=model.nsr_phase_steps,
               routed_fraction=round(model.routed_fraction, 4), routed_before_crossing_first=checks.fractions[0],
               routed_before_crossing_last=checks.fractions[-1])  # fmt: skip
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--check-every", type=int, default=2_000)
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/deadlock"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    runs = [(v, s, args.steps, args.check_every) for v in args.variants for s in args.seeds]
    run_missing_rows(args.out / "results.csv", COLUMNS, ("variant", "seed", "steps"), runs, run, args.workers)

if __name__ == "__main__":
    main()
