from typing import ClassVar

from stable_baselines3.common.policies import BasePolicy

from sb3_nsr.common.value_decomposition import ValueDecomposition
from sb3_nsr.qmix.policies import CnnPolicy, MlpPolicy, QMIXPolicy


class QMIX(ValueDecomposition):
    """
    QMIX: the team value is a monotonic function of the agents' values, mixed by a network whose
    non-negative weights are produced from the global state by hypernetworks.

    Paper: Rashid et al., "QMIX: Monotonic Value Function Factorisation for Deep Multi-Agent Reinforcement
    Learning", ICML 2018, https://arxiv.org/abs/1803.11485. It is one of the two base learners of
    Liu et al., IJCAI 2019 (the paper this library implements).

    Constructor arguments are DQN's, see :class:`sb3_nsr.common.value_decomposition.ValueDecomposition`;
    mixer options go in ``policy_kwargs["mixer_kwargs"]`` (see :class:`sb3_nsr.qmix.policies.QMixer`).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "CnnPolicy": CnnPolicy}
    policy: QMIXPolicy
