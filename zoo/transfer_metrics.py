"""
Transfer metrics of a transfer learner against its plain learner, over seeds (Taylor and Stone, "Transfer
Learning for Reinforcement Learning Domains: A Survey", JMLR 2009, Section 2.1): the jump start, the final
return, the time to a threshold and its ratio, and the area under the curve and its ratio.

Each is the interquartile mean (IQM) over seeds, with a 95% stratified-bootstrap confidence interval, computed by
rliable (Agarwal et al., "Deep RL at the Edge of the Statistical Precipice", NeurIPS 2021): a metric of one
learner resamples its seeds; a difference or a ratio of two learners resamples each learner's seeds on its own.

Per seed, from a learning curve (the evaluation returns at the evaluation steps):

* return at the jump point: the first evaluation at or after the jump point (15% of the budget in the suite);
* final return: the mean of the last ``final_points`` evaluations;
* steps to the threshold: the first evaluation step whose return reaches it; a seed that never does counts as
  the last evaluation step, so a learner with such seeds is faster than it looks (marked in the report);
* area: the mean of the normalised return over training (trapezoids between the evaluations, divided by the
  span of the evaluations), where a random team's mean return is 0 and the best final return 1; an area ratio
  above 1 means the transfer learner spent training at higher returns. The ratio is undefined where the plain
  learner's area is 0 or less; if some resamples have it so, its interval is printed ``[n/a]``.

A percentile interval of an IQM over a handful of seeds need not contain the IQM of the seeds themselves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Bootstrap resamples: enough for the second decimal of a 95% interval over a handful of seeds.
REPS = 2_000


@dataclass(frozen=True)
class Estimate:
    """An IQM (or a difference or ratio of two) with its 95% confidence interval."""

    point: float
    low: float
    high: float
    #: a seed that never reached the threshold counted as the budget: the estimate is a bound
    censored: bool = False

    def __str__(self) -> str:
        digits = 0 if abs(self.point) >= 1_000 else 2
        if np.isnan(self.low) or np.isnan(self.high):  # some resamples had it undefined (an area ratio over 0)
            return f"{self.point:,.{digits}f} [n/a]"
        return f"{self.point:,.{digits}f} [{self.low:,.{digits}f}, {self.high:,.{digits}f}]"


#: Per seed, from a learner's curve (the module docstring says how).
PER_SEED = ("return at the jump point", "final return", "steps to threshold", "area")
#: Of the pair: transfer minus plain for the first two, plain over transfer for the steps, transfer over plain for the area.
PAIRED = ("jump start", "final return difference", "time ratio", "area ratio")


def first_reached(timesteps: np.ndarray, returns: np.ndarray, threshold: float) -> np.ndarray:
    """Per seed (a row of ``returns``), the first evaluation step at or above ``threshold``; NaN where it never got there."""
    reached = returns >= threshold
    return np.where(reached.any(axis=1), timesteps[np.argmax(reached, axis=1)], np.nan)


def steps_to_reach(timesteps: np.ndarray, returns: np.ndarray, threshold: float) -> tuple[np.ndarray, bool]:
    """Per seed, the first evaluation step at or above ``threshold`` (never: the last step); and whether a seed never got there."""
    first = first_reached(timesteps, returns, threshold)
    never = np.isnan(first)
    return np.where(never, timesteps[-1], first), bool(never.any())


def normalised_area(timesteps: np.ndarray, returns: np.ndarray, floor: float, best: float) -> np.ndarray:
    """Per seed, the mean normalised return over the evaluations' span (0: a random team, 1: the best final return)."""
    scores = (returns - floor) / (best - floor)
    return np.trapezoid(scores, timesteps, axis=1) / (timesteps[-1] - timesteps[0])


def per_seed_metrics(timesteps: np.ndarray, returns: np.ndarray, final_returns: np.ndarray, floor: float, best: float,
                     threshold: float, jump_index: int, final_points: int) -> tuple[np.ndarray, bool]:  # fmt: skip
    """The :data:`PER_SEED` metrics, (seeds, 4), and whether a seed never reached the threshold."""
    steps, censored = steps_to_reach(timesteps, returns, threshold)
    final = final_returns[:, -final_points:].mean(axis=1)
    area = normalised_area(timesteps, returns, floor, best)
    return np.stack([returns[:, jump_index], final, steps, area], axis=1), censored


def column_iqm(scores: np.ndarray) -> np.ndarray:
    """The IQM of each column (a metric) over the rows (the seeds): rliable's ``aggregate_iqm`` (a 25% trimmed
    mean), one column at a time but in one call."""
    from scipy.stats import trim_mean

    return trim_mean(scores, proportiontocut=0.25, axis=0)


def paired(transfer: np.ndarray, plain: np.ndarray) -> np.ndarray:
    """Both learners' IQMs (:data:`PER_SEED` each), then the :data:`PAIRED` metrics of the two."""
    t, p = column_iqm(transfer), column_iqm(plain)
    area_ratio = t[3] / p[3] if p[3] > 0 else np.nan  # undefined where the plain learner is no better than random
    return np.concatenate([t, p, [t[0] - p[0], t[1] - p[1], p[2] / t[2], area_ratio]])


def transfer_metrics(
    timesteps: np.ndarray,
    plain: np.ndarray,
    transfer: np.ndarray,
    floor: float,
    best: float,
    threshold: float,
    jump_index: int,
    transfer_final: np.ndarray | None = None,
    final_points: int = 3,
    reps: int = REPS,
    seed: int = 0,
) -> dict[str, Estimate]:
    """
    :param timesteps: the evaluation steps, shared by both learners' curves
    :param plain: the plain learner's returns, (seeds, evaluations)
    :param transfer: the transfer learner's, as it acts (under its router for the NSR learners)
    :param floor: a random team's mean return (0 of the normalised scale)
    :param best: the best final return (1 of the normalised scale)
    :param threshold: the return whose first reaching is timed
    :param jump_index: the evaluation at which the jump start is read
    :param transfer_final: the curve whose end gives the transfer learner's final return (for the NSR learners
        the team alone, router off); by default ``transfer``
    :param reps: bootstrap resamples; ``seed`` seeds them, so that a report is the same when rerun
    :return: the transfer learner's :data:`PER_SEED` metrics under their names, the plain learner's as
        ``plain <name>``, and the :data:`PAIRED` ones; each an IQM over seeds with its 95% interval. Each
        learner's seeds are resampled on their own (a stratified bootstrap per metric).
    """
    import warnings

    from rliable import library

    transfer_final = transfer if transfer_final is None else transfer_final
    mine, mine_censored = per_seed_metrics(timesteps, transfer, transfer_final, floor, best, threshold, jump_index, final_points)
    theirs, theirs_censored = per_seed_metrics(timesteps, plain, plain, floor, best, threshold, jump_index, final_points)
    # rliable's bootstrap of two samples draws from numpy's global generator (np.random.choice), whatever its
    # random_state says: it is seeded here and given back as it was.
    global_state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # arch's note on rliable's RandomState
            points, intervals = library.get_interval_estimates({"pair": [mine, theirs]}, paired, reps=reps,
                                                               random_state=np.random.RandomState(seed))  # fmt: skip
    finally:
        np.random.set_state(global_state)
    names = [*PER_SEED, *(f"plain {name}" for name in PER_SEED), *PAIRED]
    censored = {"steps to threshold": mine_censored, "plain steps to threshold": theirs_censored,
                "time ratio": mine_censored or theirs_censored}  # fmt: skip
    low, high = intervals["pair"]
    return {name: Estimate(float(points["pair"][i]), float(low[i]), float(high[i]), censored.get(name, False))
            for i, name in enumerate(names)}  # fmt: skip


# ------------------------------------------------------------------------------------------- the yardstick
# One yardstick for every table and goal (docs/design.md, "One yardstick"): the user deploys the team alone, so
# an NSR learner's final return and speed are read on its team-alone curve (router off), and only the jump start,
# what the experts bring, on the routed one.

#: The threshold lies this far from a random team's return to the best final IQM of any learner on the task.
THRESHOLD_FRACTION = 0.9
#: The final return is met when the lower end of its interval lies above minus this share of (best - random).
FINAL_TOLERANCE = 0.05


def yardstick_threshold(floor: float, best: float) -> float:
    """90% of the way from a random team's mean return (``floor``) to the best final IQM on the task (``best``)."""
    return floor + THRESHOLD_FRACTION * (best - floor)


def final_iqm(returns: np.ndarray, final_points: int = 3) -> float:
    """The IQM over seeds of each seed's mean of its last ``final_points`` evaluations."""
    return float(column_iqm(returns[:, -final_points:].mean(axis=1)[:, None])[0])


@dataclass(frozen=True)
class Verdict:
    """
    A goal of the yardstick judged: its estimate, and whether it is met (``None``: not measured, the estimate
    cannot say). ``bound`` says what a censored time ratio is: ``"at least"`` where some seed of the plain
    learner never reached the threshold (its true steps are more), ``"at most"`` where some seed of the team
    never did; a ratio with censored seeds on both sides is not measured.
    """

    estimate: Estimate
    met: bool | None
    bound: str = ""

    def __str__(self) -> str:
        said = {True: "met", False: "not met", None: "not measured"}[self.met]
        if self.bound == "both":
            return f"{said} (both sides censored)"
        return f"{said}: {self.bound + ' ' if self.bound else ''}{self.estimate}"


def judge_jump_start(difference: Estimate) -> Verdict:
    """Met when the whole 95% interval of the IQM difference (routed minus plain, at one step) lies above 0."""
    return Verdict(difference, difference.low > 0)


def judge_final(difference: Estimate, floor: float, best: float) -> Verdict:
    """Met when the interval's lower end (team alone minus the best of plain and DVFT) lies above
    ``-FINAL_TOLERANCE * (best - floor)``."""
    return Verdict(difference, difference.low > -FINAL_TOLERANCE * (best - floor))


def judge_speed(ratio: Estimate, plain_censored: bool, team_censored: bool, goal: float) -> Verdict:
    """
    The time ratio (plain's steps to the threshold over the team alone's, IQMs) against ``goal``. Exact: met when
    it is at least the goal. A lower bound (the plain learner censored) is met when it already reaches the
    goal, and not measured otherwise; an upper bound (the team censored) is not met when it falls short of
    the goal, and not measured otherwise; both sides censored is never met, not measured.
    """
    if plain_censored and team_censored:
        return Verdict(ratio, None, "both")
    if plain_censored:
        return Verdict(ratio, True if ratio.point >= goal else None, "at least")
    if team_censored:
        return Verdict(ratio, False if ratio.point < goal else None, "at most")
    return Verdict(ratio, ratio.point >= goal)


def yardstick(
    timesteps: np.ndarray,
    plain: np.ndarray,
    routed: np.ndarray,
    team_alone: np.ndarray,
    best_baseline: np.ndarray,
    floor: float,
    best: float,
    jump_index: int,
    speed_goal: float,
    final_points: int = 3,
    reps: int = REPS,
    seed: int = 0,
) -> dict[str, Verdict]:
    """
    The three goals of an NSR learner on one task, by the one yardstick.

    :param timesteps: the evaluation steps, shared by every curve
    :param plain: the plain learner's returns, (seeds, evaluations)
    :param routed: the NSR learner's under its router
    :param team_alone: its team's, router off
    :param best_baseline: of plain and DVFT, the one with the higher final IQM
    :param floor: a random team's mean return
    :param best: the best final IQM of any learner on the task (the threshold's 100%)
    :param jump_index: the first evaluation after the NSR phase (of every seed)
    :param speed_goal: the time ratio the speed goal asks for
    :return: ``"jump start"``, ``"final"`` and ``"speed"``
    """
    threshold = yardstick_threshold(floor, best)
    common = dict(floor=floor, best=best, threshold=threshold, jump_index=jump_index, final_points=final_points,
                  reps=reps, seed=seed)  # fmt: skip
    against_plain = transfer_metrics(timesteps, plain, routed, transfer_final=team_alone, **common)
    alone = transfer_metrics(timesteps, plain, team_alone, **common)
    against_best = alone if best_baseline is plain else transfer_metrics(timesteps, best_baseline, team_alone, **common)
    return {
        "jump start": judge_jump_start(against_plain["jump start"]),
        "final": judge_final(against_best["final return difference"], floor, best),
        "speed": judge_speed(alone["time ratio"], alone["plain steps to threshold"].censored,
                             alone["steps to threshold"].censored, speed_goal),  # fmt: skip
    }
