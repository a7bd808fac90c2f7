"""The installed wheel, run from outside the checkout: every id makes and resets, every team id loads its experts."""

from pathlib import Path

import gymnasium as gym

import sb3_nsr
from sb3_nsr.registration import policy_ids

assert Path.cwd().resolve() not in Path(sb3_nsr.__file__).resolve().parents, "run from outside the package"
assert "site-packages" in sb3_nsr.__file__, f"not the installed wheel: {sb3_nsr.__file__}"
for env_id in [*sb3_nsr.team_tasks(), *policy_ids()]:
    env = gym.make(env_id)
    env.reset(seed=0)
    env.close()
    print(f"made and reset {env_id}")
for team_id in sb3_nsr.team_tasks():
    experts = sb3_nsr.load_experts(team_id)
    print(f"loaded {len(experts)} experts of {team_id}")
