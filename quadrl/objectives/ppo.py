"""TorchRL's ``ClipPPOLoss`` plus the clip diagnostic the study's verdict rule reads."""

from __future__ import annotations

from typing import Any, cast

import torch
from tensordict import TensorDictBase
from tensordict.nn import dispatch
from torch import Tensor

from quadrl.objectives import dwc
from quadrl.objectives.lean import LeanClipPPOLoss


class ClipPPOLossWithDiagnostics(LeanClipPPOLoss):
    """``ClipPPOLoss`` (Eq. 7, on the lean path) that also returns ``zero_grad_fraction_joint``.

    That is the fraction of the minibatch's samples whose gradient the joint clip zeroes:
    ``A >= 0`` and ``rho > 1 + eps``, or ``A < 0`` and ``rho < 1 - eps``
    (:func:`quadrl.objectives.dwc.joint_clip_zero_gradient`, with the advantage the loss
    actually used, i.e. after normalisation). TorchRL's own ``clip_fraction`` counts every
    ratio outside the band, on either side, which overstates how often the clip binds.
    Everything else is TorchRL's.
    """

    _diag_advantage: Tensor | None = None
    _diag_log_weight: Tensor | None = None

    def _maybe_normalize_advantage(
        self, advantage: Tensor, tensordict: TensorDictBase, *, update_norm: bool
    ) -> Tensor:
        out = super()._maybe_normalize_advantage(advantage, tensordict, update_norm=update_norm)
        self._diag_advantage = out.detach()
        return out

    def _log_weight(self, tensordict: TensorDictBase, adv_shape: Any) -> Any:
        out = super()._log_weight(tensordict, adv_shape=adv_shape)
        self._diag_log_weight = out[0].detach()
        return out

    @property
    def out_keys(self) -> list:
        keys = list(super().out_keys)
        return keys if "zero_grad_fraction_joint" in keys else keys + ["zero_grad_fraction_joint"]

    @out_keys.setter
    def out_keys(self, values: list) -> None:
        self._out_keys = values

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = cast(TensorDictBase, super().forward(tensordict))  # dispatch hides the type
        adv, log_w = self._diag_advantage, self._diag_log_weight
        self._diag_advantage = self._diag_log_weight = None
        if adv is not None and log_w is not None:
            with torch.no_grad():
                eps = float(self.clip_epsilon)
                zero = dwc.joint_clip_zero_gradient(log_w.reshape(adv.shape[:-1]), adv, eps)
                out.set("zero_grad_fraction_joint", zero.to(adv.dtype).mean())
        return out
