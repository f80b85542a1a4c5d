"""quadrl inside TorchRL's own machinery: ``PPOTrainer`` hooks and Hydra config nodes."""

from quadrl.integrations.torchrl_trainer import (
    AdvantageOncePerBatch,
    AlphaISUpdate,
    DWCHooks,
    EpisodeStats,
    ExactResumeState,
    SelectLossKeys,
    SyncPolicyWeights,
    make_ppo_trainer,
    register_dwc_hooks,
)

__all__ = [
    "AdvantageOncePerBatch",
    "AlphaISUpdate",
    "DWCHooks",
    "EpisodeStats",
    "ExactResumeState",
    "SelectLossKeys",
    "SyncPolicyWeights",
    "make_ppo_trainer",
    "register_dwc_hooks",
]
