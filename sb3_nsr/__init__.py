"""sb3-nsr: value function transfer for cooperative multi-agent RL on Stable-Baselines3.

Importing the package registers the Gymnasium ids of every task (see :mod:`sb3_nsr.envs`).
"""

import sb3_nsr.envs  # noqa: F401  (registers the Gymnasium ids)
from sb3_nsr.experts import load_experts
from sb3_nsr.qmix import QMIX
from sb3_nsr.transfer import DVFTQMIX, DVFTVDN, NSRQMIX, NSRVDN
from sb3_nsr.vdn import VDN

__version__ = "0.1.0"

__all__ = ["DVFTQMIX", "DVFTVDN", "NSRQMIX", "NSRVDN", "QMIX", "VDN", "__version__", "load_experts"]
