"""Every team learner through the same tiny runs: its transfer phases, then plain learning, one and two envs."""

from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

import sb3_nsr  # noqa: F401  (registers the ids)
from learners import (
    ENV_ID,
    LEARNING_MODE,
    MODEL_LIST,
    NSR_LEARNERS,
    PHASE_STEPS,
    TOTAL_STEPS,
    TRANSFER_LEARNERS,
    make_env,
    small_kwargs,
)  # fmt: skip
from sb3_nsr import DVFTQMIX, DVFTVDN, NSRQMIX, NSRVDN
from sb3_nsr.common.torch_layers import SmallCNN
from sb3_nsr.common.value_decomposition import ValueDecomposition
from wrappers import NSRRouter

N_AGENTS = 2
#: The transfer phase each transfer learner starts in.
FIRST_PHASE = {DVFTVDN: "pretrain", DVFTQMIX: "pretrain", NSRVDN: "nsr", NSRQMIX: "nsr"}


def observation_batch(n: int = 10) -> dict[str, np.ndarray]:
    env = gym.make(ENV_ID, random_starts=True)
    observations = [env.reset(seed=seed)[0] for seed in range(n)]
    return {key: np.stack([obs[key] for obs in observations]) for key in observations[0]}


def assert_valid_joint_actions(model: ValueDecomposition, actions: np.ndarray, n: int) -> None:
    assert actions.shape == (n, N_AGENTS)
    assert all(model.action_space.contains(action) for action in actions)


class PhaseRecorder(BaseCallback):
    """The learner's phase and update count after every env step."""

    def __init__(self) -> None:
        super().__init__()
        self.steps: list[tuple[str | None, int]] = []

    def _on_step(self) -> bool:
        self.steps.append((getattr(self.model, "_current_phase", None), self.model._n_updates))
        return True


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize("policy", ["MlpPolicy", "CnnPolicy"])
@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_learn_reaches_its_budget_and_trains(model_class: type[ValueDecomposition], policy: str, n_envs: int) -> None:
    model = model_class(policy, make_env(model_class, n_envs), **small_kwargs(model_class))
    model.learn(TOTAL_STEPS)
    assert TOTAL_STEPS <= model.num_timesteps < TOTAL_STEPS + model.train_freq.frequency * n_envs
    assert model._n_updates > 0
    actions, _ = model.predict(model.get_env().reset(), deterministic=True)
    assert_valid_joint_actions(model, actions, n_envs)


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize("model_class", TRANSFER_LEARNERS)
def test_transfer_phase_hands_over_to_plain_learning(model_class: type[ValueDecomposition], n_envs: int) -> None:
    recorder = PhaseRecorder()
    model = model_class("MlpPolicy", make_env(model_class, n_envs), **small_kwargs(model_class))
    model.learn(TOTAL_STEPS, callback=recorder)
    phases = [phase for phase, _ in recorder.steps]
    switch = phases.index("learn")
    assert set(phases[:switch]) == {FIRST_PHASE[model_class]} and set(phases[switch:]) == {"learn"}
    assert switch * n_envs == PHASE_STEPS
    assert recorder.steps[-1][1] > recorder.steps[switch][1]
    assert model.get_env().get_attr("mode") == [LEARNING_MODE[model_class]] * n_envs


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize("model_class", NSR_LEARNERS)
def test_nsr_learners_fit_then_route_and_store_the_routed_steps(model_class: type[ValueDecomposition], n_envs: int) -> None:
    model = model_class("MlpPolicy", make_env(model_class, n_envs), **small_kwargs(model_class))
    model.learn(TOTAL_STEPS)
    assert model.nsr_fitted
    assert model.get_env().get_attr("tau") == [model.nsr_tau] * n_envs
    assert model.replay_buffer.size() * n_envs == model.num_timesteps - PHASE_STEPS
    assert model.learning_agent_steps == N_AGENTS * (model.num_timesteps - PHASE_STEPS)
    assert 0.0 <= model.routed_fraction <= 1.0


@pytest.mark.parametrize("make_source", [lambda: ENV_ID, lambda: gym.make(ENV_ID)], ids=["id", "gymnasium"])
@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_learn_from_an_env_id_or_a_gymnasium_env(model_class: type[ValueDecomposition], make_source: Callable[[], Any]) -> None:
    model = model_class("MlpPolicy", make_source(), **small_kwargs(model_class))
    model.learn(TOTAL_STEPS)
    assert model.num_timesteps == TOTAL_STEPS
    assert model.get_env().env_is_wrapped(NSRRouter) == [model_class in TRANSFER_LEARNERS]


@pytest.mark.parametrize(
    ("policy", "policy_kwargs"),
    [("CnnPolicy", {}), ("MlpPolicy", dict(features_extractor_class=SmallCNN))],
    ids=["CnnPolicy", "MlpPolicy-SmallCNN"],
)
@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_image_policies_read_every_view_with_small_cnn(
    model_class: type[ValueDecomposition], policy: str, policy_kwargs: dict[str, Any]
) -> None:
    model = model_class(policy, make_env(model_class), **small_kwargs(model_class, policy_kwargs=dict(net_arch=[16], **policy_kwargs)))
    extractors = [*model.q_net.agents.extractors, *model.q_net_target.agents.extractors]
    if model_class in NSR_LEARNERS:
        extractors += [network["features_extractor"] for network in model.nsr_model.networks]
    assert extractors and all(isinstance(extractor, SmallCNN) for extractor in extractors)


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_predict_gives_one_valid_joint_action_per_observation(model_class: type[ValueDecomposition]) -> None:
    model = model_class("MlpPolicy", make_env(model_class), **small_kwargs(model_class))
    batch = observation_batch()
    greedy, _ = model.predict(batch, deterministic=True)
    assert_valid_joint_actions(model, greedy, 10)
    single, _ = model.predict({key: value[3] for key, value in batch.items()}, deterministic=True)
    np.testing.assert_array_equal(single, greedy[3])
    model.exploration_rate = 1.0
    exploring, _ = model.predict(batch, deterministic=False)
    assert_valid_joint_actions(model, exploring, 10)
    assert not np.array_equal(exploring, greedy)


class GlobalGeneratorDraws(BaseCallback):
    """Draws from numpy's and torch's global generators at every env step, as another run in the process would."""

    def _on_step(self) -> bool:
        np.random.rand(3)
        th.rand(3)
        return True


@pytest.mark.parametrize("model_class", MODEL_LIST)
def test_a_run_draws_only_from_its_own_streams(model_class: type[ValueDecomposition]) -> None:
    # Issue 32's seed batch needs each seed's run to be its own: the same seed learns the same, whatever else draws
    # from the global generators meanwhile. Exploration stays on (a final epsilon of 0.5) to draw at every step.
    def trained(callback: BaseCallback | None) -> th.Tensor:
        model = model_class("MlpPolicy", make_env(model_class), **small_kwargs(model_class, exploration_final_eps=0.5))
        model.learn(TOTAL_STEPS, callback=callback)
        return model.policy.flat_parameters.flat.detach().clone()

    assert th.equal(trained(None), trained(GlobalGeneratorDraws()))
