"""``report.md`` of a suite's folder: the curves of its finished runs, their tables (steps to 90%, Taylor and
Stone's transfer metrics, the one yardstick's verdicts, a rerun against another folder) and figures."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from zoo import transfer_metrics
from zoo.benchmark.suites import ALL_ALGOS, BASELINE, FAMILIES, FINAL_EVALUATIONS, JUMP_START, ROUTING, Experiment
from zoo.callbacks import TEAM_ALONE
from zoo.curves import align, draw_mean_std, read_evaluations
from zoo.runs import team_returns


@dataclass
class Curves:
    """The finished seeds of one label: evaluation steps and returns (seeds, points); for an NSR learner whose
    runs logged it, the fraction of the steps routed since the previous evaluation (seeds, points)."""

    timesteps: np.ndarray
    returns: np.ndarray
    results: list[dict[str, Any]]
    routed: np.ndarray | None = None

    @property
    def mean(self) -> np.ndarray:
        return self.returns.mean(axis=0)

    @property
    def final(self) -> np.ndarray:
        """Per seed: the mean of the last evaluations."""
        return self.returns[:, -FINAL_EVALUATIONS:].mean(axis=1)


def label_curves(out: Path, experiment: str, label: str, team_alone: bool = False) -> Curves | None:
    """The finished seeds' evaluations, aligned by :func:`zoo.curves.align`; with ``team_alone``, an NSR learner's
    team without its router (None where the runs have none: those made before these evaluations existed)."""
    folder = out / "runs" / experiment / label
    runs = sorted(p for p in folder.glob("seed_*") if (p / "result.json").is_file()) if folder.is_dir() else []
    files = [p / TEAM_ALONE / "evaluations.npz" if team_alone else p / "evaluations.npz" for p in runs]
    if not runs or not all(f.is_file() for f in files):
        return None
    timesteps, returns = align([read_evaluations(f) for f in files])
    results = [json.loads((p / "result.json").read_text()) for p in runs]
    routed = None
    if not team_alone and all((p / ROUTING).is_file() for p in runs):
        routed = np.stack([np.load(p / ROUTING)["routed_fraction"][: len(timesteps)] for p in runs])
    return Curves(timesteps, returns, results, routed)


def jump_index(curves: Curves) -> int:
    """The evaluation at which the jump start is read: the first at or after ``JUMP_START`` of the budget."""
    return int(np.searchsorted(curves.timesteps, JUMP_START * curves.timesteps[-1]))


def steps_to_threshold(curves: Curves, threshold: float) -> list[int | None]:
    """Per seed: the first evaluation step at which the return reaches ``threshold`` (None: never)."""
    first = transfer_metrics.first_reached(curves.timesteps, curves.returns, threshold)
    return [None if np.isnan(step) else int(step) for step in first]


def experiment_curves(out: Path, experiment: Experiment, team_alone: bool = False) -> dict[str, Curves]:
    """The experiment's finished labels (with ``team_alone``: the NSR learners' teams without their router); the
    tau sweep also shows predator-prey's baselines and shipped tau."""
    sources = [(experiment.name, label) for label in experiment.variants]
    if experiment.name == "tau":
        sources = [("predator_prey", label) for label in ("vdn", "nsr_vdn", "qmix", "nsr_qmix")] + sources
    loaded = {label: label_curves(out, name, label, team_alone) for name, label in sources}
    return {label: curves for label, curves in loaded.items() if curves is not None}


def mean_steps(steps: list[int | None], budget: int) -> tuple[float, bool]:
    """The mean over seeds, a seed that never reached counting as the budget; and whether one did not."""
    return float(np.mean([budget if s is None else s for s in steps])), None in steps


def format_steps(steps: list[int | None], budget: int) -> str:
    mean, censored = mean_steps(steps, budget)
    reached = sum(s is not None for s in steps)
    return f"{'>= ' if censored else ''}{mean:,.0f} ({reached}/{len(steps)})"


def format_ratio(baseline: tuple[float, bool], transfer: tuple[float, bool]) -> str:
    """Baseline steps over transfer steps; a censored mean makes the ratio a bound (or unknown)."""
    (theirs, theirs_censored), (mine, mine_censored) = baseline, transfer
    bound = {(True, False): ">= ", (False, True): "<= ", (True, True): "~ "}.get((theirs_censored, mine_censored), "")
    return f"{bound}{theirs / mine:.2f}"


def experiment_table(
    experiment: Experiment,
    curves: dict[str, Curves],
    floor: float,
    experts: float,
    best: tuple[float, str] | None = None,
    team_alone: dict[str, Curves] | None = None,
) -> list[str]:
    """
    :param floor: a random team's mean return, the 0% of the threshold (the best final return is 100%)
    :param experts: the experts' mean return when they act alone (every step routed)
    :param best: the 100% of the threshold and where it comes from; by default the best final return in ``curves``
    :param team_alone: the NSR learners' evaluations without their router: their final return gets a column
    """
    team_alone = team_alone or {}
    best, source = best or (max(float(c.final.mean()) for c in curves.values()), "")
    threshold = floor + 0.9 * (best - floor)
    steps = {label: steps_to_threshold(c, threshold) for label, c in curves.items()}
    budget = {label: int(c.results[0]["steps"]) for label, c in curves.items()}
    lines = [
        f"A random team's mean return {floor:.2f}, the best final return{source} {best:.2f}, so the 90% threshold is "
        f"{threshold:.2f}. The experts alone (every step routed): {experts:.2f}. Steps to 90%: the mean over seeds "
        "of each seed's first evaluation at or above it (a seed that never got there counts as the budget, marked "
        ">=), with the number of seeds that got there.", "",
        f"| run | seeds | return at {JUMP_START:.0%} of the budget | final return | steps to 90% "
        f"| baseline steps / these steps | steps/s | final return, team alone | routed steps, at {JUMP_START:.0%} / in all |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]  # fmt: skip
    for label, c in curves.items():
        baseline = BASELINE[c.results[0]["algo"]]
        ratio = ""
        if baseline != label and baseline in steps:
            ratio = format_ratio(mean_steps(steps[baseline], budget[baseline]), mean_steps(steps[label], budget[label]))
        speed = np.median([r["steps_per_second"] for r in c.results])
        early = c.mean[jump_index(c)]
        alone = team_alone.get(label)
        alone_final = f"{alone.final.mean():.2f} +- {alone.final.std():.2f}" if alone is not None else ""
        lines.append(f"| {label} | {len(c.results)} | {early:.2f} | {c.final.mean():.2f} +- {c.final.std():.2f} | "
                     f"{format_steps(steps[label], budget[label])} | {ratio} | {speed:,.0f} | {alone_final} | "
                     f"{routed_steps(c)} |")  # fmt: skip
    return lines


def rerun_table(curves: dict[str, Curves], reference: dict[str, Curves], source: Path | None) -> list[str]:
    """
    The labels run in both folders, side by side: a rerun of a suite (``curves``) against the folder it reruns
    (``reference``, from ``source``). A rerun's final return is "within the spread" where its mean over seeds lies
    between the lowest and the highest of the reference's seeds. A mean can leave that range through one seed, so
    each row also gives the two-sided Mann-Whitney U test's p-value of the two folders' seeds (scipy's exact test
    where no return is tied, its normal approximation otherwise). With 5 seeds a side it reaches 0.008, where every
    seed of one folder ends above every seed of the other. Seconds per run compare across folders only where both
    ran on the same machine on the same day: this machine's speed moves between days. A run of a seed batch counts
    its share of the batch's process (:func:`process_seconds`).
    """
    from scipy.stats import mannwhitneyu

    rows = []
    for label, c in curves.items():
        if (old := reference.get(label)) is None:
            continue
        new_mean, low, high = float(c.final.mean()), float(old.final.min()), float(old.final.max())
        seconds = [np.mean([process_seconds(r) for r in runs.results]) for runs in (old, c)]
        p_value = mannwhitneyu(c.final, old.final).pvalue
        rows.append(f"| {label} | {len(old.results)} / {len(c.results)} | {old.final.mean():.2f} +- {old.final.std():.2f} "
                    f"| {low:.2f} to {high:.2f} | {new_mean:.2f} +- {c.final.std():.2f} "
                    f"| {'yes' if low <= new_mean <= high else 'no'} | {p_value:.2f} "
                    f"| {seconds[0]:.0f} / {seconds[1]:.0f} |")  # fmt: skip
    if not rows:
        return []
    return [
        f"Against `{source}`, the runs of both folders: the final return there (mean +- std over its seeds, and its "
        "seeds' lowest to highest) and here; within the spread where this folder's mean lies in that range; the "
        "two-sided Mann-Whitney U test of the two folders' seeds (a small p: the final returns moved).", "",
        "| run | seeds there / here | final return there | its seeds | final return here | within the spread "
        "| rank test p | mean seconds per run, there / here |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
        *rows,
    ]  # fmt: skip


def routed_steps(curves: Curves) -> str:
    """The routed fraction of the agents' steps just before the jump-start evaluation and over the whole run, as
    means over seeds ("" for a learner that does not route; the first part only where the runs logged it)."""
    overall = [r.get("routed_fraction") for r in curves.results]
    if None in overall:
        return ""
    at_jump = ""
    if curves.routed is not None:
        fractions = curves.routed[:, jump_index(curves)]
        at_jump = "NSR phase / " if np.isnan(fractions).all() else f"{np.nanmean(fractions):.0%} / "
    return f"{at_jump}{np.mean(overall):.0%}"


#: Fewer seeds than this give no confidence intervals worth printing.
MIN_SEEDS_FOR_INTERVALS = 3


def metrics_table(
    curves: dict[str, Curves],
    floor: float,
    best: float,
    team_alone: dict[str, Curves] | None = None,
    baselines: dict[str, Curves] | None = None,
    reps: int = transfer_metrics.REPS,
) -> list[str]:
    """
    Taylor and Stone's transfer metrics of every transfer learner in ``curves`` against its plain learner
    (:mod:`zoo.transfer_metrics`: IQMs over seeds with 95% stratified-bootstrap intervals, through rliable).

    :param best: the best final return: the 100% of the threshold and the 1 of the normalised area
    :param team_alone: the NSR learners' teams without their router: their final return is that one
    :param baselines: plain learners to compare with where ``curves`` has none (the main suite's, for a variant folder)
    """
    team_alone, baselines = team_alone or {}, {**(baselines or {}), **curves}
    threshold = floor + 0.9 * (best - floor)
    rows = []
    for label, c in curves.items():
        plain = baselines.get(BASELINE[c.results[0]["algo"]])
        if plain is None or plain is c or not np.array_equal(plain.timesteps, c.timesteps):
            continue
        if min(len(c.results), len(plain.results)) < MIN_SEEDS_FOR_INTERVALS:
            rows.append(f"| {label} | {plain.results[0]['algo']} | fewer than {MIN_SEEDS_FOR_INTERVALS} seeds |||||||")
            continue
        alone = team_alone.get(label)
        m = transfer_metrics.transfer_metrics(c.timesteps, plain.returns, c.returns, floor, best, threshold, jump_index(c),
                                              None if alone is None else alone.returns, FINAL_EVALUATIONS, reps)  # fmt: skip
        mine, theirs = m["steps to threshold"], m["plain steps to threshold"]
        bound = {(True, False): ">= ", (False, True): "<= ", (True, True): "~ "}.get((theirs.censored, mine.censored), "")
        cells = [m["jump start"], m["final return"], m["plain final return"], m["final return difference"],
                 f"{'>= ' * mine.censored}{mine}", f"{'>= ' * theirs.censored}{theirs}", f"{bound}{m['time ratio']}",
                 m["area ratio"]]  # fmt: skip
        name = f"{label} (team alone)" if alone is not None else label
        rows.append(f"| {name} | {plain.results[0]['algo']} | " + " | ".join(map(str, cells)) + " |")
    if not rows:
        return []
    return [
        f"Transfer metrics (Taylor and Stone): the interquartile mean over seeds, [95% stratified-bootstrap interval] "
        f"(rliable, {reps:,} resamples). Jump start: the return at {JUMP_START:.0%} of the budget minus the plain "
        "learner's. The final return of an NSR learner marked team alone is its team's, router off. Steps to 90%: a "
        "seed that never got there counts as the budget (>=), so where the plain learner has such seeds the time "
        "ratio is a lower bound (>=), where the transfer learner has them an upper bound (<=). Area ratio: the areas under the normalised curves (0 a random team, 1 the best final "
        "return), transfer over plain.", "",
        "| run | against | jump start | final return | plain final return | difference | steps to 90% "
        "| plain steps to 90% | time ratio | area ratio |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
        *rows,
    ]  # fmt: skip


def after_the_nsr_phase(curves: Curves) -> int:
    """The first evaluation after every seed's NSR phase (the jump start of the yardstick)."""
    phase = max(int(r.get("nsr_phase_steps") or 0) for r in curves.results)
    return int(np.searchsorted(curves.timesteps, phase, side="right"))


def goals_table(
    experiment: Experiment,
    curves: dict[str, Curves],
    team_alone: dict[str, Curves],
    floor: float,
    baselines: dict[str, Curves] | None = None,
    reps: int = transfer_metrics.REPS,
) -> list[str]:
    """
    Every NSR learner with a team-alone curve judged by the one yardstick (:func:`zoo.transfer_metrics.yardstick`):
    the jump start under its router, the final return and the speed of its team alone.

    :param baselines: plain and DVFT learners where ``curves`` has none (the main suite's, for a variant folder)
    """
    everything = {**(baselines or {}), **curves}
    finals = [transfer_metrics.final_iqm(c.returns, FINAL_EVALUATIONS) for c in [*everything.values(), *team_alone.values()]]
    best = max(finals)
    threshold = transfer_metrics.yardstick_threshold(floor, best)
    rows = []
    for label, c in curves.items():
        algo = c.results[0]["algo"]
        plain, dvft = everything.get(BASELINE[algo]), everything.get(f"dvft_{BASELINE[algo]}")
        if not algo.startswith("nsr_") or plain is None or dvft is None:
            continue
        alone = team_alone.get(label)
        if alone is None:
            rows.append(f"| {label} | {len(c.results)} | no team-alone curve (run before it was evaluated) ||||")
            continue
        if any(not np.array_equal(x.timesteps, c.timesteps) for x in (plain, dvft, alone)):
            continue
        if min(len(c.results), len(plain.results), len(dvft.results)) < MIN_SEEDS_FOR_INTERVALS:
            rows.append(f"| {label} | {len(c.results)} | fewer than {MIN_SEEDS_FOR_INTERVALS} seeds ||||")
            continue
        better = max((plain, dvft), key=lambda b: transfer_metrics.final_iqm(b.returns, FINAL_EVALUATIONS))
        jump = after_the_nsr_phase(c)
        verdicts = transfer_metrics.yardstick(c.timesteps, plain.returns, c.returns, alone.returns, better.returns, floor,
                                              best, jump, experiment.speed_goal, FINAL_EVALUATIONS, reps)  # fmt: skip
        rows.append(f"| {label} | {len(c.results)} | {verdicts['jump start']} (at {int(c.timesteps[jump]):,}) | "
                    f"{verdicts['final']} (against {better.results[0]['algo']}) | {verdicts['speed']} |")  # fmt: skip
    if not rows:
        return []
    tolerance = transfer_metrics.FINAL_TOLERANCE * (best - floor)
    return [
        f"Goals by the one yardstick (`zoo.transfer_metrics`, docs/design.md): IQMs over seeds [95% intervals]. A "
        f"random team {floor:.2f}, the best final IQM of any learner here {best:.2f}, so the threshold is "
        f"{threshold:.2f}. Jump start: under the router, minus the plain learner, at the first evaluation after every "
        f"seed's NSR phase; met when the whole interval lies above 0. Final: the team alone (router off) minus the "
        f"better of plain and DVFT; met when the interval's lower end lies above {-tolerance:.2f} (5% of best - "
        f"random). Speed: the plain learner's steps to the threshold over the team alone's, goal "
        f"{experiment.speed_goal:g}; a seed that never got there makes the ratio a bound (at least: plain censored; "
        "at most: the team censored), and both sides censored is not measured.", "",
        "| run | seeds | jump start | final, team alone | speed, team alone |",
        "|---|---:|---|---|---|",
        *rows,
    ]  # fmt: skip


def plot_experiment(
    experiment: Experiment,
    curves: dict[str, Curves],
    path: Path,
    linear_range: float,
    experts: float,
    team_alone: dict[str, Curves] | None = None,
) -> Path:
    """
    One panel per family, mean and one std over seeds; the NSR learners' teams alone (``team_alone``) dotted,
    in their learner's colour. Where a curve goes far below ``-linear_range`` (a random
    team's and the best final return), the return axis is linear within it and logarithmic beyond, so that a
    collapse to a large negative return (a routed deadlock on the grid world) does not squash the others flat.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Each curve in its algorithm's family's panel: the six learners, the tau sweep's and any other variant.
    panels = {name: [lab for lab, c in curves.items() if c.results[0]["algo"] in family] for name, family in FAMILIES.items()}
    if any(panels.values()):  # a suite of one family (the held-out tasks') draws its panel alone
        panels = {name: labels for name, labels in panels.items() if labels}
    crowded = max(len(labels) for labels in panels.values()) > 4  # a variant suite: the legends go below the panels
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 3.8), sharey=True, squeeze=False)
    axes = axes[0]
    for ax, (name, labels) in zip(axes, panels.items()):
        if crowded:  # more curves than the default cycle has colours
            ax.set_prop_cycle(color=plt.cm.tab20.colors)
        for label in labels:
            c = curves[label]
            shipped_tau = experiment.name == "tau" and label in ("nsr_vdn", "nsr_qmix")
            legend = f"{label}{' (shipped tau)' if shipped_tau else ''} ({len(c.results)} seeds)"
            line = draw_mean_std(ax, c.timesteps, c.returns, legend, "--" if label in BASELINE.values() else "-", 0.15)
            alone = (team_alone or {}).get(label)
            if alone is not None:
                ax.plot(alone.timesteps, alone.mean, ":", color=line.get_color(), label=f"{label}, team alone (router off)")
        if abs(experts) <= 1.25 * linear_range:  # the grid worlds' experts deadlock at the doorway: far off
            ax.axhline(experts, color="gray", linestyle=":", linewidth=1, label="experts alone (all routed)")
        # A family with no finished run yet (a partial --report-only) leaves its panel empty.
        lowest = min((float((curves[lab].mean - curves[lab].returns.std(axis=0)).min()) for lab in labels), default=0.0)
        if lowest < -3 * linear_range:
            ax.set_yscale("symlog", linthresh=1.25 * linear_range, linscale=3)
        ax.set_title(f"{experiment.env_id}: {name} family")
        ax.set_xlabel("env steps (transfer phases included)")
        if crowded:
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2))
        else:
            ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("greedy team return per episode")
    fig.suptitle(f"{experiment.figure} on our tasks: mean and one std over seeds", fontsize=10, y=1.0 if crowded else 0.98)
    if not crowded:  # tight_layout would shrink the panels to fit legends below them; the tight bbox takes those in
        fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def similarity_figures(out: Path, experiments: tuple[Experiment, ...]) -> list[str]:
    """Figures 5 and 6(b): D per cell and the greedy routed episode of each grid world's seed-0 NSR-QMIX."""
    from zoo.similarity import draws_cells, main as similarity

    lines = []
    for experiment in experiments:
        model = out / "runs" / experiment.name / "nsr_qmix" / "seed_0" / "model.zip"
        if model.is_file() and draws_cells(experiment.env_id):
            env_id = experiment.env_id
            similarity(["--env", env_id, "--trained-agent", str(model), "--out", str(out / "figures")])
            lines.append(f"![D per cell, {env_id}](figures/similarity_{env_id}.png)")
            lines.append(f"![trained NSR-QMIX episode, {env_id}](figures/trajectory_{env_id}.png)")
    return lines


def process_seconds(result: dict[str, Any]) -> float:
    """The process time a run used: its seconds, or its share of them where it trained in a seed batch, whose
    runs all record the batch's wall time."""
    return result["seconds"] / result.get("seed_batch", 1)


def time_table(out: Path, experiments: tuple[Experiment, ...]) -> list[str]:
    """Training steps per second of every algorithm on every task (median over its runs; a run of a seed batch:
    its steps over the batch's wall time), where the suite's process time went (:func:`process_seconds`), and the
    wall time of its invocations."""
    results = [json.loads(p.read_text()) for p in sorted(out.glob("runs/*/*/seed_*/result.json"))]
    envs = list(dict.fromkeys(e.env_id for e in experiments))
    lines = ["| algo | " + " | ".join(f"`{env}`" for env in envs) + " |", "|---|" + "---:|" * len(envs)]
    for algo in ALL_ALGOS:
        speeds = [[r["steps_per_second"] for r in results if r["algo"] == algo and r["env"] == env] for env in envs]
        lines.append(f"| {algo} | " + " | ".join(f"{np.median(s):,.0f}" if s else "" for s in speeds) + " |")
    lines += ["", "| experiment | finished runs | process-hours |", "|---|---:|---:|"]
    for experiment in experiments:
        seconds = [process_seconds(r) for r in results if r["experiment"] == experiment.name]
        lines.append(f"| {experiment.name} | {len(seconds)} | {sum(seconds) / 3600:.2f} |")
    wall = [json.loads(p.read_text()) for p in sorted(out.glob("invocations/*.json"))]
    sessions = ", ".join(f"{w['wall_s'] / 60:.0f} min, {w['finished_runs']} runs, {launched_by(w)} ({w['date']}"
                         + (f", code {w['code']})" if "code" in w else ")") for w in wall)  # fmt: skip
    total = sum(process_seconds(r) for r in results) / 3600
    lines += ["", f"{len(results)} runs, {total:.2f} process-hours of training; the invocations took "
              f"{sum(w['wall_s'] for w in wall) / 3600:.2f} h of wall time in all "
              f"({sessions or 'none recorded'})."]  # fmt: skip
    return lines


def launched_by(invocation: dict[str, Any]) -> str:
    if invocation.get("launcher") == "ray":
        return f"Ray cluster at {invocation['address']}" if invocation.get("address") else f"local Ray, {invocation['workers']} CPUs"
    return f"{invocation['workers']} workers on {invocation['machine']}"


def report(suite: str, experiments: tuple[Experiment, ...], out: Path, threshold_from: Path | None = None) -> Path:
    """Tables and figures of whatever runs have finished; returns the path of ``report.md``. With ``threshold_from``,
    each experiment's best final return, the 100% of its threshold, is that folder's where it has the experiment."""
    (out / "figures").mkdir(parents=True, exist_ok=True)
    lines = [f"# Suite `{suite}`", ""]
    for experiment in experiments:
        curves = experiment_curves(out, experiment)
        if not curves:
            continue
        floor, experts = (float(team_returns(experiment.env_id, team).mean()) for team in ("random", "experts"))
        linear_range = max(abs(floor), *(abs(float(c.final.mean())) for c in curves.values() if c.final.mean() > floor), 1.0)
        team_alone = experiment_curves(out, experiment, team_alone=True)
        # The main folder's six learners of this experiment: the baselines of a variant folder's metrics and figure.
        main = {label: c for label in ALL_ALGOS if threshold_from and (c := label_curves(threshold_from, experiment.name, label))}
        reference = {**main, **experiment_curves(threshold_from, experiment)} if threshold_from else {}
        shown = {**{label: c for label, c in main.items() if label not in curves}, **curves}
        figure = plot_experiment(experiment, shown, out / "figures" / f"{experiment.name}.png", linear_range, experts, team_alone)
        lines += [f"## {experiment.figure}: `{experiment.env_id}` ({experiment.name})", ""]
        best = (max(float(c.final.mean()) for c in reference.values()), f" of `{threshold_from}`") if reference else None
        lines += experiment_table(experiment, curves, floor, experts, best, team_alone)
        table_best = best[0] if best else max(float(c.final.mean()) for c in curves.values())
        metrics = metrics_table(curves, floor, table_best, team_alone, reference)
        lines += ["", *metrics] if metrics else []
        goals = goals_table(experiment, curves, team_alone, floor, reference)
        lines += ["", *goals] if goals else []
        rerun = rerun_table(curves, reference, threshold_from)
        lines += ["", *rerun] if rerun else []
        lines += ["", f"![{experiment.figure}](figures/{figure.name})", ""]
    if similarity := similarity_figures(out, experiments):
        lines += ["## Figures 5 and 6(b): similarity and a trained team's routed episode", "", *similarity]
    lines += ["", "## Time", ""] + time_table(out, experiments)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
