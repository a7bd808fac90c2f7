"""The one yardstick of every table (``zoo.transfer_metrics``, docs/design.md "One yardstick") on hand-made
curves: the threshold, the three goals judged, censored time ratios as bounds."""

from __future__ import annotations

import numpy as np
import pytest

from zoo.transfer_metrics import (
    Estimate,
    final_iqm,
    judge_final,
    judge_jump_start,
    judge_speed,
    yardstick,
    yardstick_threshold,
)

TIMESTEPS = np.array([10, 20, 30, 40, 50, 60])


def seeds(*curve: float, n: int = 4) -> np.ndarray:
    """``n`` seeds with the same curve: every bootstrap resample has the same IQM, so intervals are points."""
    return np.tile(np.array(curve, dtype=float), (n, 1))


def test_the_threshold_is_ninety_percent_of_the_way_from_random_to_the_best():
    assert yardstick_threshold(-10.0, 10.0) == pytest.approx(8.0)
    assert yardstick_threshold(-100.0, -20.0) == pytest.approx(-28.0)


def test_the_final_iqm_trims_a_quarter_of_the_seeds_at_each_end():
    # Finals (last 3 evaluations' mean) 0, 1, 2, 3, 100 over five seeds: the IQM drops 0 and 100 -> mean of 1, 2, 3.
    finals = np.array([0.0, 1.0, 2.0, 3.0, 100.0])
    assert final_iqm(np.repeat(finals[:, None], 6, axis=1)) == pytest.approx(2.0)


@pytest.mark.parametrize("low, met", [(0.1, True), (0.0, False), (-0.1, False)])
def test_the_jump_start_needs_its_whole_interval_above_zero(low, met):
    assert judge_jump_start(Estimate(1.0, low, 2.0)).met is met


@pytest.mark.parametrize("low, met", [(-0.9, True), (-1.0, False), (-1.1, False), (0.5, True)])
def test_the_final_return_may_lie_five_percent_of_the_range_below(low, met):
    # floor 0, best 20: 5% of the range is 1, so the interval's lower end must lie above -1.
    assert judge_final(Estimate(0.0, low, 1.0), 0.0, 20.0).met is met


@pytest.mark.parametrize(
    "ratio, plain_censored, team_censored, met, bound",
    [
        (3.0, False, False, True, ""),
        (2.9, False, False, False, ""),
        (3.5, True, False, True, "at least"),  # at least 3.5: the goal of 3 is met whatever the plain seeds did later
        (2.0, True, False, None, "at least"),  # at least 2: could be 3 or not
        (2.0, False, True, False, "at most"),  # at most 2: short of 3 for sure
        (4.0, False, True, None, "at most"),  # at most 4: could be 3 or not
        (4.0, True, True, None, "both"),  # never met, not measured
    ],
)
def test_a_censored_time_ratio_is_a_bound_and_both_sides_censored_is_not_measured(ratio, plain_censored, team_censored, met, bound):
    verdict = judge_speed(Estimate(ratio, ratio, ratio), plain_censored, team_censored, goal=3.0)
    assert (verdict.met, verdict.bound) == (met, bound)
    if bound == "both":
        assert str(verdict) == "not measured (both sides censored)"


def test_the_yardstick_on_hand_made_curves():
    # A random team returns 0, the best final IQM is 10: the threshold is 9.
    plain = seeds(0, 0, 0, 10, 10, 10)  # reaches 9 at step 40
    routed = seeds(5, 5, 5, 5, 5, 5)  # the experts' level under the router
    team_alone = seeds(0, 10, 10, 10, 10, 10)  # reaches 9 at step 20
    verdicts = yardstick(TIMESTEPS, plain, routed, team_alone, plain, floor=0.0, best=10.0, jump_index=1, speed_goal=2.0,
                         reps=200)  # fmt: skip
    # At step 20 (index 1): routed 5 against plain 0.
    assert verdicts["jump start"].estimate.point == pytest.approx(5.0) and verdicts["jump start"].met
    # The last three evaluations: 10 against 10 (plain is the best baseline here).
    assert verdicts["final"].estimate.point == pytest.approx(0.0) and verdicts["final"].met
    # Steps to 9: plain 40 over the team alone's 20, not the routed curve's (which never reaches 9).
    speed = verdicts["speed"]
    assert speed.estimate.point == pytest.approx(2.0) and speed.met and speed.bound == ""
    strict = yardstick(TIMESTEPS, plain, routed, team_alone, plain, 0.0, 10.0, 1, speed_goal=3.0, reps=200)["speed"]
    assert strict.met is False


def test_the_yardstick_reads_the_final_return_against_the_better_baseline_and_censors_the_team_alone():
    plain = seeds(0, 0, 0, 10, 10, 10)
    dvft = seeds(0, 0, 10, 12, 12, 12)  # the better baseline: finals 12 against plain's 10 (and the best on the task)
    routed = seeds(8, 8, 8, 8, 8, 8)
    team_alone = seeds(0, 5, 8, 8, 8, 8)  # never reaches 0.9 * 12 = 10.8
    verdicts = yardstick(TIMESTEPS, plain, routed, team_alone, dvft, floor=0.0, best=12.0, jump_index=1, speed_goal=2.0,
                         reps=200)  # fmt: skip
    # 8 - 12 = -4, below -5% of 12 (-0.6).
    assert verdicts["final"].estimate.point == pytest.approx(-4.0) and verdicts["final"].met is False
    # Plain reaches 10.8 at none of its steps either: both sides censored, not measured.
    assert verdicts["speed"].bound == "both" and verdicts["speed"].met is None
    # With seeds that spread, the jump start's interval straddles 0: plain at step 20 is 0 or 16, routed 8.
    plain_spread = plain.copy()
    plain_spread[:2, 1] = 16.0
    jump = yardstick(TIMESTEPS, plain_spread, routed, team_alone, dvft, 0.0, 12.0, 1, 2.0, reps=500)["jump start"]
    assert jump.estimate.low < 0 < jump.estimate.high and jump.met is False
