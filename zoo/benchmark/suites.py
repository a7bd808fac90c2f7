"""The suites of ``python -m zoo.benchmark``: what each experiment trains, on which task, for how long, and what
each label changes on top of the shipped yaml entry."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

FAMILIES = {"VDN": ("vdn", "dvft_vdn", "nsr_vdn"), "QMIX": ("qmix", "dvft_qmix", "nsr_qmix")}
ALL_ALGOS = (*FAMILIES["VDN"], *FAMILIES["QMIX"])
BASELINE = {algo: family[0] for family in FAMILIES.values() for algo in family}
#: The paper's thresholds (Figure 7(g-h)). Our predator-prey rewards are the paper's (-1 a step, +10 a capture),
#: so they are used as they are.
PAPER_TAUS = (2.0, 3.0, 5.0, 7.0)
#: The paper's NSR-VFT: a fixed tau and NSR phase, no margin on the routed steps, every env routed. Every NSR run
#: of a suite starts from it (:attr:`Experiment.nsr_base`), ``-params`` and then its label's own keys on top, so
#: that a label means what it measured whatever a yaml entry ships; a label that turns the margin on takes DQfD's 0.8,
#: with which every such label was measured before ``"auto"`` became the default.
PAPER_NSR_VFT = {"nsr_routed_fraction": None, "nsr_outlier_fence": None, "imitation_coef": 0.0, "nsr_patience": None,
                 "nsr_team_fraction": 0.0, "expert_margin": 0.8}  # fmt: skip
#: What the NSR entries held, for the keys the one default changed (2026-12-22), when the paper and handover suites'
#: rows were measured: their NSR runs start from it (:attr:`Experiment.as_measured`), so a label keeps its meaning.
ENTRIES_AS_MEASURED: dict[tuple[str, str], dict[str, Any]] = {
    ("nsr_vdn", "GridWorldMap1-v0"): {"nsr_tau": 0.75},
    ("nsr_qmix", "GridWorldMap1-v0"): {"nsr_tau": 1.0},
    **{(algo, "GridWorldMap2-v0"): {"nsr_tau": 1.0} for algo in ("nsr_vdn", "nsr_qmix")},
    **{(algo, env_id): {"nsr_bootstrap": "greedy"} for algo in ("nsr_vdn", "nsr_qmix") for env_id in ("PredatorPrey-v0", "PacMan-v0")},
}  # fmt: skip
N_EVALUATIONS = 20
FINAL_EVALUATIONS = 3
#: The jump start is read at this fraction of the budget: just after the 10,000-step NSR / pre-training phase.
JUMP_START = 0.15
#: File, in an NSR learner's run, of its routed fraction and tau at every evaluation (:class:`zoo.callbacks.RoutingLogCallback`).
ROUTING = "routing.npz"


@dataclass(frozen=True)
class Experiment:
    """
    :param name: folder and ``--only`` name
    :param figure: the paper's figure it reproduces
    :param env_id: team task
    :param n_timesteps: the full budget of every run, transfer phases included
    :param n_eval_episodes: evaluation episodes at each point of the curve (1 on the deterministic grid worlds)
    :param variants: ``label -> (algo, overrides)``; by default every algorithm with its shipped hyperparameters
    :param nsr_base: what the NSR runs' overrides start from: the paper's NSR-VFT, at the yaml entry's tau unless
        it holds ``nsr_tau``
    :param speed_goal: the time ratio (plain over the team alone) the speed goal asks for on this task
    :param as_measured: whether the NSR runs start from the entries as they were when the suite was measured
        (:data:`ENTRIES_AS_MEASURED`, under ``nsr_base``), or from the entries as they ship
    """

    name: str
    figure: str
    env_id: str
    n_timesteps: int
    n_eval_episodes: int
    variants: dict[str, tuple[str, dict[str, Any]]] = field(default_factory=lambda: {a: (a, {}) for a in ALL_ALGOS})
    nsr_base: dict[str, Any] = field(default_factory=lambda: PAPER_NSR_VFT)
    speed_goal: float = 2.0
    as_measured: bool = True

    def nsr_start(self, algo: str) -> dict[str, Any]:
        """What an NSR run of ``algo`` starts from, before ``-params`` and its label's keys."""
        return {**(ENTRIES_AS_MEASURED.get((algo, self.env_id), {}) if self.as_measured else {}), **self.nsr_base}


def tau_label(algo: str, tau: float) -> str:
    return f"{algo}_tau{tau:g}"


def handover_variants(start_tau: float) -> dict[str, tuple[str, dict[str, Any]]]:
    """
    Issue 18's ways for the router to hand control to the team, for NSR-VDN and NSR-QMIX: tau decaying from
    ``start_tau`` (where the shipped router hands nearly every step to the experts) to 0, without and with DQfD's
    imitation on the routed steps (``imitation_coef``); and tau from the NSR phase's own D, by the two-class
    split (``auto``) or by a routed fraction decaying from 90% of the phase's states to none, with imitation of a
    constant weight or one decaying to none with it (``_decay``: by the end TD alone decides every action), the
    latter with the team's exploration decaying over the whole budget as the fraction does (``_explore``: the team
    still explores when it takes the states over), and with an NSR phase that ends once its held-out loss stops
    improving (``_early``), the fraction also from all the states (``fraction_all``) or held at all of them for
    the first sixth of the budget before it decays (``fraction_held``, ``lin_1.2``: the jump start is read at 15%),
    or for the first eleventh (``fraction_held_briefly``, ``lin_1.1``: more of the budget for the team alone);
    and the held fraction with half the training envs run by the team alone and no imitation (``team_envs``: the
    team explores as its plain learner does beside the routed envs, instead of learning to be its experts), with
    imitation on the routed envs too (``team_envs_imitation``), or with neither (``fraction_held_early``: the
    control that tells the team envs' part from the held fraction's).
    Each learner's paper NSR-VFT at tau 1 (``nsr_vdn_tau1``) is there too: the paper suite's runs of it predate the
    evaluation of the team alone.
    """
    variants = {}
    for algo in ("nsr_vdn", "nsr_qmix"):
        variants[tau_label(algo, 1.0)] = (algo, {"nsr_tau": 1.0})
        decaying = {"nsr_tau": f"lin_{start_tau}"}
        variants[f"{algo}_lin{start_tau:g}"] = (algo, decaying)
        variants[f"{algo}_lin{start_tau:g}_imitation"] = (algo, {**decaying, "imitation_coef": 1.0})
        variants[f"{algo}_auto"] = (algo, {"nsr_tau": "auto"})
        fraction = {"nsr_tau": "auto", "nsr_routed_fraction": "lin_0.9"}
        variants[f"{algo}_fraction_imitation"] = (algo, {**fraction, "imitation_coef": 1.0})
        decay = {**fraction, "imitation_coef": "lin_1.0"}
        variants[f"{algo}_fraction_imitation_decay"] = (algo, decay)
        variants[f"{algo}_fraction_imitation_decay_explore"] = (algo, {**decay, "exploration_fraction": 1.0})
        variants[f"{algo}_fraction_imitation_early"] = (algo, {**fraction, "imitation_coef": 1.0, "nsr_patience": 2})
        from_all = {**fraction, "nsr_routed_fraction": "lin_1.0", "imitation_coef": 1.0, "nsr_patience": 2}
        variants[f"{algo}_fraction_all_imitation_early"] = (algo, from_all)
        variants[f"{algo}_fraction_held_imitation_early"] = (algo, {**from_all, "nsr_routed_fraction": "lin_1.2"})
        variants[f"{algo}_fraction_held_briefly_imitation_early"] = (algo, {**from_all, "nsr_routed_fraction": "lin_1.1"})
        held = {"nsr_tau": "auto", "nsr_routed_fraction": "lin_1.2", "nsr_patience": 2}
        variants[f"{algo}_fraction_held_early"] = (algo, held)
        variants[f"{algo}_fraction_held_team_envs_early"] = (algo, {**held, "nsr_team_fraction": 0.5})
        variants[f"{algo}_fraction_held_team_envs_imitation_early"] = (algo, {**held, "nsr_team_fraction": 0.5, "imitation_coef": 1.0})
    return variants


#: The NSR learners with an NSR phase that ends once its held-out loss stops improving, without and with imitation
#: on the routed steps (so that the team alone acts as its experts where they acted), and each of those with two
#: of the four training envs run by the team alone after the phase (``_team_envs``, as on predator-prey and Pac-Man).
EARLY_NSR_PHASE = {
    f"{algo}_early{suffix}{envs_suffix}": (algo, {"nsr_patience": 2, **extra, **envs})
    for algo in ("nsr_vdn", "nsr_qmix")
    for suffix, extra in (("", {}), ("_imitation", {"imitation_coef": 1.0}))
    for envs_suffix, envs in (("", {}), ("_team_envs", {"nsr_team_fraction": 0.5}))
}

#: A candidate for issue 30's one default, the same keys on every task and none in reward units: tau from a routed
#: fraction of the NSR phase's states held for the first sixth of the budget and then decaying, the early phase,
#: half the training episodes the team's own, and the margin only where the team's own critic values the
#: expert's action best (the Q-filter), with the classes' executed bootstrap.
SCALE_FREE_Q_FILTER = {"nsr_tau": "auto", "nsr_routed_fraction": "lin_1.2", "nsr_patience": 2, "nsr_team_fraction": 0.5,
                       "imitation_coef": 1.0, "imitation_q_filter": True, "nsr_bootstrap": "executed", "expert_margin": 0.8}  # fmt: skip
SCALE_FREE = {f"{algo}_scale_free_q_filter": (algo, SCALE_FREE_Q_FILTER) for algo in ("nsr_vdn", "nsr_qmix")}

#: Issue 30's candidate of one default with no parameter in reward units: SCALE_FREE_Q_FILTER's held and decaying
#: fraction, counted among the NSR phase's states under the outlier fence of D (``nsr_outlier_fence``: those where
#: the experts interfere most, the grid maps' doorway, are never routed), the early phase, half the training
#: episodes the team's own, the margin (without its Q-filter), the executed bootstrap; ``_no_margin`` without the
#: margin, which held Pac-Man's team at its experts' level; ``_auto_margin`` with the margin of each expert's own
#: lead at the state (``expert_margin="auto"``) instead of DQfD's 0.8 reward units.
SCALE_FREE_FENCE = {**SCALE_FREE_Q_FILTER, "nsr_outlier_fence": 3.0, "imitation_q_filter": False}
FENCE = {f"{algo}_fence{suffix}": (algo, {**SCALE_FREE_FENCE, **extra}) for algo in ("nsr_vdn", "nsr_qmix")
         for suffix, extra in (("", {}), ("_no_margin", {"imitation_coef": 0.0}), ("_auto_margin", {"expert_margin": "auto"}))}  # fmt: skip
#: Pac-Man's yaml entries as they ship: the recipe without the margin and without the fence, each measured better
#: there than with it.
PACMAN_ENTRY = {**SCALE_FREE_FENCE, "imitation_coef": 0.0, "nsr_outlier_fence": None, "expert_margin": "auto"}
PACMAN_ENTRIES = {f"{algo}_pacman_entry": (algo, PACMAN_ENTRY) for algo in ("nsr_vdn", "nsr_qmix")}

#: Issue 30's handover by the team's own critic (``nsr_handover="critic"``): the router routes only where, besides
#: ``D <= tau``, the team's target critic agrees with the expert, and the critic starts from the experts
#: (``nsr_distil_steps``: fitted to their q-values), with no margin, the early phase, half the training episodes the
#: team's and the executed bootstrap. ``_lead``: only the experts' greedy actions' lead is distilled
#: (``nsr_distil_target="lead"``), so that the team's values stay its own; on the deadlock corridor it solved 4 of
#: 5 seeds where the distilled values solved 2 (``benchmarks/deadlock_probe.py``).
CRITIC_HANDOVER = {"nsr_handover": "critic", "nsr_distil_steps": 10_000, "imitation_coef": 0.0, "nsr_patience": 2,
                   "nsr_team_fraction": 0.5, "nsr_bootstrap": "executed", "expert_margin": 0.8}  # fmt: skip
CRITIC_HANDOVER_LEAD = {**CRITIC_HANDOVER, "nsr_distil_target": "lead"}
CRITIC_HANDOVERS = {f"{algo}_handover_critic_lead": (algo, CRITIC_HANDOVER_LEAD) for algo in ("nsr_vdn", "nsr_qmix")}

#: The paper's tau on predator-prey and Pac-Man, whose yaml entries ship the routed fraction instead.
PAPER_TAU_1 = {**PAPER_NSR_VFT, "nsr_tau": 1.0}

SUITES: dict[str, tuple[Experiment, ...]] = {
    "paper": (
        Experiment("grid_map1", "Figure 7(a-b)", "GridWorldMap1-v0", 100_000, 1, speed_goal=3.0),
        Experiment("predator_prey", "Figure 7(e-f)", "PredatorPrey-v0", 100_000, 10, nsr_base=PAPER_TAU_1),
        Experiment("tau", "Figure 7(g-h)", "PredatorPrey-v0", 100_000, 10,
                   {tau_label(a, t): (a, {"nsr_tau": t}) for a in ("nsr_vdn", "nsr_qmix") for t in PAPER_TAUS}),
        Experiment("pacman", "Figure 8", "PacMan-v0", 100_000, 10, nsr_base=PAPER_TAU_1, speed_goal=1.0),
        Experiment("grid_map2", "Figure 7(c-d)", "GridWorldMap2-v0", 200_000, 1, speed_goal=3.0),
    ),
    # Read against the paper suite's folder (--threshold-from): its learners are the baselines.
    "handover": (
        Experiment("predator_prey", "Handing control over (issue 18)", "PredatorPrey-v0", 100_000, 10,
                   {**handover_variants(7.0), **SCALE_FREE, **CRITIC_HANDOVERS, **FENCE}),
        Experiment("pacman", "Handing control over (issue 18)", "PacMan-v0", 100_000, 10,
                   {**handover_variants(1.0), **SCALE_FREE, **CRITIC_HANDOVERS, **FENCE, **PACMAN_ENTRIES}, speed_goal=1.0),
        # The grid worlds' shipped NSR learners, whose phase ends early, with their teams alone evaluated too.
        Experiment("grid_map1", "Handing control over (issue 18)", "GridWorldMap1-v0", 100_000, 1,
                   {**EARLY_NSR_PHASE, **SCALE_FREE, **CRITIC_HANDOVERS, **FENCE}, speed_goal=3.0),
        Experiment("grid_map2", "Handing control over (issue 18)", "GridWorldMap2-v0", 200_000, 1,
                   {**EARLY_NSR_PHASE, **SCALE_FREE, **CRITIC_HANDOVERS, **FENCE}, speed_goal=3.0),
    ),
    # Issue 30's held-out tasks, never used to choose a default: a user's task, declared by a module of
    # --gym-packages, its experts in $SB3_NSR_EXPERT_DIR. Each learner as a user gets it, the yaml `default`
    # entry (nothing on top), beside the paper's NSR-VFT at tau 1 and the handover by the team's critic.
    "held_out": tuple(
        Experiment(name, f"Held-out: mpe2 simple_spread, {n} agents (docs/examples/spread_task.py)", env_id, 100_000, 10,
                   {"qmix": ("qmix", {}), "dvft_qmix": ("dvft_qmix", {}), "nsr_qmix": ("nsr_qmix", {}),
                    "nsr_qmix_paper": ("nsr_qmix", PAPER_TAU_1),
                    "nsr_qmix_handover_critic_lead": ("nsr_qmix", CRITIC_HANDOVER_LEAD), **FENCE}, nsr_base={},
                   as_measured=False)
        for name, n, env_id in (("spread", 2, "Spread-v0"), ("spread3", 3, "Spread3-v0"))
    ),
}  # fmt: skip
#: ``--budget small``: every run this long, with phases and learning starts to match.
SMALL_BUDGET = {"n_timesteps": 2_000, "nsr_steps": 800, "pretrain_steps": 800, "learning_starts": 200}
