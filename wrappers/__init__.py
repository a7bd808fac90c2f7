"""Gymnasium / PettingZoo wrappers: the joint team adapter, the single-agent source view and the NSR router."""

from wrappers.joint import JointEnv
from wrappers.nsr_router import EXECUTED_ACTION_KEY, NSRRouter
from wrappers.single_agent import SingleAgentEnv

__all__ = ["EXECUTED_ACTION_KEY", "JointEnv", "NSRRouter", "SingleAgentEnv"]
