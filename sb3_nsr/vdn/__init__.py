from sb3_nsr.vdn.policies import CnnPolicy, MlpPolicy
from sb3_nsr.vdn.vdn import VDN

__all__ = ["VDN", "CnnPolicy", "MlpPolicy"]
