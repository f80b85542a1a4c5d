"""PPO objectives with dimension-wise clipping (Eqs. (10)-(13)) and DISC's batch reuse."""

from quadrl.objectives.loss import LOSS_KEYS, ON_POLICY, DimensionWiseClipPPOLoss
from quadrl.objectives.reuse import BatchReuseBuffer, ReuseSampler, truncated_is_gae

__all__ = [
    "LOSS_KEYS",
    "ON_POLICY",
    "BatchReuseBuffer",
    "DimensionWiseClipPPOLoss",
    "ReuseSampler",
    "truncated_is_gae",
]
