"""Every team learner through the same save / load round trips: parameters, predictions, envs, replay buffers,
and the state of the transfer phases (the NSR model and its routing, DVFT's pre-training)."""

from __future__ import annotations

from copy import deepcopy
from functools import cache
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback

import sb3_nsr  # noqa: F401  (registers the ids)
from learners import (
    DVFT_LEARNERS,
    ENV_ID,
    LEARNING_MODE,
    MODEL_LIST,
    NSR_LEARNERS,
    TOTAL_STEPS,
    TRANSFER_LEARNERS,
    make_env,
    small_kwargs,
)  # fmt: skip
from sb3_nsr import NSRVDN, QMIX, VDN
from sb3_nsr.common.buffers import SeededDictReplayBuffer
from sb3_nsr.common.value_decomposition import ValueDecomposition
from sb3_nsr.transfer.buffers import ExpertQDictReplayBuffer, RoutedDictReplayBuffer

#: Constructor arguments away from their defaults, per learner: all must come back from a saved model.
SAVED_ARGUMENTS: dict[type, dict[str, Any]] = {
    model_class: dict(
        gamma=0.9, double_q=False, loss="huber", max_grad_norm=5.0, exploration_final_eps=0.2,
        **(dict(pretrain_steps=150, alpha=0.3, pretrain_epsilon=0.25) if model_class in DVFT_LEARNERS else {}),
        **(dict(nsr_steps=150, nsr_tau=2.5, n_step=2, delta=0.6, nsr_target="literal", routing_rule="per_agent",
                nsr_kwargs=dict(net_arch=[8], n_epochs=3), nsr_reset_options=dict(random_starts=True),
                nsr_bootstrap="greedy", imitation_coef=0.5, expert_margin=0.6) if model_class in NSR_LEARNERS else {}),
    )  # fmt: skip
    for model_class in MODEL_LIST
}
BUFFER_ARRAYS = {"observations.obs", "observations.state", "next_observations.obs", "next_observations.state", "actions",
                 "rewards", "dones", "timeouts"}  # fmt: skip
BUFFER_CASES = [
    *(pytest.param(model_class, {}, SeededDictReplayBuffer, set(), id=model_class.__name__) for model_class in [VDN, QMIX]),
    *(pytest.param(model_class, {}, ExpertQDictReplayBuffer, {"expert_q_values"}, id=model_class.__name__)
      for model_class in DVFT_LEARNERS),
    # The paper's NSR-VFT (greedy target, no imitation) needs nothing of the routing stored.
    *(pytest.param(model_class, dict(nsr_bootstrap="greedy", imitation_coef=0.0), SeededDictReplayBuffer, set(), id=f"{model_class.__name__}-paper")
      for model_class in NSR_LEARNERS),
    *(pytest.param(model_class, {}, RoutedDictReplayBuffer, {"routed", "next_routed", "next_expert_actions", "expert_leads"}, id=model_class.__name__)
      for model_class in NSR_LEARNERS),
]  # fmt: skip


def trained_model(model_class: type[ValueDecomposition], **overrides: Any) -> ValueDecomposition:
    model = model_class("MlpPolicy", make_env(model_class), **small_kwargs(model_class, **overrides))
    return model.learn(TOTAL_STEPS)


@cache
def resets(n: int = 10) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """A batch of joint observations from random starts, and the agents' local views there."""
    env = gym.make(ENV_ID, random_starts=True)
    observations, infos = zip(*(env.reset(seed=seed) for seed in range(n)))
    batch = {key: np.stack([obs[key] for obs in observations]) for key in observations[0]}
    return batch, np.stack([info["local_obs"] for info in infos])


def greedy_actions(model: ValueDecomposition) -> np.ndarray:
    return model.predict(resets()[0], deterministic=True)[0]


def assert_same_state(expected: Any, actual: Any) -> None:
    """Equal nested state dicts: tensors element by element, everything else by value."""
    if isinstance(expected, th.Tensor):
        assert isinstance(actual, th.Tensor) and expected.shape == actual.shape and th.equal(expected, actual)
    elif isinstance(expected, dict):
        assert expected.keys() == actual.keys()
        for key in expected:
            assert_same_state(expected[key], actual[key])
    elif isinstance(expected, (list, tuple)):
        assert len(expected) == len(actual)
        for a, b in zip(expected, actual):
            assert_same_state(a, b)
    else:
        assert expected == actual


def stored_arrays(buffer: ReplayBuffer) -> dict[str, np.ndarray]:
    arrays = {}
    for name, value in vars(buffer).items():
        if isinstance(value, np.ndarray):
            arrays[name] = value
        elif isinstance(value, dict):
            arrays.update({f"{name}.{key}": array for key, array in value.items() if isinstance(array, np.ndarray)})
    return arrays


class RouterRecorder(BaseCallback):
    """The learner's phase, and the router's mode and expert probability, at every env step."""

    def __init__(self) -> None:
        super().__init__()
        self.steps: list[tuple[str | None, str, float]] = []

    def _on_step(self) -> bool:
        env = self.model.get_env()
        self.steps.append((self.model._current_phase, env.get_attr("mode")[0], env.get_attr("expert_probability")[0]))
        return True


def greedy_routed_episode(model: ValueDecomposition) -> dict[str, np.ndarray]:
    """One episode of the team's greedy actions on a fresh routed env that the model configured."""
    env = make_env(type(model))
    model.configure_router(env)
    obs, steps, done = env.reset(), [], False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, _, dones, infos = env.step(action)
        steps.append(infos[0])
        done = dones[0]
    return {key: np.array([info[key] for info in steps]) for key in ("executed_action", "routed", "nsr_distance")}


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_save_load_keeps_parameters_and_predictions(tmp_path: Path, model_class: type[ValueDecomposition]) -> None:
    model = trained_model(model_class)
    model.save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip")
    assert_same_state(model.get_parameters(), loaded.get_parameters())
    np.testing.assert_array_equal(greedy_actions(loaded), greedy_actions(model))
    assert (loaded.num_timesteps, loaded._n_updates) == (model.num_timesteps, model._n_updates)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_constructor_arguments_survive_save_load(tmp_path: Path, model_class: type[ValueDecomposition]) -> None:
    arguments = SAVED_ARGUMENTS[model_class]
    model_class("MlpPolicy", make_env(model_class), **small_kwargs(model_class, **arguments)).save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip")
    assert {name: getattr(loaded, name) for name in arguments} == arguments


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_set_parameters_from_another_model_gives_its_predictions(model_class: type[ValueDecomposition]) -> None:
    model = trained_model(model_class)
    other = model_class("MlpPolicy", make_env(model_class), **small_kwargs(model_class, seed=1))
    assert not np.array_equal(greedy_actions(other), greedy_actions(model))
    other.set_parameters(model.get_parameters(), exact_match=True)
    assert_same_state(model.get_parameters(), other.get_parameters())
    np.testing.assert_array_equal(greedy_actions(other), greedy_actions(model))


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_set_parameters_exact_match_rejects_missing_and_unknown_parameters(model_class: type[ValueDecomposition]) -> None:
    model = model_class("MlpPolicy", make_env(model_class), **small_kwargs(model_class))
    params = deepcopy(model.get_parameters())
    for name in params:
        with pytest.raises(ValueError, match="Names of parameters do not match"):
            model.set_parameters({key: value for key, value in params.items() if key != name}, exact_match=True)
    with pytest.raises(RuntimeError, match="Missing key"):
        model.set_parameters({**params, "policy": dict(list(params["policy"].items())[:-1])}, exact_match=True)
    for exact_match in (True, False):
        with pytest.raises(ValueError, match="invalid object name"):
            model.set_parameters({**params, "not_a_module": {}}, exact_match=exact_match)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_load_with_env_then_set_env_continues_learning(tmp_path: Path, model_class: type[ValueDecomposition]) -> None:
    model = trained_model(model_class)
    model.save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip", env=make_env(model_class, n_envs=2))
    new_env = make_env(model_class, n_envs=2, seed=1)
    loaded.set_env(new_env)
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.get_env() is new_env
    assert TOTAL_STEPS + 100 <= loaded.num_timesteps < TOTAL_STEPS + 100 + 2 * loaded.train_freq.frequency
    assert loaded.replay_buffer.size() * 2 == loaded.num_timesteps - TOTAL_STEPS
    assert loaded._n_updates > model._n_updates
    if model_class in TRANSFER_LEARNERS:
        assert loaded._current_phase == "learn" and new_env.get_attr("mode") == [LEARNING_MODE[model_class]] * 2


@pytest.mark.parametrize(("model_class", "overrides", "buffer_class", "extra_arrays"), BUFFER_CASES)
def test_replay_buffer_round_trip(
    tmp_path: Path,
    model_class: type[ValueDecomposition],
    overrides: dict[str, Any],
    buffer_class: type[ReplayBuffer],
    extra_arrays: set[str],
) -> None:
    model = trained_model(model_class, **overrides)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    other = model_class("MlpPolicy", make_env(model_class), **small_kwargs(model_class, **overrides))
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    assert type(model.replay_buffer) is type(other.replay_buffer) is buffer_class
    assert other.replay_buffer.rng is other.np_random  # the loaded buffer samples from the learner's own stream
    assert other.replay_buffer.size() == model.replay_buffer.size() > 0
    expected, loaded = stored_arrays(model.replay_buffer), stored_arrays(other.replay_buffer)
    assert expected.keys() == loaded.keys() == BUFFER_ARRAYS | extra_arrays
    for name, array in expected.items():
        np.testing.assert_array_equal(loaded[name], array, err_msg=name)
    assert type(other.replay_buffer.sample(8)) is type(model.replay_buffer.sample(8))


@pytest.mark.parametrize("model_class", NSR_LEARNERS)
def test_nsr_model_survives_save_load(tmp_path: Path, model_class: type[ValueDecomposition]) -> None:
    model = trained_model(model_class)
    assert model.nsr_fitted
    model.save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip")
    assert loaded.nsr_fitted is True
    views = resets()[1]
    with th.no_grad():
        np.testing.assert_array_equal(loaded.nsr_model(th.as_tensor(views)).numpy(), model.nsr_model(th.as_tensor(views)).numpy())
    for i, (network, loaded_network) in enumerate(zip(model.nsr_model.numpy_networks(), loaded.nsr_model.numpy_networks())):
        np.testing.assert_array_equal(loaded_network(views[:, i]), network(views[:, i]))


@pytest.mark.parametrize("model_class", NSR_LEARNERS)
def test_loaded_nsr_model_routes_the_same(tmp_path: Path, model_class: type[ValueDecomposition]) -> None:
    model = trained_model(model_class)
    model.nsr_tau = float(np.median(np.nanmax(greedy_routed_episode(model)["nsr_distance"], axis=1)))
    episode = greedy_routed_episode(model)
    assert 0 < episode["routed"].mean() < 1
    model.save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip")
    loaded_episode = greedy_routed_episode(loaded)
    for key, value in episode.items():
        np.testing.assert_array_equal(loaded_episode[key], value, err_msg=key)


@pytest.mark.parametrize("model_class", NSR_LEARNERS)
def test_routing_statistics_survive_save_load(tmp_path: Path, model_class: type[ValueDecomposition]) -> None:
    model = trained_model(model_class, nsr_tau=1e9)
    assert model.routed_fraction > 0.9  # all but the steps of a robot already on its goal
    model.save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip")
    assert (loaded.routed_agent_steps, loaded.learning_agent_steps) == (model.routed_agent_steps, model.learning_agent_steps)
    assert loaded.routed_fraction == model.routed_fraction


@pytest.mark.parametrize("model_class", NSR_LEARNERS)
def test_nsr_episodes_collected_before_a_save_are_fitted_after_load(tmp_path: Path, model_class: type[ValueDecomposition]) -> None:
    model = model_class("MlpPolicy", make_env(model_class), **small_kwargs(model_class))
    model.learn(60)
    assert not model.nsr_fitted and model.nsr_phase.collector.n_episodes > 0
    model.save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip", env=make_env(model_class))
    assert loaded.nsr_fitted is False
    assert loaded.nsr_phase.collector.n_episodes == model.nsr_phase.collector.n_episodes
    loaded.learn(TOTAL_STEPS - 60, reset_num_timesteps=False)
    assert loaded.nsr_fitted and loaded._current_phase == "learn"


@pytest.mark.parametrize("model_class", DVFT_LEARNERS)
def test_dvft_pretraining_resumes_after_load(tmp_path: Path, model_class: type[ValueDecomposition]) -> None:
    kwargs = small_kwargs(model_class, pretrain_steps=200, pretrain_epsilon=0.25, alpha=0.3)
    model = model_class("MlpPolicy", make_env(model_class), **kwargs)
    model.learn(100)
    model.save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip", env=make_env(model_class))
    recorder = RouterRecorder()
    loaded.learn(200, reset_num_timesteps=False, callback=recorder)
    assert recorder.steps[:100] == [("pretrain", "experts", 0.75)] * 100
    assert {(phase, mode) for phase, mode, _ in recorder.steps[100:]} == {("learn", "team")}
    assert loaded.num_timesteps == 300 and loaded._n_updates > model._n_updates


def test_a_routed_buffer_saved_before_the_routed_flags_loads(tmp_path: Path) -> None:
    model = trained_model(NSRVDN)
    del model.replay_buffer.routed  # as pickled before the buffer kept which agents were routed
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    other = NSRVDN("MlpPolicy", make_env(NSRVDN), **small_kwargs(NSRVDN))
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    assert not other.replay_buffer.routed.any() and other.replay_buffer.routed.shape == other.replay_buffer.next_routed.shape
    assert other.replay_buffer.sample(8).routed.sum() == 0


def test_a_model_saved_mid_phase_before_the_nsr_phase_was_one_object_goes_on(tmp_path: Path) -> None:
    # NSR-VDN on GridWorldMap1-v0, 300 steps into an NSR phase with checks every 100 steps (nsr_patience 50),
    # saved by the code before NSRPhase: its collector and checks were attributes of the learner.
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_nsr.transfer import expert_router

    env = make_vec_env("GridWorldMap1-v0", n_envs=1, seed=0, wrapper_class=expert_router)
    loaded = NSRVDN.load(Path(__file__).parent / "data" / "nsr_vdn_map1_saved_mid_phase_before_nsr_phase.zip", env=env)
    assert (loaded.nsr_phase.n_episodes, loaded.nsr_check_steps, loaded.nsr_phase_end) == (18, [100, 200, 300], None)
    assert len(loaded.nsr_holdout_losses) == 3 and not loaded.nsr_fitted
    assert not {"_nsr_collector", "nsr_check_steps", "nsr_holdout_losses", "nsr_phase_end"} & set(vars(loaded))
    loaded.learn(200, reset_num_timesteps=False)
    assert loaded.nsr_check_steps == [100, 200, 300, 400, 500] and loaded.nsr_phase.n_episodes > 18
    loaded.save(tmp_path / "model.zip")
    again = NSRVDN.load(tmp_path / "model.zip", env=env)
    assert again.nsr_check_steps == loaded.nsr_check_steps and again.nsr_phase.n_episodes == loaded.nsr_phase.n_episodes
