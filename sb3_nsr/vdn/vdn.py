from typing import ClassVar

from stable_baselines3.common.policies import BasePolicy

from sb3_nsr.common.value_decomposition import ValueDecomposition
from sb3_nsr.vdn.policies import CnnPolicy, MlpPolicy, VDNPolicy


class VDN(ValueDecomposition):
    """
    Value-Decomposition Networks (VDN): the team value is the sum of the agents' values,
    ``Q_tot(s, a) = sum_i Q_i(o_i, a_i)``, trained end to end on the team reward.

    Paper: Sunehag et al., "Value-Decomposition Networks For Cooperative Multi-Agent Learning Based On Team
    Reward", AAMAS 2018, https://arxiv.org/abs/1706.05296. It is one of the two base learners of
    Liu et al., IJCAI 2019 (the paper this library implements).

    Constructor arguments are DQN's, see :class:`sb3_nsr.common.value_decomposition.ValueDecomposition`.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "CnnPolicy": CnnPolicy}
    policy: VDNPolicy
