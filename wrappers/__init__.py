"""Gymnasium / PettingZoo wrappers: the joint team adapter and the single-agent source view."""

from wrappers.joint import JointEnv
from wrappers.single_agent import SingleAgentEnv

__all__ = ["JointEnv", "SingleAgentEnv"]
