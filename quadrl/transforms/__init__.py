"""TorchRL transforms."""

from quadrl.transforms.sas import StabilityAugmentationTransform

__all__ = ["StabilityAugmentationTransform"]
