"""sb3-nsr: value function transfer for cooperative multi-agent RL on Stable-Baselines3.

Importing the package declares the shipped team tasks and registers their Gymnasium ids
(:mod:`sb3_nsr.shipped_tasks`); :func:`register_team_task` declares your own.
"""

from sb3_nsr.common.seed_batch import SeedBatch
from sb3_nsr.experts import load_experts
from sb3_nsr.qmix import QMIX
from sb3_nsr.registration import TeamTask, ViewMeasure, register_team_task, team_task, team_tasks
from sb3_nsr.shipped_tasks import register_layout
from sb3_nsr.transfer import DVFTQMIX, DVFTVDN, NSRQMIX, NSRVDN
from sb3_nsr.vdn import VDN

__version__ = "0.1.0"

__all__ = [
    "DVFTQMIX",
    "DVFTVDN",
    "NSRQMIX",
    "NSRVDN",
    "QMIX",
    "SeedBatch",
    "VDN",
    "TeamTask",
    "ViewMeasure",
    "__version__",
    "load_experts",
    "register_layout",
    "register_team_task",
    "team_task",
    "team_tasks",
]
