"""The measuring tools of ``measure/``: steps to solve, the update's cost, the experts' agreement."""

import json
from pathlib import Path

import numpy as np

from sb3_nsr import VDN


def test_steps_to_solve_of_the_team_alone_evaluates_it_with_its_router_off(monkeypatch):
    from wrappers.info_keys import TEAM
    from measure import steps_to_solve
    from zoo import callbacks

    modes = []
    evaluate = callbacks.TeamAloneEvalCallback._on_step

    def spy(self):
        keep_going = evaluate(self)
        if self.n_calls % self.eval_freq == 0:
            modes.append(self.eval_env.get_attr("mode"))
        return keep_going

    monkeypatch.setattr(callbacks.TeamAloneEvalCallback, "_on_step", spy)
    overrides = {"n_timesteps": 1500, "nsr_steps": 500, "nsr_patience": None, "learning_starts": 100}
    row = steps_to_solve.run("GridWorldMap1-v0", "nsr_vdn", 0, overrides, team_alone=True)
    assert row["evaluated"] == "team alone" and len(modes) == 1500 // 1000 and all(m == [TEAM] for m in modes)
    assert steps_to_solve.evaluated("vdn", team_alone=True) == "as it acts"  # a plain learner is its team already


def test_steps_to_solve_writes_and_resumes(tmp_path, capsys):
    from measure import steps_to_solve

    argv = ["--algos", "vdn", "--seeds", "0", "--workers", "1", "--out", str(tmp_path / "s"), "-params", "n_timesteps:1500"]
    steps_to_solve.main(argv)
    rows = steps_to_solve.read_rows(tmp_path / "s.csv")
    assert [(r["algo"], r["seed"], r["budget"]) for r in rows] == [("vdn", "0", "1500")]
    assert int(rows[0]["steps"]) <= 1500 + 4 and (tmp_path / "s.png").is_file()
    steps_to_solve.main(argv)
    assert "0 runs to go (1 already in" in capsys.readouterr().out


def test_steps_to_solve_trains_seeds_as_one_batch_and_resumes_per_seed(tmp_path, capsys):
    from measure import steps_to_solve

    argv = ["--algos", "vdn", "--seeds", "0", "1", "--workers", "1", "--seed-batch", "2", "--out", str(tmp_path / "s"),
            "-params", "n_timesteps:1500"]  # fmt: skip
    steps_to_solve.main(argv)
    rows = steps_to_solve.read_rows(tmp_path / "s.csv")
    assert [(r["seed"], r["seed_batch"]) for r in rows] == [("0", "2"), ("1", "2")]
    alone = steps_to_solve.run("GridWorldMap1-v0", "vdn", 1, {"n_timesteps": 1500})
    assert (alone["seed_batch"], alone["steps"], alone["solved"]) == (1, int(rows[1]["steps"]), rows[1]["solved"] == "True")
    (tmp_path / "s.csv").write_text("\n".join((tmp_path / "s.csv").read_text().splitlines()[:2]) + "\n")  # seed 1 lost
    steps_to_solve.main(argv)
    assert "1 runs to go (1 already in" in capsys.readouterr().out


def test_steps_to_solve_adds_a_new_column_to_an_old_file(tmp_path):
    from measure import steps_to_solve

    old = tmp_path / "old.csv"
    old.write_text("env,algo,seed,solved,steps,budget,routed_fraction,seconds\nGridWorldMap1-v0,qmix,0,True,9000,200000,nan,20.0\n")
    row = {"env": "GridWorldMap1-v0", "algo": "nsr_qmix", "seed": 0, "solved": True, "steps": 8000, "budget": 200000,
           "routed_fraction": 0.5, "seconds": 10.0, "nsr_phase_steps": 4000}  # fmt: skip
    steps_to_solve.append_row(old, row)
    rows = steps_to_solve.read_rows(old)
    assert [(r["algo"], r["steps"], r["nsr_phase_steps"]) for r in rows] == [("qmix", "9000", ""), ("nsr_qmix", "8000", "4000")]


def test_update_flops_counts_the_update_by_hand():
    from measure.throughput import update_flops

    # Shared agent network 19-8-5 (16 observation floats and a 3-agent one-hot); 3 agents x batch 10 = 30 rows.
    model = VDN("MlpPolicy", "PredatorPrey-v0", learning_starts=20, batch_size=10, policy_kwargs=dict(net_arch=[8]))
    model.learn(30)
    rows, first, last = 30, 19 * 8, 8 * 5
    forward = 3 * (first + last)  # online on o, online (double Q) and target on o'
    backward = 2 * last + first  # no gradient for the observations themselves
    assert update_flops(model) == 2 * rows * (forward + backward)


def test_throughput_probe_times_the_checkout_it_is_given():
    from measure.throughput import ROOT, probe

    measured = probe(ROOT, ["--algo", "qmix", "--env", "GridWorldMap1-v0", "-params", "learning_starts:200"], 600)
    assert Path(measured["checkout"]).is_relative_to(ROOT)
    assert measured["n_updates"] == (600 - 200) // 4 and measured["steps_per_second"] > 0 and measured["update_ms"] > 0


def test_throughput_probe_times_a_seed_batch():
    from measure.throughput import ROOT, probe

    measured = probe(ROOT, ["--algo", "qmix", "--env", "GridWorldMap1-v0", "-params", "learning_starts:200", "--seeds", "2"], 600)
    assert measured["n_updates"] == (600 - 200) // 4 and measured["seconds"] > 0  # each run's updates, made together


def test_throughput_runs_this_checkouts_nsr_learner_with_the_papers_phase():
    from measure.throughput import COMPARISONS, ROOT, probe

    [(probe_args, params)] = [(args, params) for _, args, params, _ in COMPARISONS if "nsr_qmix" in args]
    assert {"nsr_patience:None", "imitation_coef:0.0"} <= set(params)
    # The fixed phase: all 400 steps routed, then an update every 4 env steps once 100 team steps are stored.
    measured = probe(ROOT, [*probe_args, "-params", "nsr_steps:400", "nsr_check_freq:100", "learning_starts:100"], 800, params)
    assert measured["n_updates"] == (800 - 400 - 100) // 4


def test_expert_agreement_counts_the_teams_own_actions_that_were_its_experts():
    from types import SimpleNamespace

    from wrappers.info_keys import EXPERT_Q_EXECUTED, EXPERT_VALUES, ROUTED

    from measure.expert_agreement import ExpertAgreementCallback

    agreement = ExpertAgreementCallback()
    agreement.model = SimpleNamespace(nsr_fitted=True)
    agreement._on_training_start()
    routed_and_done = {ROUTED: np.array([True, False, False]), EXPERT_Q_EXECUTED: np.array([1.0, 2.0, np.nan]),
                       EXPERT_VALUES: np.array([1.0, 2.0, 3.0])}  # fmt: skip
    own = {ROUTED: np.zeros(3, dtype=bool), EXPERT_Q_EXECUTED: np.array([0.5, 3.0, 1.0]), EXPERT_VALUES: np.array([1.0, 3.0, 1.0])}
    agreement.locals = {"infos": [routed_and_done, own]}
    agreement._on_step()
    assert agreement.take() == (4, 3)  # the first env's agent 1, the second's three; all but one at the expert's max
    assert agreement.take() == (0, 0)
    agreement.model = SimpleNamespace(nsr_fitted=False)  # the NSR phase: the experts act, nothing is the team's
    agreement._on_step()
    assert agreement.take() == (0, 0)


def test_expert_agreement_of_a_plain_learner_under_a_router_that_passes_its_actions(tmp_path):
    from measure import expert_agreement

    argv = ["--env", "GridWorldMap1-v0", "--learner", "qmix", "-n", "400", "--out", str(tmp_path),
            "-params", "n_envs:1", "learning_starts:50"]  # fmt: skip
    assert expert_agreement.main(argv) == 0
    rows = np.genfromtxt(tmp_path / "GridWorldMap1-v0" / "qmix" / "seed_0.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(rows["timesteps"], np.arange(20, 401, 20))
    # Two robots a step, fewer only once one is on its goal; about one action in five is its expert's.
    assert ((rows["own_actions"] <= 40) & (rows["own_actions"] > 0)).all() and rows["own_actions"].sum() > 600
    assert 0.05 < rows["expert_agreement"].mean() < 0.6


def test_throughput_tables_are_made_from_the_rounds_by_hand(tmp_path, monkeypatch, capsys):
    from measure import throughput

    rows = [{"title": "QMIX", "measure": "steps_per_second", "baseline": [100, 200, 300], "now": [200, 300, 600]},
            {"title": "updates", "measure": "update_ms", "baseline": [10, 10, 10], "now": [5, 4, 10]}]  # fmt: skip
    record = throughput.Record(tmp_path / "rounds.json")
    record.data.update(kind="baseline", baseline="commit abc", steps=100, rounds=3)
    for row in rows:
        record.add_row(row)
    assert json.loads((tmp_path / "rounds.json").read_text())["rows"] == rows  # written as each row finishes
    monkeypatch.setattr("sys.argv", ["throughput.py", "--table", str(tmp_path / "rounds.json")])
    throughput.main()
    table = capsys.readouterr().out
    # Steps per second: medians 200 and 300, speed-ups new / old 2, 1.5, 2; ms per update: old / new 2, 2.5, 1.
    assert "| QMIX | env steps/s | 200 | 300 | 2.00 (1.50-2.00) |" in table
    assert "| updates | ms per update | 10.00 | 5.00 | 2.00 (1.00-2.50) |" in table
    dqn = {"kind": "dqn", "steps": 100, "rounds": 2, "rows": [
        {"team_id": "T-v0", "source_id": "S-v0", "VDN": [100, 300], "QMIX": [50, 50], "DQN": [100, 200]}]}  # fmt: skip
    assert "| `T-v0` | 200 | 50 | 150 (`S-v0`) | 1.25 (1.00-1.50) | 0.38 (0.25-0.50) |" in throughput.dqn_table(dqn)


def test_same_learning_tells_equal_runs_from_runs_that_differ(tmp_path):
    import shutil

    from measure import same_learning

    # A copy of this checkout is the same code; with one yaml number changed it is not.
    for name in ("sb3_nsr", "wrappers", "zoo", "hyperparams", "measure"):
        shutil.copytree(same_learning.ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    (row,) = same_learning.compare(tmp_path, 400, algos=("qmix",), tasks=("GridWorldMap1-v0",))
    assert row["equal"] and row["largest_difference"] == 0.0 and row["updates"] == [80, 80]
    entry = tmp_path / "hyperparams" / "qmix.yml"
    entry.write_text(entry.read_text().replace("  learning_rate: 1.0e-3\n  gamma: 0.9\n", "  learning_rate: 2.0e-3\n  gamma: 0.9\n", 1))
    (row,) = same_learning.compare(tmp_path, 400, algos=("qmix",), tasks=("GridWorldMap1-v0",))
    assert not row["equal"] and row["largest_difference"] > 0
