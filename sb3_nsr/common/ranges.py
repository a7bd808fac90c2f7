"""The ranges of the constructor arguments that SB3 takes without checking (``batch_size=0`` would train on empty
batches, ``nsr_tau=-1`` would never route): each learner refuses a value outside them with a ``ValueError``."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

#: argument -> (accepted, what the error says it must be)
RANGES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "learning_rate": (lambda v: v > 0, "positive"),
    "buffer_size": (lambda v: v >= 1, "at least 1"),
    "learning_starts": (lambda v: v >= 0, "at least 0"),
    "batch_size": (lambda v: v >= 1, "at least 1"),
    "tau": (lambda v: 0 < v <= 1, "in (0, 1]"),
    "gamma": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "train_freq": (lambda v: v >= 1, "at least 1"),
    "gradient_steps": (lambda v: v >= 1 or v == -1, "at least 1, or -1 (as many as env steps)"),
    "target_update_interval": (lambda v: v >= 1, "at least 1"),
    "exploration_fraction": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "exploration_initial_eps": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "exploration_final_eps": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "max_grad_norm": (lambda v: v > 0, "positive"),
    "nsr_tau": (lambda v: v >= 0, "at least 0"),
    "n_step": (lambda v: v >= 1, "at least 1"),
    "delta": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "imitation_coef": (lambda v: v >= 0, "at least 0"),
    "expert_margin": (lambda v: v > 0, "positive"),
    "nsr_routed_fraction": (lambda v: v >= 0, "at least 0 (above 1 counts as 1)"),
    "nsr_outlier_fence": (lambda v: v > 0, "above 0 (robust standard deviations of D)"),
    "nsr_team_fraction": (lambda v: 0 <= v < 1, "in [0, 1) (some episodes stay routed)"),
    "nsr_steps": (lambda v: v >= 1, "at least 1"),
    "nsr_patience": (lambda v: v >= 1, "at least 1"),
    "nsr_check_freq": (lambda v: v >= 1, "at least 1"),
    "nsr_distil_steps": (lambda v: v >= 0 and v == int(v), "a whole number, at least 0"),
    "pretrain_steps": (lambda v: v >= 0, "at least 0"),
    "pretrain_epsilon": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "alpha": (lambda v: 0 <= v <= 1, "in [0, 1]"),
}


def check_ranges(**values: Any) -> None:
    """
    Raise a ``ValueError`` for the first value outside its :data:`RANGES` entry. A schedule (SB3's callable of
    the remaining progress) is checked at the start and the end of training; strings (``nsr_tau="auto"``) are
    left to their own checks; ``train_freq`` may be SB3's ``(n, unit)`` tuple.
    """
    for name, value in values.items():
        if name == "train_freq" and isinstance(value, tuple):
            value = value[0]
        if isinstance(value, str):
            continue
        accepted, must_be = RANGES[name]
        for point, v in [("at the start", value(1.0)), ("at the end", value(0.0))] if callable(value) else [("", value)]:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) or not accepted(v):
                where = f" (its schedule {point} of training)" if point else ""
                raise ValueError(f"{name} must be {must_be}, got {v!r}{where}")
