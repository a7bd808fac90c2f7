"""sb3-nsr: value function transfer for cooperative multi-agent RL on Stable-Baselines3.

Importing the package registers the Gymnasium ids of every task (see :mod:`sb3_nsr.envs`).
"""

import sb3_nsr.envs  # noqa: F401  (registers the Gymnasium ids)

__version__ = "0.1.0"
