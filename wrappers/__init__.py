"""Gymnasium / PettingZoo wrappers: the joint team adapter, the single-agent source view and the NSR router.

They know nothing of the algorithms or the tasks of :mod:`sb3_nsr`: any PettingZoo task that follows the
task contract (``docs/design.md``) goes through them. The ``info`` keys they share are :mod:`wrappers.info_keys`.
"""

from wrappers.joint import JointEnv
from wrappers.nsr_router import NSRRouter
from wrappers.single_agent import SingleAgentEnv

__all__ = ["JointEnv", "NSRRouter", "SingleAgentEnv"]
