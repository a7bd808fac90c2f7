"""Tests of the joint team adapter ``wrappers.JointEnv`` on toy tasks and on never-seen MPE tasks (mpe2)."""

from __future__ import annotations

import functools
import os
import warnings

# mpe2's "human" render mode opens a pygame window; the render-mode check of check_env must run headless.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

# The modules behind simple_spread_v3 / simple_tag_v3 (mpe2 1.1) and their v4 (mpe2 1.2) alike.
from mpe2.simple_spread import simple_spread
from mpe2.simple_tag import simple_tag
from pettingzoo import ParallelEnv
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from wrappers import JointEnv

# ----------------------------------------------------------------------------------------------- toy tasks


class ToyEnv(ParallelEnv):
    """
    A toy team task. Agent ``i`` walks on a line: action 0 stays, 1 steps right, 2 steps left (clipped to
    [0, 10]). Its observation is ``[i, position, t]`` and its local view ``[position]``; its reward is
    ``position / 10 + i``. The episode truncates for everyone after ``max_steps`` steps; ``schedule`` makes
    chosen agents finish earlier: ``{agent: (step, "term" | "trunc" | "both" | "finish")}``, where ``"finish"``
    keeps the agent in the task with ``infos[agent]["finished"]`` set from then on. No state, no team reward.
    """

    metadata = {"name": "toy_v0", "render_modes": ["ansi"], "render_fps": 4}

    def __init__(
        self,
        n_agents: int = 3,
        max_steps: int = 6,
        schedule: dict[str, tuple[int, str]] | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.possible_agents = [f"toy_{i}" for i in range(n_agents)]
        self.agents = []
        self.max_steps = max_steps
        self.schedule = schedule or {}
        self.render_mode = render_mode
        self.received: list[dict] = []  # every action dict the task was given, so tests can see what was sent
        self._obs_space = spaces.Box(0.0, 100.0, (3,), dtype=np.float32)

    def observation_space(self, agent):
        return self._obs_space

    def action_space(self, agent):
        return spaces.Discrete(3)

    def local_observation_space(self, agent):
        return spaces.Box(0.0, 10.0, (1,), dtype=np.float32)

    def _observe(self, agent):
        i = self.possible_agents.index(agent)
        return np.array([i, self.pos[i], self.t], dtype=np.float32)

    def _infos(self):
        index = self.possible_agents.index
        infos = {a: {"local_obs": np.array([self.pos[index(a)]], dtype=np.float32)} for a in self.agents}
        for agent in self.finished:
            infos[agent]["finished"] = True
        return infos

    def reset(self, seed=None, options=None):
        if seed is not None or not hasattr(self, "rng"):
            self.rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self.pos = self.rng.integers(0, 11, len(self.possible_agents)).astype(np.float32)
        self.t = 0
        self.received = []
        self.finished: set[str] = set()
        return {a: self._observe(a) for a in self.agents}, self._infos()

    def step(self, actions):
        self.received.append(dict(actions))
        self.t += 1
        for agent, act in actions.items():
            i = self.possible_agents.index(agent)
            self.pos[i] = np.clip(self.pos[i] + (0, 1, -1)[act], 0, 10)
        obs = {a: self._observe(a) for a in self.agents}
        index = self.possible_agents.index
        rewards = {a: float(self.pos[index(a)] / 10 + index(a)) for a in self.agents}
        terms = {a: False for a in self.agents}
        truncs = {a: self.t >= self.max_steps for a in self.agents}
        for agent, (when, kind) in self.schedule.items():
            if agent in self.agents and self.t == when:
                if kind == "finish":
                    self.finished.add(agent)
                terms[agent] = kind in ("term", "both")
                truncs[agent] = kind in ("trunc", "both")
        infos = self._infos()
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def render(self):
        if self.render_mode == "ansi":
            return " ".join(f"{p:.0f}" for p in self.pos)
        return None


class StateToyEnv(ToyEnv):
    """ToyEnv with a global state (positions and time) and a team reward (the mean of the agents' rewards)."""

    @property
    def state_space(self):
        return spaces.Box(0.0, 100.0, (len(self.possible_agents) + 1,), dtype=np.float32)

    def state(self):
        return np.append(self.pos, self.t).astype(np.float32)

    def team_reward(self, rewards):
        return float(np.mean(list(rewards.values())))


class HeteroToyEnv(ToyEnv):
    """ToyEnv whose agents see observations of different shapes: (3,), (2,) and (2, 2). No state."""

    _spaces = {
        "toy_0": spaces.Box(0.0, 100.0, (3,), dtype=np.float32),
        "toy_1": spaces.Box(-1.0, 100.0, (2,), dtype=np.float32),
        "toy_2": spaces.Box(0.0, 100.0, (2, 2), dtype=np.float32),
    }

    def observation_space(self, agent):
        return self._spaces[agent]

    def _observe(self, agent):
        base = super()._observe(agent)
        if agent == "toy_1":
            return base[1:]
        if agent == "toy_2":
            return np.array([[base[0], base[1]], [base[2], 7.0]], dtype=np.float32)
        return base


class ImageToyEnv(ToyEnv):
    """ToyEnv with uint8 image observations (2, 4, 4): the adapter must keep dtype and bounds."""

    def observation_space(self, agent):
        return spaces.Box(0, 255, (2, 4, 4), dtype=np.uint8)

    def _observe(self, agent):
        img = np.zeros((2, 4, 4), dtype=np.uint8)
        img[0].flat[int(self.pos[self.possible_agents.index(agent)])] = 255
        img[1, 0, 0] = self.t
        return img


class ContinuousToyEnv(ToyEnv):
    def action_space(self, agent):
        return spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)


class DiscreteObsToyEnv(ToyEnv):
    def observation_space(self, agent):
        return spaces.Discrete(11)


# ----------------------------------------------------------------------------------------------- factories


def make_toy(task_cls=ToyEnv, render_mode: str | None = None, state: bool | None = None, **kwargs) -> JointEnv:
    return JointEnv(task_cls(render_mode=render_mode, **kwargs), state=state)


def make_mpe(module_name: str, render_mode: str | None = None, max_cycles: int = 25) -> JointEnv:
    module = {"simple_spread": simple_spread, "simple_tag": simple_tag}[module_name]
    return JointEnv(module.parallel_env(continuous_actions=False, max_cycles=max_cycles, render_mode=render_mode))


TOY_TASKS = {
    "JointToy-v0": ToyEnv,
    "JointStateToy-v0": StateToyEnv,
    "JointHeteroToy-v0": HeteroToyEnv,
    "JointImageToy-v0": ImageToyEnv,
}
MPE_TASKS = ("simple_spread", "simple_tag")

# Registered so that check_env also runs its render-mode and close checks (they need env.spec).
for _env_id, _cls in TOY_TASKS.items():
    if _env_id not in gym.registry:
        gym.register(_env_id, entry_point=functools.partial(make_toy, _cls))
for _name in MPE_TASKS:
    _env_id = f"JointMPE_{_name}-v0"
    if _env_id not in gym.registry:
        gym.register(_env_id, entry_point=functools.partial(make_mpe, _name))


def run_check_env(env_id: str) -> list[str]:
    """Run gymnasium's check_env on the registered env; return every warning message it raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(env_id)
        check_env(env.unwrapped)
        env.close()
    return [str(w.message) for w in caught]


# ----------------------------------------------------------------------------------------------- spaces


def test_spaces_toy_homogeneous_no_state():
    env = make_toy(ToyEnv)
    assert env.agents == ["toy_0", "toy_1", "toy_2"] and env.n_agents == 3
    assert isinstance(env.observation_space, spaces.Dict)
    assert set(env.observation_space.spaces) == {"obs", "state"}
    obs_space, state_space = env.observation_space["obs"], env.observation_space["state"]
    assert obs_space.shape == (3, 3) and obs_space.dtype == np.float32
    # No task state: the state is the concatenation of the flattened observations.
    assert not env.uses_task_state
    assert state_space.shape == (9,) and state_space.dtype == np.float32
    assert env.action_space == spaces.MultiDiscrete([3, 3, 3])
    assert env.local_observation_space == spaces.Box(0.0, 10.0, (3, 1), dtype=np.float32)
    assert env.render_mode is None and env.metadata["name"] == "toy_v0"
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs["state"], obs["obs"].reshape(-1))


def test_spaces_toy_with_state():
    env = make_toy(StateToyEnv)
    assert env.uses_task_state
    assert env.observation_space["state"] == spaces.Box(0.0, 100.0, (4,), dtype=np.float32)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs["state"], env.parallel_env.state())
    # state=False ignores the task's state.
    env_no = make_toy(StateToyEnv, state=False)
    assert not env_no.uses_task_state and env_no.observation_space["state"].shape == (9,)


def test_state_true_without_state_raises():
    with pytest.raises(ValueError, match="state=True but the task ToyEnv has no Box state_space"):
        make_toy(ToyEnv, state=True)
    assert make_toy(StateToyEnv, state=True).uses_task_state


def test_spaces_toy_heterogeneous():
    env = make_toy(HeteroToyEnv)
    obs_space = env.observation_space["obs"]
    # Flattened and zero-padded to the longest observation (4 entries), as float32.
    assert obs_space.shape == (3, 4) and obs_space.dtype == np.float32
    # Padded entries take their column's bounds over the agents that have the entry, widened to contain 0.
    np.testing.assert_array_equal(obs_space.low, [[0, 0, 0, 0], [-1, -1, 0, 0], [0, 0, 0, 0]])
    np.testing.assert_array_equal(obs_space.high, [[100] * 4] * 3)
    assert env.observation_space["state"].shape == (3 + 2 + 4,)
    obs, _ = env.reset(seed=3)
    task = env.parallel_env
    raw = {a: task._observe(a) for a in task.possible_agents}
    np.testing.assert_array_equal(obs["obs"][0], raw["toy_0"].tolist() + [0])
    np.testing.assert_array_equal(obs["obs"][1], raw["toy_1"].tolist() + [0, 0])
    np.testing.assert_array_equal(obs["obs"][2], raw["toy_2"].reshape(-1))
    np.testing.assert_array_equal(obs["state"], np.concatenate([raw[a].reshape(-1) for a in task.possible_agents]))
    assert obs["obs"] in obs_space and obs["state"] in env.observation_space["state"]


def test_spaces_toy_image_keeps_dtype():
    env = make_toy(ImageToyEnv)
    obs_space = env.observation_space["obs"]
    assert obs_space.shape == (3, 2, 4, 4) and obs_space.dtype == np.uint8
    assert env.observation_space["state"].shape == (3 * 2 * 4 * 4,)
    assert env.observation_space["state"].dtype == np.uint8
    obs, _ = env.reset(seed=0)
    assert obs["obs"].dtype == np.uint8 and obs in env.observation_space


def test_unsupported_spaces_raise():
    with pytest.raises(TypeError, match="Discrete action spaces, agent 'toy_0' has Box"):
        make_toy(ContinuousToyEnv)
    with pytest.raises(TypeError, match="Box observation spaces only, agent 'toy_0' has Discrete"):
        make_toy(DiscreteObsToyEnv)


class BrokenStateToyEnv(ToyEnv):
    state_space = spaces.Box(0.0, 1.0, (2,), dtype=np.float32)  # declared, but state() is PettingZoo's stub


def test_declared_state_without_state_method():
    env = make_toy(BrokenStateToyEnv)
    with pytest.raises(ValueError, match="state\\(\\) is not implemented; build JointEnv with state=False"):
        env.reset(seed=0)
    obs, _ = make_toy(BrokenStateToyEnv, state=False).reset(seed=0)
    assert obs["state"].shape == (9,)


@pytest.mark.parametrize("name", MPE_TASKS)
def test_spaces_mpe(name):
    env = make_mpe(name)
    raw = {"simple_spread": simple_spread, "simple_tag": simple_tag}[name].parallel_env(
        continuous_actions=False
    )
    n = len(raw.possible_agents)
    sizes = [raw.observation_space(a).shape[0] for a in raw.possible_agents]
    assert env.agents == raw.possible_agents and env.n_agents == n
    assert env.observation_space["obs"].shape == (n, max(sizes)) and env.observation_space["obs"].dtype == np.float32
    assert env.uses_task_state and env.observation_space["state"] == raw.state_space
    assert env.action_space == spaces.MultiDiscrete([5] * n)
    assert env.local_observation_space is None
    # Stacking order is possible_agents order; simple_tag's prey (14 entries) is padded to 16.
    obs, info = env.reset(seed=5)
    raw_obs, _ = raw.reset(seed=5)
    assert "local_obs" not in info
    for i, agent in enumerate(raw.possible_agents):
        np.testing.assert_array_equal(obs["obs"][i, : sizes[i]], raw_obs[agent])
        assert not obs["obs"][i, sizes[i] :].any()
    np.testing.assert_array_equal(obs["state"], raw.state())
    if name == "simple_tag":
        assert sizes == [16, 16, 16, 14]


@pytest.mark.parametrize("env_id", list(TOY_TASKS))
def test_check_env_toy(env_id):
    assert run_check_env(env_id) == []


@pytest.mark.parametrize("name", MPE_TASKS)
def test_check_env_mpe(name):
    messages = run_check_env(f"JointMPE_{name}-v0")
    # MPE declares its observation and state spaces unbounded (-inf, inf); the adapter keeps the task's bounds
    # rather than invent finite ones, so gymnasium's two "infinity" notes about the space limits are the task's
    # and are the only warnings allowed.
    raw = make_mpe(name).parallel_env
    assert np.isinf(raw.observation_space(raw.possible_agents[0]).low).all()
    allowed = (
        "A Box observation space minimum value is -infinity",
        "A Box observation space maximum value is infinity",
    )
    assert messages, "expected the notes about MPE's unbounded spaces"
    assert all(any(a in m for a in allowed) for m in messages), messages


# ----------------------------------------------------------------------------------------------- rewards, info


def test_reward_sum_info_rewards_and_local_obs():
    env = make_toy(ToyEnv)
    obs, info = env.reset(seed=1)
    np.testing.assert_array_equal(info["rewards"], np.zeros(3, dtype=np.float32))
    assert info["local_obs"].shape == (3, 1) and info["local_obs"].dtype == np.float32
    task = env.parallel_env
    np.testing.assert_array_equal(info["local_obs"][:, 0], task.pos)
    # Rows follow possible_agents order (the toy puts the agent index in entry 0).
    np.testing.assert_array_equal(obs["obs"][:, 0], [0, 1, 2])
    obs, reward, terminated, truncated, info = env.step(np.array([1, 0, 2]))
    expected = np.array([task.pos[i] / 10 + i for i in range(3)], dtype=np.float32)
    assert isinstance(reward, float) and reward == pytest.approx(float(expected.sum()), rel=1e-6)
    assert info["rewards"].dtype == np.float32 and info["rewards"].shape == (3,)
    np.testing.assert_allclose(info["rewards"], expected)
    np.testing.assert_array_equal(info["local_obs"][:, 0], task.pos)
    np.testing.assert_array_equal(obs["obs"], np.stack([task._observe(a) for a in task.possible_agents]))
    assert not terminated and not truncated
    assert task.received == [{"toy_0": 1, "toy_1": 0, "toy_2": 2}]


def test_team_reward_used_when_defined():
    env = make_toy(StateToyEnv)
    env.reset(seed=1)
    _, reward, _, _, info = env.step([1, 1, 1])
    assert reward == pytest.approx(float(np.mean(info["rewards"])), rel=1e-6)
    assert reward != pytest.approx(float(np.sum(info["rewards"])))


# ----------------------------------------------------------------------------------------------- termination


def run_episode(env: JointEnv, action=(1, 1, 1), seed: int = 0, limit: int = 50):
    env.reset(seed=seed)
    steps = []
    for _ in range(limit):
        out = env.step(np.array(action))
        steps.append(out)
        if out[2] or out[3]:
            break
    return steps


def test_all_truncate_is_truncated():
    steps = run_episode(make_toy(ToyEnv, max_steps=4))
    assert len(steps) == 4
    assert [s[2] for s in steps] == [False] * 4 and [s[3] for s in steps] == [False] * 3 + [True]


def test_all_terminate_is_terminated():
    schedule = {a: (3, "term") for a in ("toy_0", "toy_1", "toy_2")}
    steps = run_episode(make_toy(ToyEnv, schedule=schedule))
    assert len(steps) == 3 and steps[-1][2] is True and steps[-1][3] is False


def test_terminated_and_truncated_flags_count_as_terminated():
    schedule = {a: (2, "both") for a in ("toy_0", "toy_1", "toy_2")}
    steps = run_episode(make_toy(ToyEnv, schedule=schedule))
    assert len(steps) == 2 and steps[-1][2] is True and steps[-1][3] is False


def test_mixed_last_step_is_truncated():
    # On the last step one agent terminates while the others hit the time limit: bootstrap (truncated).
    steps = run_episode(make_toy(ToyEnv, max_steps=4, schedule={"toy_1": (4, "term")}))
    assert len(steps) == 4 and steps[-1][2] is False and steps[-1][3] is True


def test_only_last_step_finishers_decide():
    # toy_1 hits its own time limit early; the others then terminate together: terminated.
    schedule = {"toy_1": (1, "trunc"), "toy_0": (3, "term"), "toy_2": (3, "term")}
    steps = run_episode(make_toy(ToyEnv, schedule=schedule))
    assert len(steps) == 3 and steps[-1][2] is True and steps[-1][3] is False
    # toy_1 terminates early; the others are truncated by the step limit: truncated.
    steps = run_episode(make_toy(ToyEnv, max_steps=4, schedule={"toy_1": (2, "term")}))
    assert len(steps) == 4 and steps[-1][2] is False and steps[-1][3] is True


def test_agent_leaving_early():
    env = make_toy(ToyEnv, max_steps=5, schedule={"toy_1": (2, "term")})
    task = env.parallel_env
    env.reset(seed=2)
    out = [env.step([1, 2, 1]) for _ in range(2)]
    # On the step it finishes, the leaving agent still shows its last observation and reward.
    obs, reward, terminated, truncated, info = out[-1]
    assert not terminated and not truncated
    assert obs["obs"][1, 0] == 1 and info["rewards"][1] != 0
    assert reward == pytest.approx(float(info["rewards"].sum()), rel=1e-6)
    # Afterwards: zeros for its observation, local view and reward, and its action is not sent.
    obs, reward, terminated, truncated, info = env.step([1, 2, 1])
    assert not obs["obs"][1].any() and obs["obs"][0].any() and obs["obs"][2].any()
    assert not info["local_obs"][1].any()
    assert info["rewards"][1] == 0 and info["rewards"][0] != 0
    assert reward == pytest.approx(float(info["rewards"].sum()), rel=1e-6)
    np.testing.assert_array_equal(obs["state"], obs["obs"].reshape(-1))
    assert task.received[-1] == {"toy_0": 1, "toy_2": 1}
    assert task.received[1] == {"toy_0": 1, "toy_1": 2, "toy_2": 1}
    assert obs in env.observation_space
    env.step([1, 2, 1])
    _, _, terminated, truncated, _ = env.step([1, 2, 1])
    assert not terminated and truncated
    # The episode is over: step() without reset() is refused, reset() restores everyone.
    with pytest.raises(RuntimeError, match="call reset"):
        env.step([0, 0, 0])
    obs, _ = env.reset(seed=2)
    assert obs["obs"][1].any()
    env.step([0, 0, 0])
    assert task.received[-1] == {"toy_0": 0, "toy_1": 0, "toy_2": 0}


def test_agent_finished_but_still_present():
    """A task's ``infos[agent]["finished"]`` (a robot parked on its goal) ends that agent's own episode only."""
    env = make_toy(ToyEnv, max_steps=4, schedule={"toy_1": (2, "finish")})
    task = env.parallel_env
    env.reset(seed=2)
    _, _, _, _, info = env.step([1, 1, 1])
    assert "agents_done" not in info
    _, _, terminated, truncated, info = env.step([1, 1, 1])
    assert not terminated and not truncated
    np.testing.assert_array_equal(info["agents_done"], [False, True, False])
    np.testing.assert_array_equal(info["agents_terminated"], [False, True, False])
    # Still in the task: its observation, local view and reward are the task's, and its action is sent.
    obs, reward, _, _, info = env.step([1, 2, 1])
    assert task.received[-1] == {"toy_0": 1, "toy_1": 2, "toy_2": 1}
    assert obs["obs"][1, 0] == 1 and obs["obs"][1, 2] == 3
    assert info["local_obs"][1, 0] == task.pos[1] and info["rewards"][1] == pytest.approx(task.pos[1] / 10 + 1)
    assert reward == pytest.approx(float(info["rewards"].sum()), rel=1e-6)
    # The others hit the time limit: the team episode is truncated; toy_1's own episode stays terminated.
    _, _, terminated, truncated, info = env.step([1, 1, 1])
    assert truncated and not terminated
    np.testing.assert_array_equal(info["agents_terminated"], [False, True, False])
    # Everyone finished: the team episode is over, and terminated.
    env = make_toy(ToyEnv, schedule={a: (2, "finish") for a in ("toy_0", "toy_1", "toy_2")})
    steps = run_episode(env)
    assert len(steps) == 2 and steps[-1][2] is True and steps[-1][3] is False
    with pytest.raises(RuntimeError, match="call reset"):
        env.step([0, 0, 0])


def test_agent_leaving_early_heterogeneous():
    env = make_toy(HeteroToyEnv, max_steps=5, schedule={"toy_2": (1, "trunc")})
    env.reset(seed=2)
    env.step([0, 0, 0])
    obs, _, _, _, info = env.step([0, 0, 0])
    assert not obs["obs"][2].any() and obs["obs"][0].any() and info["rewards"][2] == 0
    assert obs in env.observation_space


# ----------------------------------------------------------------------------------------------- bad actions


@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([0, 1]), r"shape \(2,\) != \(3,\)"),
        ([[0, 1, 2]], r"shape \(1, 3\) != \(3,\)"),
        (1, r"shape \(\) != \(3,\)"),
        (np.array([0, 1, 3]), "out of range"),
        ([0, -1, 0], "out of range"),
        (np.array([0.0, 1.0, 2.0]), "dtype float64 is not an integer dtype"),
        ([0, 1, 2.0], "dtype float64 is not an integer dtype"),
        (np.array([True, False, True]), "dtype bool is not an integer dtype"),
        (None, "dtype object is not an integer dtype"),
    ],
)
def test_bad_actions(action, match):
    env = make_toy(ToyEnv)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    with pytest.raises(ValueError, match=r"Expected integers of shape \(3,\) with 0 <= action\[i\] < \[3, 3, 3\]"):
        env.step(action)


def test_good_action_types():
    env = make_toy(ToyEnv)
    env.reset(seed=0)
    for action in ([2, 2, 2], (0, 1, 2), np.array([1, 1, 1], dtype=np.uint8), np.array([2, 0, 1], dtype=np.int32)):
        env.step(action)
    assert env.parallel_env.received[-1] == {"toy_0": 2, "toy_1": 0, "toy_2": 1}
    assert all(type(v) is int for v in env.parallel_env.received[-1].values())


# ----------------------------------------------------------------------------------------------- vec envs, seeding


VEC_FACTORIES = {
    "toy": functools.partial(make_toy, ToyEnv, max_steps=7),
    "toy_hetero_leaving": functools.partial(make_toy, HeteroToyEnv, max_steps=9, schedule={"toy_1": (3, "term")}),
    "simple_tag": functools.partial(make_mpe, "simple_tag", max_cycles=10),
}


def dummy_vec(fns):
    return DummyVecEnv(fns)


def subproc_vec_fork(fns):
    return SubprocVecEnv(fns, start_method="fork")


def subproc_vec_default(fns):
    # SB3's default start method (forkserver): the factory travels pickled to fresh processes.
    return SubprocVecEnv(fns)


@pytest.mark.parametrize(
    "make_vec, factory",
    [
        (dummy_vec, "toy"),
        (dummy_vec, "toy_hetero_leaving"),
        (dummy_vec, "simple_tag"),
        (subproc_vec_fork, "toy"),
        (subproc_vec_fork, "toy_hetero_leaving"),
        # Fresh interpreters are slow to start (~10 s on 2 cores): one case for the pickled-factory path.
        (subproc_vec_default, "simple_tag"),
    ],
)
def test_vec_env(make_vec, factory):
    fn = VEC_FACTORIES[factory]
    single = fn()
    limit = single.parallel_env.max_steps if factory.startswith("toy") else 10
    vec = make_vec([fn for _ in range(4)])
    try:
        vec.seed(0)
        obs = vec.reset()
        assert obs["obs"].shape == (4, *single.observation_space["obs"].shape)
        assert obs["state"].shape == (4, *single.observation_space["state"].shape)
        rng = np.random.default_rng(0)
        n_done = 0
        for t in range(1, 201):
            actions = rng.integers(0, single.action_space.nvec, size=(4, single.n_agents))
            obs, rewards, dones, infos = vec.step(actions)
            assert rewards.shape == (4,) and obs["obs"].dtype == single.observation_space["obs"].dtype
            for info, done in zip(infos, dones):
                assert info["rewards"].shape == (single.n_agents,)
                # Every episode here ends on the step limit: truncated, and restarted by the VecEnv.
                assert done == (t % limit == 0)
                if done:
                    n_done += 1
                    assert info["TimeLimit.truncated"] is True
                    assert set(info["terminal_observation"]) == {"obs", "state"}
            if dones.any() and factory.startswith("toy"):
                assert (obs["obs"][:, 0, 2] == 0).all()  # the toy's step counter: auto-reset happened
        assert n_done == 4 * (200 // limit)
    finally:
        vec.close()


def test_vec_env_terminated_has_no_time_limit_flag():
    schedule = {a: (3, "term") for a in ("toy_0", "toy_1", "toy_2")}
    vec = DummyVecEnv([functools.partial(make_toy, ToyEnv, schedule=schedule)] * 2)
    vec.reset()
    for _ in range(3):
        _, _, dones, infos = vec.step(np.ones((2, 3), dtype=np.int64))
    assert dones.all() and all(info["TimeLimit.truncated"] is False for info in infos)


def test_dict_replay_buffer():
    env = make_toy(StateToyEnv)
    vec = DummyVecEnv([lambda: make_toy(StateToyEnv)])
    buffer = DictReplayBuffer(16, env.observation_space, env.action_space, device="cpu")
    obs = vec.reset()
    for _ in range(10):
        action = np.array([env.action_space.sample()])
        next_obs, reward, done, infos = vec.step(action)
        buffer.add(obs, next_obs, action, reward, done, infos)
        obs = next_obs
    batch = buffer.sample(4)
    assert batch.observations["obs"].shape == (4, 3, 3) and batch.observations["state"].shape == (4, 4)
    assert batch.actions.shape == (4, 3)


def trajectory(env: JointEnv, seed: int, n_steps: int = 30):
    rng = np.random.default_rng(123)
    obs, info = env.reset(seed=seed)
    out = [(obs["obs"].copy(), obs["state"].copy())]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(rng.integers(0, env.action_space.nvec))
        out.append((obs["obs"].copy(), obs["state"].copy(), reward, terminated, truncated, info["rewards"].copy()))
        if terminated or truncated:
            obs, info = env.reset()
    return out


@pytest.mark.parametrize(
    "factory",
    [
        functools.partial(make_toy, ToyEnv),
        functools.partial(make_mpe, "simple_spread"),
        functools.partial(make_mpe, "simple_tag"),
    ],
)
def test_seeding(factory):
    env = factory()
    first, second = trajectory(env, seed=7), trajectory(env, seed=7)
    for a, b in zip(first, second, strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
    other = trajectory(env, seed=8)
    assert not all(np.array_equal(a[0], b[0]) for a, b in zip(first, other))
