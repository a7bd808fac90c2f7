"""Unit tests of zoo.hyperparams: safe reading of policy_kwargs strings, lin_ schedules, typing of -params."""

import inspect

import gymnasium as gym
import optuna
import pytest
import torch as th
import yaml
from stable_baselines3 import DQN
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import LinearSchedule
from torch import nn

import sb3_nsr  # noqa: F401
from sb3_nsr import QMIX, VDN
from sb3_nsr.common.torch_layers import SmallCNN
from zoo import hyperparams as hp
from zoo.hyperparams import UsageError
from zoo.registry import ALGOS
from zoo.runs import shipped_run


@pytest.mark.parametrize(
    "text, expected",
    [
        ("dict(net_arch=[64, 64], activation_fn=nn.ReLU)", {"net_arch": [64, 64], "activation_fn": nn.ReLU}),
        ("dict(net_arch=[64], share_parameters=False)", {"net_arch": [64], "share_parameters": False}),
        ("dict(mixer_kwargs=dict(embed_dim=16, hypernet_layers=2))", {"mixer_kwargs": {"embed_dim": 16, "hypernet_layers": 2}}),
        ("dict(features_extractor_class=SmallCNN, features_extractor_kwargs=dict(n_filters=(8, 16)))",
         {"features_extractor_class": SmallCNN, "features_extractor_kwargs": {"n_filters": (8, 16)}}),
        ("dict(optimizer_class=th.optim.RMSprop, optimizer_kwargs=dict(eps=1e-5, alpha=-0.5))",
         {"optimizer_class": th.optim.RMSprop, "optimizer_kwargs": {"eps": 1e-5, "alpha": -0.5}}),
        ("{'net_arch': [32], 'normalize_images': True, 'x': None, 'y': 'text'}",
         {"net_arch": [32], "normalize_images": True, "x": None, "y": "text"}),
        ("dict(features_extractor_class=FlattenExtractor)", {"features_extractor_class": FlattenExtractor}),
    ],
)
def test_policy_kwargs_allowed(text, expected):
    assert hp.parse_policy_kwargs(text) == expected
    # and back: what the optimizer prints in a yaml entry parses to the same value
    assert hp.parse_policy_kwargs(hp.format_value(expected)) == expected


@pytest.mark.parametrize("name", sorted(hp.ALLOWED_NAMES))
def test_every_allowed_name(name):
    assert hp.parse_value(name) is hp.ALLOWED_NAMES[name]


@pytest.mark.parametrize(
    "text, offending",
    [
        ("dict(activation_fn=os.system)", "os.system"),
        ("__import__('os').system('echo hi')", "__import__('os').system('echo hi')"),
        ("dict(net_arch=[64], activation_fn=nn.Module)", "nn.Module"),
        ("dict(activation_fn=nn.ReLU())", "nn.ReLU()"),
        ("dict(**other)", "dict(**other)"),
        ("dict([('a', 1)])", "dict([('a', 1)])"),
        ("dict(net_arch=[64 + 64])", "64 + 64"),
        ("dict(f=lambda: 0)", "lambda: 0"),
        ("dict(x=[i for i in range(3)])", "[i for i in range(3)]"),
        ("dict(x=open('/etc/passwd'))", "open('/etc/passwd')"),
        ("dict(x=th.load)", "th.load"),
        ("dict(x=th.optim.Adam.__init__)", "th.optim.Adam.__init__"),
    ],
)
def test_policy_kwargs_refused(text, offending):
    with pytest.raises(UsageError) as info:
        hp.parse_policy_kwargs(text)
    assert offending in str(info.value)


def test_policy_kwargs_other_forms():
    assert hp.parse_policy_kwargs({"net_arch": [8]}) == {"net_arch": [8]}  # yaml mapping as is
    assert hp.parse_policy_kwargs(None) == {}
    with pytest.raises(UsageError, match="cannot parse"):
        hp.parse_policy_kwargs("dict(net_arch=[64")
    with pytest.raises(UsageError, match="mapping"):
        hp.parse_policy_kwargs("[64, 64]")


def test_cli_values():
    assert hp.parse_cli_value("1") == 1
    assert hp.parse_cli_value("1e-3") == 1e-3
    assert hp.parse_cli_value("[4, 'step']") == [4, "step"]
    assert hp.parse_cli_value("False") is False
    assert hp.parse_cli_value("MlpPolicy") == "MlpPolicy"
    assert hp.parse_cli_value("lin_1e-3") == "lin_1e-3"
    # only literals here: a dict(...) string stays a string, for policy_kwargs' own (safe) parsing
    assert hp.parse_cli_value("dict(net_arch=[64])") == "dict(net_arch=[64])"
    assert hp.parse_cli_value("__import__('os')") == "__import__('os')"


def test_linear_schedule():
    schedule = hp.linear_schedule("lin_1e-3")
    assert isinstance(schedule, LinearSchedule)
    assert schedule(1.0) == pytest.approx(1e-3)
    assert schedule(0.5) == pytest.approx(5e-4)
    assert schedule(0.0) == pytest.approx(0.0)
    out = hp.preprocess({"learning_rate": "lin_2.5e-4"}, VDN, "vdn", "test")
    assert out["learning_rate"](0.5) == pytest.approx(1.25e-4)
    with pytest.raises(UsageError, match="lin_fast"):
        hp.linear_schedule("lin_fast")
    with pytest.raises(UsageError, match="exploration_fraction"):  # a float, not a schedule
        hp.preprocess({"exploration_fraction": "lin_0.3"}, VDN, "vdn", "test")


@pytest.mark.parametrize("algo_class", [VDN, QMIX, DQN])
def test_params_typing_accepts_and_converts(algo_class):
    out = hp.preprocess(
        {"batch_size": 64.0, "learning_rate": "1e-3", "gamma": 1, "train_freq": [4, "step"], "buffer_size": "1e5",
         "policy": "MlpPolicy", "policy_kwargs": "dict(net_arch=[8])", "n_envs": 2, "device": "cpu", "seed": None},
        algo_class, "algo", "test",
    )  # fmt: skip
    assert out["batch_size"] == 64 and isinstance(out["batch_size"], int)
    assert out["learning_rate"] == 1e-3 and out["gamma"] == 1
    assert out["train_freq"] == (4, "step") and out["buffer_size"] == 100_000
    assert out["policy_kwargs"] == {"net_arch": [8]} and out["n_envs"] == 2


@pytest.mark.parametrize(
    "params, message",
    [
        ({"foo": 1}, "unknown hyperparameter 'foo'"),
        ({"env": "x"}, "unknown hyperparameter 'env'"),
        ({"batch_size": "abc"}, "batch_size='abc'"),
        ({"batch_size": 1.5}, "batch_size=1.5"),
        ({"gamma": [0.9]}, "gamma=[0.9]"),
        ({"gamma": True}, "gamma=True"),
        ({"train_freq": "often"}, "train_freq='often'"),
        ({"double_q": 1}, "double_q=1"),
        ({"policy": "FooPolicy"}, "unknown policy 'FooPolicy'"),
        ({"n_envs": 0}, "n_envs"),
        ({"n_timesteps": "many"}, "n_timesteps"),
        ({"env_kwargs": [1]}, "env_kwargs"),
        ({"env_wrapper": "nowhere.Wrapper"}, "nowhere.Wrapper"),
    ],
)
def test_params_typing_refuses(params, message):
    with pytest.raises(UsageError) as info:
        hp.preprocess(params, VDN, "vdn", "-params")
    assert message in str(info.value)


def test_env_wrapper_forms():
    for spec in ["gymnasium.wrappers.FlattenObservation", ["gymnasium.wrappers.FlattenObservation"],
                 {"gymnasium.wrappers.TimeLimit": {"max_episode_steps": 3}},
                 [{"gymnasium.wrappers.TimeLimit": {"max_episode_steps": 3}}, "gymnasium.wrappers.FlattenObservation"]]:  # fmt: skip
        wrapper = hp.preprocess({"env_wrapper": spec}, DQN, "dqn", "test")["env_wrapper"]
        env = wrapper(gym.make("GridWorldMap1Robot1-v0"))
        env.reset(seed=0)
        env.close()
    env = hp.EnvWrapper(hp.wrapper_list({"gymnasium.wrappers.TimeLimit": {"max_episode_steps": 3}}))(gym.make("CartPole-v1"))
    env.reset(seed=0)
    assert [env.step(0)[3] for _ in range(3)][-1] is True


def test_load_entry(tmp_path):
    assert hp.load_entry("vdn", "GridWorldMap1-v0")["learning_rate"] == 1e-3
    assert hp.load_entry("vdn", "PacMan-v0")["learning_rate"] == 5e-4  # default
    bad = tmp_path / "bad.yml"
    bad.write_text("default:\n  gamma: [0.9\n")
    with pytest.raises(UsageError, match="malformed yaml"):
        hp.load_entry("vdn", "GridWorldMap1-v0", str(bad))
    with pytest.raises(UsageError, match="not found"):
        hp.load_entry("vdn", "GridWorldMap1-v0", str(tmp_path / "missing.yml"))
    no_default = tmp_path / "nodefault.yml"
    no_default.write_text("PacMan-v0:\n  gamma: 0.9\n")
    with pytest.raises(UsageError, match="default"):
        hp.load_entry("vdn", "GridWorldMap1-v0", str(no_default))


@pytest.mark.parametrize("algo, algo_class", [("dqn", DQN), ("vdn", VDN), ("qmix", QMIX)])
def test_shipped_yaml_files(algo, algo_class):
    with open(hp.hyperparams_file(algo)) as f:
        entries = yaml.safe_load(f)
    assert "default" in entries
    for env_id, entry in entries.items():
        assert env_id == "default" or env_id in gym.registry
        out = hp.preprocess(entry, algo_class, algo, env_id)
        assert out["n_envs"] == 4 and isinstance(out["learning_rate"], float)


@pytest.mark.parametrize("algo", ["vdn", "qmix", "dvft_vdn", "dvft_qmix", "nsr_vdn", "nsr_qmix"])
def test_the_classes_defaults_are_the_yaml_default_entries(algo):
    """A task of yours gets the same learner from Python (the class's defaults) and from the zoo (``default``)."""
    entry = hp.load_entry(algo, "an id with no entry of its own")
    arguments = hp.preprocess({k: v for k, v in entry.items() if k != "env_wrapper"}, ALGOS[algo].algo_class, algo, "default")
    defaults = {name: p.default for name, p in inspect.signature(ALGOS[algo].algo_class).parameters.items()}
    policy_kwargs = arguments.pop("policy_kwargs")
    for key in ("n_envs", "n_timesteps", "policy", "env_kwargs", "env_wrapper"):
        arguments.pop(key, None)
    # A schedule is compared by its values: the yaml's lin_1.2 is a new LinearSchedule, equal to the class's in value.
    by_value = lambda v: tuple(v(p) for p in (1.0, 0.5, 0.0)) if callable(v) else v  # noqa: E731
    assert {key: by_value(defaults[key]) for key in arguments} == {key: by_value(v) for key, v in arguments.items()}
    assert policy_kwargs == {"net_arch": [64, 64]}  # the team policies' default net_arch


@pytest.mark.parametrize("env_id", ["PredatorPrey-v0", "PacMan-v0"])
@pytest.mark.parametrize("algo", ["nsr_vdn", "nsr_qmix"])
def test_a_study_of_tau_routes_by_the_sampled_tau(algo, env_id):
    """The entries set tau from the NSR phase's D (a routed fraction under the outlier fence), with training
    episodes of the team's own; a sampled tau is the paper's fixed one, which the fraction and the fence leave
    alone, so a study of tau and N builds its models and routes by the tau it sampled."""
    shipped = shipped_run(algo, env_id, 0)
    assert shipped.model.nsr_tau == "auto" and shipped.model.nsr_routed_fraction(0.9) == pytest.approx(1.08)
    assert shipped.model.nsr_outlier_fence == (None if env_id == "PacMan-v0" else 3.0) and shipped.model.nsr_team_fraction == 0.5
    assert shipped.model.imitation_coef == (0.0 if env_id == "PacMan-v0" else 1.0) and shipped.model.expert_margin == "auto"
    sampled = ALGOS[algo].sampler(optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0)).ask())
    model = shipped_run(algo, env_id, 0, {**sampled, "buffer_size": 1_000}).model
    assert model.nsr_tau == sampled["nsr_tau"] and model.current_nsr_tau == sampled["nsr_tau"]
