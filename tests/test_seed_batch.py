"""K runs of a learner in one process (sb3_nsr.common.seed_batch): each run learns as it would alone."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import EvalCallback, StopTrainingOnMaxEpisodes
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor

import sb3_nsr  # noqa: F401  (registers the ids)
from learners import DVFT_LEARNERS, ENV_ID, TOTAL_STEPS, TRANSFER_LEARNERS, make_env, small_kwargs
from sb3_nsr import DVFTVDN, NSRQMIX, NSRVDN, QMIX, VDN
from sb3_nsr.common.seed_batch import SeedBatch
from sb3_nsr.common.value_decomposition import ValueDecomposition

#: Clipping at a small norm, so that every update clips: each run must be clipped to its own norm.
BATCH_KWARGS = dict(max_grad_norm=0.5, exploration_final_eps=0.2)


def run(model_class: type[ValueDecomposition], seed: int, policy: str = "MlpPolicy", n_envs: int = 2, **overrides) -> ValueDecomposition:
    kwargs = small_kwargs(model_class, seed=seed, **{**BATCH_KWARGS, **overrides})
    return model_class(policy, make_env(model_class, n_envs, seed=seed), **kwargs)


def weights(model: ValueDecomposition) -> th.Tensor:
    return th.cat([p.detach().reshape(-1) for p in model.q_net.parameters()])


def trained_alone(model_class: type[ValueDecomposition], seed: int, **kwargs) -> ValueDecomposition:
    return run(model_class, seed, **kwargs).learn(TOTAL_STEPS)


def load_results_rows(path: Path) -> list[tuple[str, str]]:
    """A Monitor file's episodes as (return, length), its header and times left out."""
    lines = path.read_text().splitlines()[2:]
    return [tuple(line.split(",")[:2]) for line in lines]


def assert_same_weights(batched: ValueDecomposition, alone: ValueDecomposition) -> None:
    # Float tolerance: a batched product sums in another order than K products do. Adam divides each gradient by
    # the root of its second moment, so where a gradient is about 0 that order moves a weight by a fraction of one
    # step (at most the learning rate); a run updated with another run's data or norm differs by many steps.
    assert batched._n_updates == alone._n_updates > 0
    tolerance = dict(rtol=0, atol=0.25 * alone.learning_rate)
    th.testing.assert_close(weights(batched), weights(alone), **tolerance)
    th.testing.assert_close(th.cat([p.detach().reshape(-1) for p in batched.q_net_target.parameters()]),
                            th.cat([p.detach().reshape(-1) for p in alone.q_net_target.parameters()]), **tolerance)  # fmt: skip


@pytest.mark.parametrize(
    "model_class, policy, policy_kwargs",
    [
        (VDN, "MlpPolicy", dict(net_arch=[16])),
        (QMIX, "MlpPolicy", dict(net_arch=[16])),
        (VDN, "MlpPolicy", dict(net_arch=[16, 16], share_parameters=False)),  # the agents' stacked MLPs
        (QMIX, "CnnPolicy", dict(net_arch=[16], share_parameters=False)),  # convolutions, one per agent
    ],
)
def test_a_seeds_updates_in_a_batch_of_five_equal_its_run_alone(model_class, policy, policy_kwargs) -> None:
    batch = SeedBatch([run(model_class, seed, policy, policy_kwargs=policy_kwargs) for seed in range(5)])
    batch.learn(TOTAL_STEPS)
    for seed in (0, 3):
        assert_same_weights(batch.learners[seed], trained_alone(model_class, seed, policy=policy, policy_kwargs=policy_kwargs))


@pytest.mark.parametrize("model_class", TRANSFER_LEARNERS)
def test_a_transfer_learners_seed_in_a_batch_equals_its_run_alone(model_class: type[ValueDecomposition]) -> None:
    # Through each transfer phase (DVFT's pre-training, the NSR phase), then learning under the router; NSR-VFT with
    # the margin (its Q-filter on NSR-VDN) and team envs, whose means are each run's own.
    extra = {} if model_class in DVFT_LEARNERS else dict(imitation_coef=1.0, nsr_team_fraction=0.5)
    if model_class is NSRVDN:
        extra["imitation_q_filter"] = True
    batch = SeedBatch([run(model_class, seed, **extra) for seed in (0, 3, 4)]).learn(TOTAL_STEPS)
    assert_same_weights(batch.learners[1], trained_alone(model_class, 3, **extra))


def test_nsr_phases_that_end_at_different_steps() -> None:
    # Each run's NSR phase ends at its own step, with the distillation of its experts then (an update of its own,
    # through its own optimizer, whose state the batch's optimizer shares); the others go on meanwhile.
    lengths = {0: 100, 1: 160}
    batch = SeedBatch([run(NSRQMIX, seed, nsr_steps=steps, nsr_distil_steps=10) for seed, steps in lengths.items()])
    batch.learn(TOTAL_STEPS)
    assert [learner.nsr_phase_steps for learner in batch.learners] == list(lengths.values())
    for seed, steps in lengths.items():
        assert_same_weights(batch.learners[seed], trained_alone(NSRQMIX, seed, nsr_steps=steps, nsr_distil_steps=10))


def test_a_seeds_run_is_the_same_whichever_seeds_share_its_batch() -> None:
    first = SeedBatch([run(QMIX, 7), run(QMIX, 1)]).learn(TOTAL_STEPS)
    second = SeedBatch([run(QMIX, 2), run(QMIX, 5), run(QMIX, 7)]).learn(TOTAL_STEPS)
    by_itself = SeedBatch([run(QMIX, 7)]).learn(TOTAL_STEPS)
    assert_same_weights(first.learners[0], second.learners[2])
    assert_same_weights(by_itself.learners[0], second.learners[2])


def test_runs_that_start_learning_at_different_steps() -> None:
    # A run before its learning_starts gets no update (its rows are left out of the step, Adam's too), as alone; the
    # NSR phase of a transfer learner ends at a step of each run's own in the same way.
    # Two of three due: the batch's update, the third run's rows filled and left out; then all three.
    starts = {0: 50, 1: 50, 2: 200}
    batch = SeedBatch([run(VDN, seed, learning_starts=start) for seed, start in starts.items()]).learn(TOTAL_STEPS)
    assert batch.fewest_batched == 2 and batch.learners[0]._n_updates > batch.learners[2]._n_updates
    for seed, start in starts.items():
        assert_same_weights(batch.learners[seed], trained_alone(VDN, seed, learning_starts=start))


def test_a_run_stopped_by_its_callback_leaves_the_others_running() -> None:
    batch = SeedBatch([run(VDN, 0, n_envs=1), run(VDN, 1, n_envs=1)])
    batch.learn(TOTAL_STEPS, callback=[StopTrainingOnMaxEpisodes(max_episodes=1), None])
    stopped, going_on = batch.learners
    assert stopped.num_timesteps < TOTAL_STEPS <= going_on.num_timesteps
    assert_same_weights(going_on, trained_alone(VDN, 1, n_envs=1))


def test_every_seeds_zip_loads_as_a_single_model_and_acts_as_in_the_batch(tmp_path: Path) -> None:
    batch = SeedBatch([run(QMIX, seed) for seed in range(3)]).learn(TOTAL_STEPS)
    env = gym.make(ENV_ID, random_starts=True)
    observations = [env.reset(seed=seed)[0] for seed in range(20)]
    obs = {key: np.stack([o[key] for o in observations]) for key in observations[0]}
    for seed, learner in enumerate(batch.learners):
        learner.save(tmp_path / f"seed_{seed}")
        loaded = QMIX.load(tmp_path / f"seed_{seed}")
        th.testing.assert_close(weights(loaded), weights(learner), rtol=0, atol=0)
        np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], learner.predict(obs, deterministic=True)[0])
        saved_state = loaded.policy.optimizer.state_dict()["state"][0]
        live_state = batch.optimizer.state[batch.learners[seed].policy.flat_parameters.flat]
        assert saved_state["step"] == live_state["step"] > 0  # the run's own Adam, saved with it
        th.testing.assert_close(saved_state["exp_avg"], live_state["exp_avg"])
    # Loaded alone, a run goes on learning as an ordinary model.
    loaded.set_env(make_env(QMIX, 2, seed=2))
    loaded.learn(100)


def test_a_seed_batch_says_what_differs() -> None:
    with pytest.raises(ValueError, match="batch_size"):
        SeedBatch([run(QMIX, 0), run(QMIX, 1, batch_size=32)])
    with pytest.raises(ValueError, match="class"):
        SeedBatch([run(QMIX, 0), run(VDN, 1)])
    with pytest.raises(ValueError, match="expert_margin"):
        SeedBatch([run(NSRQMIX, 0), run(NSRQMIX, 1, expert_margin=0.8)])
    with pytest.raises(ValueError, match="one callback per run"):
        SeedBatch([run(QMIX, 0), run(QMIX, 1)]).learn(10, callback=[None])


@pytest.mark.parametrize("model_class, phase_steps", [(QMIX, None), (NSRQMIX, 100), (NSRQMIX, 200), (DVFTVDN, 200)])
def test_a_batch_saved_mid_run_and_loaded_goes_on_as_one_that_ran_straight_through(tmp_path: Path, model_class, phase_steps) -> None:
    # Saved at step 152, after the transfer phase (100 steps) or inside it (200: DVFT's pre-training, the NSR phase),
    # with episodes under way and the runs' Monitor files open; NSR-QMIX with team envs, whose episodes the learner
    # hands out, and its margin; QMIX with a replay buffer that has wrapped round (60 rows an env, 76 steps).
    save_at = 152
    extra = dict(buffer_size=120)
    if model_class is NSRQMIX:
        extra = dict(nsr_steps=phase_steps, nsr_team_fraction=0.5, imitation_coef=1.0)
    elif model_class is DVFTVDN:
        extra = dict(pretrain_steps=phase_steps)

    def batch(folder: Path) -> tuple[SeedBatch, list[EvalCallback]]:
        runs, callbacks = [], []
        for seed in (0, 1):
            env = make_env(model_class, 2, seed=seed)
            env.envs = [Monitor(e, str(folder / f"{seed}_{i}")) for i, e in enumerate(env.envs)]
            runs.append(model_class("MlpPolicy", env, **small_kwargs(model_class, seed=seed, **{**BATCH_KWARGS, **extra})))
            eval_env = make_vec_env(ENV_ID, 1, seed=100 + seed, env_kwargs=dict(random_starts=True))
            callbacks.append(EvalCallback(eval_env, n_eval_episodes=2, eval_freq=20, log_path=str(folder / str(seed)), verbose=0))
        return SeedBatch(runs), callbacks

    straight, callbacks = batch(tmp_path / "straight")
    straight.learn(TOTAL_STEPS, callback=callbacks)
    # Saved at save_at steps of a run that learns TOTAL_STEPS (whose schedules are fractions of them); then, as if
    # killed there, loaded from the file with its callbacks and run to the end.
    saved, callbacks = batch(tmp_path / "resumed")
    saved.learn(TOTAL_STEPS, callback=callbacks, save_path=tmp_path / "batch.pt", save_freq=save_at)
    resumed = SeedBatch.load(tmp_path / "batch.pt")
    assert resumed.num_timesteps == save_at and resumed.callbacks[1].n_calls == save_at // 2
    resumed.learn(TOTAL_STEPS - resumed.num_timesteps, callback=resumed.callbacks, reset_num_timesteps=False)
    for went_on, straight_through in zip(resumed.learners, straight.learners):
        assert went_on.num_timesteps == straight_through.num_timesteps and went_on._n_updates == straight_through._n_updates > 0
        th.testing.assert_close(weights(went_on), weights(straight_through), rtol=0, atol=0)
        np.testing.assert_array_equal(went_on.replay_buffer.actions, straight_through.replay_buffer.actions)
    for seed in ("0", "1"):  # the whole curve, the evaluations before the save included
        curves = [np.load(tmp_path / run / seed / "evaluations.npz") for run in ("straight", "resumed")]
        assert len(curves[0]["timesteps"]) == TOTAL_STEPS // 2 // 20
        for key in ("timesteps", "results", "ep_lengths"):
            np.testing.assert_array_equal(curves[0][key], curves[1][key])
    for name in ("0_0", "1_1"):  # every episode in the resumed run's file, the ones before the save included
        episodes = [load_results_rows(tmp_path / run / f"{name}.monitor.csv") for run in ("straight", "resumed")]
        assert episodes[0] == episodes[1] and len(episodes[0]) > 0
