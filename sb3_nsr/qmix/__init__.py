from sb3_nsr.qmix.policies import CnnPolicy, MlpPolicy
from sb3_nsr.qmix.qmix import QMIX

__all__ = ["QMIX", "CnnPolicy", "MlpPolicy"]
