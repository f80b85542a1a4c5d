"""PPO objectives with dimension-wise clipping (Eqs. (10)-(13)) and DISC's batch reuse."""

from quadrl.objectives.loss import ON_POLICY, DimensionWiseClipPPOLoss
from quadrl.objectives.reuse import BatchReuseBuffer, ReuseSampler, truncated_is_gae

__all__ = [
    "ON_POLICY",
    "BatchReuseBuffer",
    "DimensionWiseClipPPOLoss",
    "ReuseSampler",
    "truncated_is_gae",
]
