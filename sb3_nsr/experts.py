"""Loading the single-agent experts of a team task (``docs/design.md``, contract 5)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
from stable_baselines3 import DQN
from stable_baselines3.common.vec_env import VecEnv

from sb3_nsr.envs.opponents import model_path
from sb3_nsr.registration import team_task


def load_experts(team_env_id_or_env: str | gym.Env | VecEnv, path: str | Path | None = None) -> list[DQN]:
    """
    One SB3 ``DQN`` expert per learning agent of a team task, in agent order: for agent ``i``, the policy
    trained on its source task ``M_i`` (declared with :func:`sb3_nsr.register_team_task`), read from
    ``<path>/<source-id>/<source-id>.zip``. Agents that share a source task share one loaded model.

    Each expert is checked against its agent's local view: its observation space must equal the task's
    ``local_observation_space(agent)`` and its action space the agent's action space.

    :param team_env_id_or_env: a team id (``"GridWorldMap1-v0"``) or an env made from one (a Gymnasium env or
        an SB3 ``VecEnv``); an env is checked against its own task's spaces
    :param path: the folder holding the experts; ``None`` for ``$SB3_NSR_EXPERT_DIR``, else the shipped ones
        (``sb3_nsr/pretrained``)
    :return: the experts, one per agent of ``possible_agents``
    :raises FileNotFoundError: an expert's zip is missing (the message names the agent and the file)
    :raises ValueError: an undeclared task, an agent without a source task, a zip that cannot be loaded, or an expert whose spaces do not match
        (the message names the agent, what was expected and what was found)
    """
    team_id, task = _team_task(team_env_id_or_env)
    sources = team_task(team_id).sources
    loaded: dict[Path, DQN] = {}
    experts = []
    for agent in task.possible_agents:
        if agent not in sources:
            raise ValueError(f"{team_id} declares no source task for {agent} (its sources: {sources})")
        source_id = sources[agent]
        file = model_path(source_id, path)
        if file not in loaded:
            loaded[file] = _load_checked(file, agent, source_id, task, team_id)
        experts.append(loaded[file])
    return experts


def _team_task(team_env_id_or_env: str | gym.Env | VecEnv):
    """The team id and the PettingZoo task behind it."""
    if isinstance(team_env_id_or_env, str):
        team_id, env = team_env_id_or_env, None
    elif isinstance(team_env_id_or_env, VecEnv):
        # Spaces are those of the registered task; a VecEnv's workers may live in other processes.
        spec = team_env_id_or_env.get_attr("spec", indices=[0])[0]
        team_id, env = (spec.id if spec else None), None
    else:
        spec = team_env_id_or_env.spec or team_env_id_or_env.unwrapped.spec
        team_id, env = (spec.id if spec else None), team_env_id_or_env
    team_task(team_id)  # an undeclared id: say which ones are
    if env is None:
        env = gym.make(team_id)
    return team_id, env.unwrapped.parallel_env


def _load_checked(file: Path, agent: str, source_id: str, task, team_id: str) -> DQN:
    if not file.is_file():
        raise FileNotFoundError(
            f"No expert for {agent}: expected a DQN trained on {source_id} at {file} "
            "(`python -m zoo.train_experts --team {team_id}` trains them; `--expert-dir` / `path=` choose another folder)"
        )
    try:
        # SB3 saves the n-step buffer class it chose itself; passing it back in makes load() warn that
        # `n_steps` is ignored. None lets SB3 choose it again, the same way, silently.
        expert = DQN.load(file, device="cpu", custom_objects={"replay_buffer_class": None})
    except Exception as error:  # a zip SB3 cannot read fails in many ways (zipfile, pickle, torch, json)
        raise ValueError(f"The expert for {agent} at {file} could not be loaded as an SB3 DQN: {error}") from error
    for what, expected, found in (
        ("observation space", task.local_observation_space(agent), expert.observation_space),
        ("action space", task.action_space(agent), expert.action_space),
    ):
        if expected != found:
            raise ValueError(
                f"The expert for {agent} at {file} does not fit the agent's local view: "
                f"expected {what} {expected}, found {found}"
            )
    return expert
