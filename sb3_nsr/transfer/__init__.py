"""The paper's transfer methods on VDN and QMIX: DVFT (Section 3.1) and NSR-VFT (Section 3.2)."""

from sb3_nsr.transfer.dvft import DVFTQMIX, DVFTVDN, DirectValueTransfer
from sb3_nsr.transfer.expert_networks import expert_router
from sb3_nsr.transfer.nsr import NSRCollector, NSRModel, n_step_returns
from sb3_nsr.transfer.nsr_vft import NSRQMIX, NSRVDN, NSRValueTransfer
from wrappers.nsr_router import nsr_distance

__all__ = [
    "DVFTQMIX",
    "DVFTVDN",
    "DirectValueTransfer",
    "NSRCollector",
    "NSRModel",
    "NSRQMIX",
    "NSRVDN",
    "NSRValueTransfer",
    "expert_router",
    "n_step_returns",
    "nsr_distance",
]
