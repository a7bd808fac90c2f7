"""``python -m zoo.benchmark``: the table's arithmetic by hand, and the small budget end to end (its numbers mean nothing)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sb3_nsr.common.seed_batch import SeedBatch
from zoo import benchmark
from zoo.benchmark import Curves, Experiment
from zoo.hyperparams import load_entry
from zoo.runs import shipped_run, team_returns


def curves(returns: list[list[float]], algo: str, steps_per_second: float = 100.0) -> Curves:
    returns = np.asarray(returns, dtype=float)
    timesteps = np.arange(1, returns.shape[1] + 1) * 1_000
    results = [{"algo": algo, "steps_per_second": steps_per_second} for _ in returns]
    return Curves(timesteps, returns, results)


def test_final_return_and_steps_to_threshold():
    c = curves([[-10, -8, -4, -2, -2, -2], [-10, -6, -6, -4, -2, 0]], "vdn")
    np.testing.assert_allclose(c.mean, [-10, -7, -5, -3, -2, -1])
    np.testing.assert_allclose(c.final, [-2, -2])  # the last three evaluations of each seed
    assert benchmark.steps_to_threshold(c, -5.0) == [3_000, 4_000]  # each seed's first point at or above
    assert benchmark.steps_to_threshold(c, -1.0) == [None, 6_000]
    assert benchmark.format_steps([None, 6_000], 8_000) == ">= 7,000 (1/2)"  # the unreached seed counts 8,000
    assert benchmark.format_ratio((7_000.0, True), (3_500.0, False)) == ">= 2.00"
    assert benchmark.format_ratio((7_000.0, False), (3_500.0, True)) == "<= 2.00"


def test_experiment_table_by_hand():
    # A random team's -10 is 0%, the best final return 0 (nsr_vdn) is 100%, so the threshold is -1.
    table = {
        "vdn": curves([[-10, -8, -6, -4, -2, -1, -1, -1], [-10, -8, -6, -4, -2, -2, -1, -1]], "vdn"),
        "nsr_vdn": curves([[-5, -1, 0, 0, 0, 0, 0, 0], [-9, -9, -1, 0, 0, 0, 0, 0]], "nsr_vdn"),
        "dvft_vdn": curves([[-9, -9, -9, -9, -9, -9, -9, -9], [-9, -9, -9, -9, -9, -9, -1, -9]], "dvft_vdn"),
    }
    for c in table.values():
        for result in c.results:
            result["steps"] = 8_000
    lines = benchmark.experiment_table(Experiment("x", "Figure 0", "GridWorldMap1-v0", 8_000, 1), table, floor=-10.0, experts=-3.0)
    assert lines[0].startswith("A random team's mean return -10.00, the best final return 0.00, so the 90% threshold is -1.00. "
                               "The experts alone (every step routed): -3.00.")
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ") for line in lines[4:]}
    assert rows["vdn"][4] == "6,500 (2/2)"  # seeds at 6,000 and 7,000
    assert rows["nsr_vdn"][4] == "2,500 (2/2)"  # 2,000 and 3,000
    assert rows["nsr_vdn"][5] == "2.60"  # VDN's 6,500 steps over NSR-VDN's 2,500
    assert rows["dvft_vdn"][4] == ">= 7,500 (1/2)"  # 7,000 and a seed that never got there (8,000)
    assert rows["dvft_vdn"][5] == "<= 0.87"
    assert rows["nsr_vdn"][3] == "0.00 +- 0.00"
    assert rows["vdn"][2] == "-8.00"  # the jump start: the mean at 15% of the budget (1,200 -> the 2,000 point)

    # A variant folder's table with the main suite's best final return (here -2) as the 100%: threshold -2.8.
    lines = benchmark.experiment_table(Experiment("x", "Figure 0", "GridWorldMap1-v0", 8_000, 1), {"dvft_vdn": table["dvft_vdn"]},
                                       floor=-10.0, experts=-3.0, best=(-2.0, " of `main`"))
    assert lines[0].startswith("A random team's mean return -10.00, the best final return of `main` -2.00, so the 90% "
                               "threshold is -2.80.")
    assert lines[4].split(" | ")[4] == ">= 7,500 (1/2)"


def test_threshold_from_another_folder(tmp_path):
    experiment = Experiment("x", "Figure 0", "GridWorldMap1-v0", 3_000, 1, {"vdn": ("vdn", {}), "nsr_vdn": ("nsr_vdn", {})})
    for folder, label, returns in (("main", "vdn", [-10, -4, -2]), ("variant", "nsr_vdn", [-10, -1, 0])):
        run = tmp_path / folder / "runs" / "x" / label / "seed_0"
        run.mkdir(parents=True)
        np.savez(run / "evaluations.npz", timesteps=np.array([1_000, 2_000, 3_000]), results=np.array(returns, float)[:, None])
        result = {"experiment": "x", "algo": label, "env": "GridWorldMap1-v0", "steps": 3_000, "seconds": 1.0, "steps_per_second": 1.0}
        (run / "result.json").write_text(json.dumps(result))
    report = benchmark.report("test", (experiment,), tmp_path / "variant", threshold_from=tmp_path / "main").read_text()
    assert f"the best final return of `{tmp_path / 'main'}` -5.33, so the 90% threshold is " in report
    assert "| nsr_vdn | 1 |" in report and "| vdn | 1 |" not in report  # the main folder's runs set the bar, not the rows


def test_rerun_table_by_hand():
    def timed(c: Curves, seconds: list[float]) -> Curves:
        for result, s in zip(c.results, seconds):
            result["seconds"] = s
        return c

    # Final returns (the last three evaluations): there -3, -1 and -2 (mean -2, its seeds -3 to -1).
    there = {"vdn": timed(curves([[-9, -3, -3, -3], [-9, -1, -1, -1], [-9, -2, -2, -2]], "vdn"), [100.0, 110.0, 120.0]),
             "qmix": timed(curves([[-9, -2, -2, -2], [-9, -2.5, -2.5, -2.5]], "qmix"), [50.0, 50.0])}
    here = {"vdn": timed(curves([[-9, -4, -4, -4], [-9, -1.5, -1.5, -1.5]], "vdn"), [80.0, 90.0]),  # mean -2.75: inside
            "qmix": timed(curves([[-9, 0, 0, 0]], "qmix"), [80.0]),  # 0: above both of its seeds
            "nsr_vdn": timed(curves([[-9, 0, 0, 0]], "nsr_vdn"), [10.0])}  # not run there: no row
    here["qmix"].results[0]["seed_batch"] = 2  # trained beside another seed in one process of 80 s: its share is 40 s
    lines = benchmark.rerun_table(here, there, Path("old"))
    assert lines[0].startswith("Against `old`, the runs of both folders")
    rows = {line.split(" | ")[0].strip("| "): line.strip("| ").split(" | ") for line in lines[4:]}
    # The rank test, exact (no ties): vdn's -1.5 beats two of there's seeds and -4 none, U = 2; of the 10 equally
    # likely ways to place 2 seeds among 5 ranks, 4 give U <= 2, so p = 2 * 4/10. qmix's 0 beats both of there's
    # seeds, U = 2, the largest of its 3 equally likely values (0, 1, 2): p = 2 * 1/3.
    assert rows["vdn"] == ["vdn", "3 / 2", "-2.00 +- 0.82", "-3.00 to -1.00", "-2.75 +- 1.25", "yes", "0.80", "110 / 85"]
    assert rows["qmix"][1:] == ["2 / 1", "-2.25 +- 0.25", "-2.50 to -2.00", "0.00 +- 0.00", "no", "0.67", "50 / 40"]
    assert set(rows) == {"vdn", "qmix"}
    assert benchmark.rerun_table({"nsr_vdn": here["nsr_vdn"]}, there, Path("old")) == []


def test_plot_of_a_partial_experiment(tmp_path):
    # --report-only while the suite runs: one family has finished runs, the other none yet.
    partial = {"vdn": curves([[-10, -8, -4], [-10, -6, -2]], "vdn")}
    experiment = Experiment("x", "Figure 0", "GridWorldMap1-v0", 3_000, 1)
    path = benchmark.plot_experiment(experiment, partial, tmp_path / "x.png", linear_range=10.0, experts=-3.0)
    assert path.is_file()


def test_plan_seed_by_seed_with_filters_and_overrides(tmp_path):
    experiments = benchmark.SUITES["paper"][:1]
    jobs = benchmark.plan(experiments, 2, "full", tmp_path, params={"nsr_bootstrap": "executed"}, algos=["nsr_vdn", "qmix"])
    assert [(job.label, job.seed) for job in jobs] == [("nsr_vdn", 0), ("qmix", 0), ("nsr_vdn", 1), ("qmix", 1)]
    # NSR-VDN's tau on grid map 1 when the paper suite was measured, under the paper's NSR-VFT and -params.
    assert jobs[0].overrides == {"nsr_tau": 0.75, **benchmark.PAPER_NSR_VFT, "nsr_bootstrap": "executed",
                                 "n_timesteps": experiments[0].n_timesteps}  # fmt: skip
    assert jobs[1].overrides == {"nsr_bootstrap": "executed", "n_timesteps": experiments[0].n_timesteps}
    assert jobs[0].run_dir == str(tmp_path / "runs" / experiments[0].name / "nsr_vdn" / "seed_0")
    tau = next(e for e in benchmark.SUITES["paper"] if e.name == "tau")
    small = benchmark.plan((tau,), 1, "small", tmp_path)
    assert {job.overrides["nsr_tau"] for job in small} == set(benchmark.PAPER_TAUS)
    assert all(job.overrides["nsr_routed_fraction"] is None for job in small)
    assert all(job.overrides["n_timesteps"] == benchmark.SMALL_BUDGET["n_timesteps"] for job in small)


def test_the_paper_suite_runs_the_papers_nsr_vft_whatever_the_yaml_ships(tmp_path):
    """Predator-prey's entries route a fraction of the states with imitation and give the team envs of its own; the
    paper suite's NSR labels are still the paper's fixed tau 1 with no margin and every env routed, and -params
    reach them above that base, under a label's own keys."""
    experiments = tuple(e for e in benchmark.SUITES["paper"] if e.env_id == "PredatorPrey-v0")
    jobs = benchmark.plan(experiments, 1, "full", tmp_path, params={"imitation_coef": 0.5, "nsr_tau": "lin_3.0"})
    overrides = {(job.experiment, job.label): job.overrides for job in jobs}
    # The greedy bootstrap: the predator-prey entries' when these rows were measured.
    paper = {**benchmark.PAPER_NSR_VFT, "nsr_bootstrap": "greedy", "imitation_coef": 0.5, "nsr_tau": "lin_3.0",
             "n_timesteps": 100_000}  # fmt: skip
    assert overrides["predator_prey", "nsr_qmix"] == paper
    assert overrides["tau", "nsr_vdn_tau5"] == {**paper, "nsr_tau": 5.0}
    assert overrides["predator_prey", "qmix"] == {"imitation_coef": 0.5, "nsr_tau": "lin_3.0", "n_timesteps": 100_000}
    assert benchmark.plan(experiments[:1], 1, "full", tmp_path, algos=["nsr_vdn"])[0].overrides["nsr_tau"] == 1.0
    model = shipped_run("nsr_vdn", "PredatorPrey-v0", 0, overrides["tau", "nsr_vdn_tau5"]).model
    assert model.nsr_routed_fraction is None and model.nsr_patience is None and model.nsr_team_fraction == 0.0
    assert model.nsr_outlier_fence is None and model.nsr_bootstrap == "greedy"


def test_reference_returns():
    # The grid world's random team rarely scores; its greedy experts deadlock at the doorway from the fixed
    # starts and collide (-20 for the team) on most of the 50 steps.
    assert -1.0 < team_returns("GridWorldMap1-v0", "random", n_episodes=20).mean() < 1.0
    assert team_returns("GridWorldMap1-v0", "experts", n_episodes=2).mean() < -500


def test_play_episode_records_every_step_and_stops_where_asked():
    import gymnasium as gym

    from zoo.runs import play_episode

    env, watched = gym.make("GridWorldMap1-v0"), []
    stop = np.zeros(2, dtype=np.int64)  # both robots stay: the episode runs to its time limit, 50 steps
    episode = play_episode(env, lambda obs: stop, seed=0, watch=lambda played: watched.append(played))
    assert len(episode.rewards) == len(episode.infos) == 50 and episode.truncated and not episode.terminated
    assert episode.ended and len(watched) == 51 and "local_obs" in episode.reset_info
    assert episode.last_info is episode.infos[-1]
    cut = play_episode(env, lambda obs: stop, seed=0, max_steps=7)
    assert len(cut.rewards) == 7 and not cut.ended and cut.rewards == episode.rewards[:7]


def test_unknown_experiment_is_refused(tmp_path):
    with pytest.raises(SystemExit):
        benchmark.main(["--only", "grid_map3", "--out", str(tmp_path)])


@pytest.mark.timeout(900)
def test_small_budget_end_to_end_and_resume(tmp_path, capsys):
    argv = ["--budget", "small", "--seeds", "2", "--workers", "2", "--seed-batch", "2", "--out", str(tmp_path)]
    assert benchmark.main(argv) == 0
    experiments = benchmark.SUITES["paper"]
    n_runs = sum(len(e.variants) for e in experiments) * 2
    results = sorted(tmp_path.glob("runs/*/*/seed_*/result.json"))
    assert len(results) == n_runs
    for path in results:
        result = json.loads(path.read_text())
        assert result["steps"] >= benchmark.SMALL_BUDGET["n_timesteps"]
        assert result["seed_batch"] == 2  # both seeds in one process
        evaluations = np.load(path.parent / "evaluations.npz")
        assert len(evaluations["timesteps"]) == benchmark.N_EVALUATIONS
        team_alone = path.parent / benchmark.TEAM_ALONE / "evaluations.npz"
        assert team_alone.is_file() == result["algo"].startswith("nsr_")  # the NSR learners' teams, router off
        if team_alone.is_file():
            assert np.array_equal(np.load(team_alone)["timesteps"], evaluations["timesteps"])
            routing = np.load(path.parent / benchmark.ROUTING)
            assert np.array_equal(routing["timesteps"], evaluations["timesteps"])
            learning = ~np.isnan(routing["routed_fraction"])  # NaN while the NSR phase runs, then a fraction
            assert learning.any() and not learning[0] and np.all((routing["routed_fraction"][learning] >= 0) & (routing["routed_fraction"][learning] <= 1))
    report = (tmp_path / "report.md").read_text()
    for experiment in experiments:
        assert (tmp_path / "figures" / f"{experiment.name}.png").is_file()
        assert f"({experiment.name})" in report
        for label in experiment.variants:
            assert f"| {label} | 2 |" in report
    rows = [line.strip().strip("|").split("|") for line in report.splitlines() if line.startswith("| nsr_")]
    experiment_rows = [cells for cells in rows if len(cells) == 9]  # the experiment tables' rows, not the time table's
    assert experiment_rows and all(cells[-2].strip() for cells in experiment_rows)  # a team-alone final return each
    # and the routed steps, logged at every evaluation: at 15% of the small budget the NSR phase still runs
    assert all(cells[-1].strip().startswith("NSR phase / ") for cells in experiment_rows)
    for env_id in ("GridWorldMap1-v0", "GridWorldMap2-v0"):  # Figures 5 and 6(b) from the seed-0 NSR-QMIX runs
        assert (tmp_path / "figures" / f"similarity_{env_id}.png").is_file()
        assert (tmp_path / "figures" / f"trajectory_{env_id}.png").is_file()

    capsys.readouterr()
    results[0].unlink()  # as if the suite had been killed during that run
    assert benchmark.main(argv) == 0
    assert f"{n_runs} runs, {n_runs - 1} already finished, 1 to go" in capsys.readouterr().out
    assert results[0].is_file()
    logs = [json.loads(p.read_text()) for p in sorted((tmp_path / "invocations").glob("*.json"))]
    assert [log["finished_runs"] for log in logs] == [n_runs, 1]
    assert logs[0]["code"] == benchmark.code_version()  # the commit its code came from


@pytest.mark.parametrize("nsr_tau", ["lin_3.0", "auto"])
def test_a_tau_schedule_or_auto_through_the_benchmark(tmp_path, nsr_tau):
    argv = ["--only", "grid_map1", "--algos", "nsr_vdn", "--budget", "small", "--seeds", "1", "--workers", "1",
            "-params", f"nsr_tau:{nsr_tau}", "--out", str(tmp_path)]  # fmt: skip
    assert benchmark.main(argv) == 0
    (result,) = tmp_path.glob("runs/grid_map1/nsr_vdn/seed_0/result.json")
    assert json.loads(result.read_text())["overrides"]["nsr_tau"] == nsr_tau


# ------------------------------------------------------------------------------------------------ transfer metrics
def test_transfer_metrics_by_hand():
    from zoo.transfer_metrics import transfer_metrics

    timesteps = np.array([1_000, 2_000, 3_000, 4_000])
    plain = np.array([[0, 2, 4, 6], [0, 2, 4, 8], [0, 4, 6, 10], [0, 0, 0, 0]], dtype=float)
    transfer = np.array([[5, 9, 10, 10], [5, 9, 9, 10], [6, 10, 10, 10], [0, 5, 9, 9]], dtype=float)
    m = transfer_metrics(timesteps, plain, transfer, floor=0.0, best=10.0, threshold=9.0, jump_index=1, final_points=2, reps=500)
    # The IQM of 4 seeds is the mean of the middle two.
    expected = {
        "plain return at the jump point": 2.0,  # [0, 2, 2, 4]
        "return at the jump point": 9.0,  # [5, 9, 9, 10]
        "jump start": 7.0,
        "plain final return": 5.5,  # the last two evaluations: [0, 5, 6, 8]
        "final return": 9.75,  # [9, 9.5, 10, 10]
        "final return difference": 4.25,
        "plain steps to threshold": 4_000.0,  # never reached 9 (or only at the last step): the budget
        "steps to threshold": 2_000.0,  # [2000, 2000, 2000, 3000]
        "time ratio": 2.0,
        "plain area": (0.3 + 1 / 3) / 2,  # trapezoids / 3000 steps: [0, 0.3, 1/3, 0.5]
        "area": (0.85 + 2.65 / 3) / 2,  # [1.85/3, 0.85, 2.65/3, 2.8/3]
        "area ratio": (0.85 + 2.65 / 3) / (0.3 + 1 / 3),
    }
    assert {name: round(e.point, 6) for name, e in m.items()} == {name: round(v, 6) for name, v in expected.items()}
    assert m["plain steps to threshold"].censored and m["time ratio"].censored and not m["steps to threshold"].censored
    assert m["plain steps to threshold"].low == m["plain steps to threshold"].high == 4_000  # every seed the same
    # Each interval lies within what resampling the seeds can give: the jump start, for one, within the largest
    # and smallest differences of a transfer and a plain seed (10 - 0 and 5 - 4).
    assert -4.0 <= m["jump start"].low < m["jump start"].high <= 10.0
    assert 9.0 <= m["final return"].low < m["final return"].high <= 10.0
    assert 2_000 <= m["steps to threshold"].low < m["steps to threshold"].high <= 3_000
    # Plain seed 3 never leaves a random team's level: resamples of it alone have no area, so no area ratio.
    assert str(m["area ratio"]) == "2.74 [n/a]"
    np.random.seed(123)  # the resamples are seeded, whatever numpy's global state: a rerun report is the same
    again = transfer_metrics(timesteps, plain, transfer, 0.0, 10.0, 9.0, 1, final_points=2, reps=500)
    assert {name: str(e) for name, e in again.items()} == {name: str(e) for name, e in m.items()}

    # An NSR learner's final return is its team's alone, when given.
    alone = transfer - 5.0
    m = transfer_metrics(timesteps, plain, transfer, 0.0, 10.0, 9.0, 1, transfer_final=alone, final_points=2, reps=200)
    assert m["final return"].point == pytest.approx(4.75) and m["steps to threshold"].point == 2_000.0


def test_metrics_table_compares_each_transfer_learner_with_its_plain_one():
    three = {"vdn": curves([[-10, -8, -6, -4], [-10, -9, -7, -5], [-10, -6, -5, -4]], "vdn"),
             "nsr_vdn": curves([[-5, -2, 0, 0], [-6, -3, -1, 0], [-4, -2, -1, 0]], "nsr_vdn")}  # fmt: skip
    lines = benchmark.metrics_table(three, floor=-10.0, best=0.0, team_alone={"nsr_vdn": three["nsr_vdn"]}, reps=200)
    assert lines[0].startswith("Transfer metrics (Taylor and Stone)")
    (row,) = [line for line in lines if line.startswith("| nsr_vdn")]
    cells = row.split(" | ")
    assert cells[0] == "| nsr_vdn (team alone)" and cells[1] == "vdn"
    assert cells[2].startswith("5.00 [")  # at 15% of 4,000 steps, the 1,000 point: -5 against -10 (3 seeds: the IQM is the mean)
    # A variant folder without the plain learner is compared with the main suite's.
    lines = benchmark.metrics_table({"nsr_vdn": three["nsr_vdn"]}, -10.0, 0.0, baselines={"vdn": three["vdn"]}, reps=200)
    assert any(line.startswith("| nsr_vdn | vdn |") for line in lines)
    two = {label: Curves(c.timesteps, c.returns[:2], c.results[:2]) for label, c in three.items()}
    assert "fewer than 3 seeds" in "\n".join(benchmark.metrics_table(two, -10.0, 0.0))


def test_the_handover_suite_plans_each_way_of_handing_over(tmp_path):
    jobs = benchmark.plan(benchmark.SUITES["handover"], 1, "full", tmp_path, algos=["nsr_qmix"])
    overrides = {(job.experiment, job.label): job.overrides for job in jobs}
    assert len(jobs) == 57 and {job.algo for job in jobs} == {"nsr_qmix"}
    # Each NSR run starts from the paper's NSR-VFT, on the entry as it was when the suite was measured.
    start = {e.name: e.nsr_start("nsr_qmix") for e in benchmark.SUITES["handover"]}
    assert start["grid_map1"] == {"nsr_tau": 1.0, **benchmark.PAPER_NSR_VFT}
    assert start["pacman"] == {"nsr_bootstrap": "greedy", **benchmark.PAPER_NSR_VFT}
    for experiment in ("grid_map1", "grid_map2", "predator_prey", "pacman"):  # the critic's handover, at the entry's tau
        handover = overrides[experiment, "nsr_qmix_handover_critic_lead"]
        assert handover == {**start[experiment], **benchmark.CRITIC_HANDOVER_LEAD, "n_timesteps": handover["n_timesteps"]}
    # The scale-free candidate: the same keys on every task, the executed bootstrap even where the entry is greedy.
    for experiment in ("grid_map1", "grid_map2", "predator_prey", "pacman"):
        candidate = overrides[experiment, "nsr_qmix_scale_free_q_filter"]
        assert candidate == {**start[experiment], **benchmark.SCALE_FREE_Q_FILTER, "n_timesteps": candidate["n_timesteps"]}
    assert overrides["predator_prey", "nsr_qmix_scale_free_q_filter"]["nsr_bootstrap"] == "executed"
    for experiment in ("grid_map1", "grid_map2", "predator_prey", "pacman"):  # the fenced candidate, with and without the margin
        fenced, bare = overrides[experiment, "nsr_qmix_fence"], overrides[experiment, "nsr_qmix_fence_no_margin"]
        assert fenced == {**start[experiment], **benchmark.SCALE_FREE_FENCE, "n_timesteps": fenced["n_timesteps"]}
        assert fenced["nsr_outlier_fence"] == 3.0 and not fenced["imitation_q_filter"] and bare["imitation_coef"] == 0.0
        assert overrides[experiment, "nsr_qmix_fence_auto_margin"] == {**fenced, "expert_margin": "auto"}
    # Pac-Man's entries as they ship: every NSR key the yaml's, nothing of the entry as it was measured before.
    shipped = load_entry("nsr_qmix", "PacMan-v0")
    pacman_entry = overrides["pacman", "nsr_qmix_pacman_entry"]
    assert {key: pacman_entry[key] for key in benchmark.PACMAN_ENTRY if key in shipped} == {
        key: shipped[key] for key in benchmark.PACMAN_ENTRY if key in shipped}
    assert pacman_entry["nsr_outlier_fence"] is None and pacman_entry["nsr_bootstrap"] == "executed"
    assert overrides["grid_map2", "nsr_qmix_early"] == {**start["grid_map2"], "nsr_patience": 2, "n_timesteps": 200_000}
    assert overrides["grid_map1", "nsr_qmix_early_imitation"]["imitation_coef"] == 1.0
    assert overrides["grid_map1", "nsr_qmix_early_imitation_team_envs"] == {
        **start["grid_map1"], "nsr_patience": 2, "imitation_coef": 1.0, "nsr_team_fraction": 0.5, "n_timesteps": 100_000}
    assert overrides["predator_prey", "nsr_qmix_lin7"] == {**start["predator_prey"], "nsr_tau": "lin_7.0", "n_timesteps": 100_000}
    assert overrides["predator_prey", "nsr_qmix_tau1"] == {**start["predator_prey"], "nsr_tau": 1.0, "n_timesteps": 100_000}
    assert overrides["pacman", "nsr_qmix_lin1_imitation"] == {**start["pacman"], "nsr_tau": "lin_1.0", "imitation_coef": 1.0, "n_timesteps": 100_000}
    assert overrides["pacman", "nsr_qmix_fraction_imitation"]["nsr_routed_fraction"] == "lin_0.9"
    assert overrides["pacman", "nsr_qmix_fraction_imitation_decay"]["imitation_coef"] == "lin_1.0"
    assert overrides["pacman", "nsr_qmix_fraction_imitation_decay_explore"]["exploration_fraction"] == 1.0
    assert overrides["predator_prey", "nsr_qmix_fraction_held_imitation_early"]["nsr_routed_fraction"] == "lin_1.2"
    assert overrides["predator_prey", "nsr_qmix_fraction_held_briefly_imitation_early"]["nsr_routed_fraction"] == "lin_1.1"
    assert overrides["pacman", "nsr_qmix_fraction_held_team_envs_early"] == {
        **start["pacman"], "nsr_tau": "auto", "nsr_routed_fraction": "lin_1.2", "nsr_patience": 2, "nsr_team_fraction": 0.5, "n_timesteps": 100_000}
    held = overrides["pacman", "nsr_qmix_fraction_held_early"]
    assert held["nsr_routed_fraction"] == "lin_1.2" and held["imitation_coef"] == 0.0 and held["nsr_team_fraction"] == 0.0
    with_imitation = overrides["predator_prey", "nsr_qmix_fraction_held_team_envs_imitation_early"]
    assert with_imitation["nsr_team_fraction"] == 0.5 and with_imitation["imitation_coef"] == 1.0
    assert all(Path(job.run_dir).parent.name == job.label for job in jobs)
    early = benchmark.plan(benchmark.SUITES["handover"], 2, "full", tmp_path, labels=["nsr_vdn_fraction_imitation_early"])
    assert [(job.experiment, job.seed) for job in early] == [("predator_prey", 0), ("predator_prey", 1), ("pacman", 0), ("pacman", 1)]
    assert early[0].overrides["nsr_patience"] == 2


def test_an_unknown_label_is_refused(tmp_path):
    with pytest.raises(SystemExit):
        benchmark.main(["--suite", "handover", "--labels", "nsr_qmix_lin9", "--out", str(tmp_path)])


def test_goals_table_judges_each_nsr_learners_team_alone_by_the_yardstick():
    # Evaluations at 1,000 .. 6,000 steps; three identical seeds each, so every interval is a point.
    plain = curves([[0, 0, 0, 10, 10, 10]] * 3, "vdn")
    dvft = curves([[0, 0, 5, 10, 10, 10]] * 3, "dvft_vdn")
    routed = curves([[0, 0, 8, 8, 8, 8]] * 3, "nsr_vdn")
    for result, phase in zip(routed.results, [1_500, 2_000, 1_000]):
        result["nsr_phase_steps"] = phase
    alone = curves([[0, 0, 10, 10, 10, 10]] * 3, "nsr_vdn")
    # The phase of every seed is over after 2,000 steps: the jump start is read at 3,000 (index 2).
    assert benchmark.after_the_nsr_phase(routed) == 2
    experiment = Experiment("x", "Figure 0", "GridWorldMap1-v0", 6_000, 1, speed_goal=1.2)
    lines = benchmark.goals_table(experiment, {"nsr_vdn": routed}, {"nsr_vdn": alone}, floor=0.0,
                                  baselines={"vdn": plain, "dvft_vdn": dvft}, reps=100)  # fmt: skip
    assert "the best final IQM of any learner here 10.00, so the threshold is 9.00" in lines[0]
    (row,) = [line for line in lines if line.startswith("| nsr_vdn ")]
    cells = row.strip("| ").split(" | ")
    # 8 against plain's 0 at 3,000; the team alone's final 10 against the better baseline's 10 (plain and DVFT
    # tie, the first kept); steps to 9: plain 4,000 over the team alone's 3,000.
    assert cells[2] == "met: 8.00 [8.00, 8.00] (at 3,000)"
    assert cells[3] == "met: 0.00 [0.00, 0.00] (against vdn)"
    assert cells[4] == "met: 1.33 [1.33, 1.33]"
    # A learner without a team-alone curve gets no verdict on the team alone.
    lines = benchmark.goals_table(experiment, {"nsr_vdn": routed}, {}, 0.0, {"vdn": plain, "dvft_vdn": dvft}, reps=100)
    assert "no team-alone curve" in lines[-1]


def test_the_held_out_suite_runs_each_learner_as_a_user_gets_it(tmp_path):
    jobs = benchmark.plan(benchmark.SUITES["held_out"], 1, "full", tmp_path)
    overrides = {(job.experiment, job.label): job.overrides for job in jobs}
    assert {job.env_id for job in jobs} == {"Spread-v0", "Spread3-v0"}
    for experiment in ("spread", "spread3"):
        # The yaml `default` entry as it is: nothing of the paper's NSR-VFT on top.
        assert overrides[experiment, "nsr_qmix"] == overrides[experiment, "qmix"] == {"n_timesteps": 100_000}
        assert overrides[experiment, "nsr_qmix_paper"] == {**benchmark.PAPER_TAU_1, "n_timesteps": 100_000}
        assert overrides[experiment, "nsr_qmix_handover_critic_lead"] == {**benchmark.CRITIC_HANDOVER_LEAD, "n_timesteps": 100_000}
        assert overrides[experiment, "nsr_qmix_fence"] == {**benchmark.SCALE_FREE_FENCE, "n_timesteps": 100_000}


def test_a_labels_seeds_run_as_one_seed_batch_and_write_what_runs_alone_write(tmp_path):
    experiments = tuple(e for e in benchmark.SUITES["paper"] if e.name == "grid_map1")
    jobs = benchmark.plan(experiments, 3, "small", tmp_path / "batched", algos=["qmix", "nsr_qmix"])
    batches = benchmark.seed_batches(jobs, 2)
    # Up to two seeds of a label together, in the order of their first seeds.
    assert [[(job.algo, job.seed) for job in batch] for batch in batches] == [
        [("qmix", 0), ("qmix", 1)], [("qmix", 2)], [("nsr_qmix", 0), ("nsr_qmix", 1)], [("nsr_qmix", 2)]]
    results = benchmark.run_batch(batches[0])
    assert [result["seed_batch"] for result in results] == [2, 2]
    alone_dir = tmp_path / "alone"
    alone = benchmark.run_job(benchmark.plan(experiments, 2, "small", alone_dir, algos=["qmix"])[1])
    assert alone["seed_batch"] == 1 and alone["steps"] == results[1]["steps"]
    batched = np.load(Path(batches[0][1].run_dir) / "evaluations.npz")
    by_itself = np.load(alone_dir / "runs" / "grid_map1" / "qmix" / "seed_1" / "evaluations.npz")
    np.testing.assert_array_equal(batched["timesteps"], by_itself["timesteps"])
    np.testing.assert_allclose(batched["results"], by_itself["results"])  # the same seed learns the same
    assert json.loads((Path(batches[0][0].run_dir) / "result.json").read_text())["seed_batch"] == 2


def test_a_seed_batch_killed_mid_run_is_taken_up_where_it_was_saved(tmp_path, monkeypatch):
    # NSR-QMIX, with its team-alone evaluations and routing log: killed right after its third save (600 of 2,000
    # steps, after its NSR phase of 800 began), taken up by the next invocation, it writes what a batch that never
    # stopped writes.
    experiments = tuple(e for e in benchmark.SUITES["paper"] if e.name == "grid_map1")
    straight = benchmark.seed_batches(benchmark.plan(experiments, 2, "small", tmp_path / "straight", algos=["nsr_qmix"]), 2)[0]
    killed = benchmark.seed_batches(benchmark.plan(experiments, 2, "small", tmp_path / "killed", algos=["nsr_qmix"]), 2)[0]
    benchmark.run_batch(straight)
    save = SeedBatch.save

    def save_then_die(batch, path, callbacks=None):
        save(batch, path, callbacks)
        if batch.num_timesteps >= 600:
            raise KeyboardInterrupt("killed")

    monkeypatch.setattr(SeedBatch, "save", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        benchmark.run_batch(killed)
    monkeypatch.setattr(SeedBatch, "save", save)
    assert benchmark.batch_file(killed).is_file() and not (Path(killed[0].run_dir) / "result.json").exists()
    results = benchmark.run_batch(killed)
    assert [result["taken_up_at"] for result in results] == [600, 600] and not benchmark.batch_file(killed).exists()
    for done, went_straight in zip(killed, straight):
        for name in ("evaluations.npz", f"{benchmark.TEAM_ALONE}/evaluations.npz", benchmark.ROUTING):
            resumed, through = (np.load(Path(job.run_dir) / name) for job in (done, went_straight))
            assert sorted(resumed) == sorted(through)
            for key in through:
                np.testing.assert_array_equal(resumed[key], through[key])
        assert json.loads((Path(done.run_dir) / "result.json").read_text())["steps"] == benchmark.SMALL_BUDGET["n_timesteps"]
