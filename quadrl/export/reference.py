"""The PyTorch reference of an exported controller (also what TorchScript and ONNX trace)."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from quadrl.controllers.laws import PDGains, pd_gain_matrix
from quadrl.export.spec import Affine, Clip, ControllerSpec, History


class ReferenceController(nn.Module):
    """``forward(attitude_error_rad, rates_rad_s[, state]) -> throttle[, next_state]``.

    Shapes: errors and rates ``(B, 3)`` (rad, rad/s), throttle ``(B, 4)`` in [0, 1] in the
    paper's rotor order. A controller with history (:attr:`stateful`) also takes and
    returns ``state`` ``(B, 1 + state_dim)``: a started flag, then the previous inputs of
    each history stage; start from :meth:`initial_state` (``state0`` repeated). Every
    operation mirrors the training pipeline's (``docs/spec.md``), so that float32 results
    agree to rounding.
    """

    center: Tensor
    half_width: Tensor
    gain_matrix: Tensor
    state0: Tensor

    def __init__(self, spec: ControllerSpec) -> None:
        super().__init__()
        self.spec = spec
        self.stateful = spec.stateful
        self.state_dim = spec.state_dim
        self._affine: list[tuple[str, ...]] = []
        for i, st in enumerate(spec.stages):
            if isinstance(st, Affine):
                names = tuple(f"stage{i}_{k}" for k in ("mul", "sub", "div", "add"))
                for name, t in zip(names, (st.mul, st.sub, st.div, st.add), strict=True):
                    self.register_buffer(name, t.detach().float().clone())
                self._affine.append(names)
        self.nets = nn.ModuleList(_mlp(net) for net in spec.mlp.nets)
        self.requires_grad_(False)  # a controller: exports return plain tensors
        self.register_buffer("center", spec.mlp.center.detach().float().clone())
        self.register_buffer("half_width", spec.mlp.half_width.detach().float().clone())
        sas = spec.sas
        self.has_sas = sas is not None
        if sas is not None:
            # laws.pd_throttle's (6, 4) matrix as a buffer: a trace must see the same graph
            # on every call, and the cache would hand it a constant only from the second
            gains = PDGains(k_p=sas.k_p, k_d=sas.k_d)
            k = pd_gain_matrix(gains, torch.device("cpu"), torch.float32).clone()
            self.register_buffer("gain_matrix", k)
            self.total_lift = float(sas.total_lift)
        if self.stateful:
            # the state after a reset, kept in exports (TorchScript: ``module.state0``)
            parts = [torch.zeros(1, 1)]
            for st in spec.stages:
                if isinstance(st, History):
                    parts.append(torch.full((1, st.state_dim), float(st.padding_value)))
            self.register_buffer("state0", torch.cat(parts, dim=-1))

    def initial_state(self, batch: int = 1) -> Tensor:
        """State after a reset: ``(batch, 1 + state_dim)``, not started, buffers at their
        constant padding (overwritten by the first input for ``"same"`` padding)."""
        if not self.stateful:
            raise ValueError("this controller has no memory")
        return self.state0.repeat(batch, 1)

    def forward(self, attitude_error_rad: Tensor, rates_rad_s: Tensor, state: Tensor | None = None):
        x = torch.cat((attitude_error_rad, rates_rad_s), dim=-1)
        if self.stateful and state is None:
            raise ValueError("this controller has history: pass state (see initial_state)")
        next_parts: list[Tensor] = []
        started = state[:, :1] if state is not None else None
        offset, affine = 1, iter(self._affine)
        for st in self.spec.stages:
            if isinstance(st, Affine):
                mul, sub, div, add = (getattr(self, n) for n in next(affine))
                x = (x * mul - sub) / div + add  # ObservationNorm's operation order
            elif isinstance(st, Clip):
                x = x.clamp(_bound(st.low), _bound(st.high))  # ClipTransform's clamp
            else:
                assert state is not None and started is not None
                prev = state[:, offset : offset + st.state_dim]
                offset += st.state_dim
                if st.padding == "same":  # the first input fills the buffer after a reset
                    prev = torch.where(started > 0, prev, x.repeat(1, st.frames - 1))
                x = torch.cat((prev, x), dim=-1)  # oldest first, as CatFrames
                next_parts.append(x[:, st.in_dim :])
        out = torch.cat([net(x) for net in self.nets], dim=-1)
        action = self.center + self.half_width * out  # the Gaussian's mean (quadrl.models)
        if self.has_sas:
            # Eq. 14 with k(s) of Eqs. 16-17 (sign: docs/deviations.md) from the physical
            # error and rates, in laws.pd_throttle's operation order
            k = torch.cat((attitude_error_rad, rates_rad_s), dim=-1) @ self.gain_matrix
            action = k.add(self.total_lift, alpha=0.25) + action
        throttle = action.clamp(0.0, 1.0)
        if not self.stateful:
            return throttle
        assert started is not None
        return throttle, torch.cat([torch.ones_like(started), *next_parts], dim=-1)


def _bound(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _mlp(layers) -> nn.Sequential:
    mods: list[nn.Module] = []
    for i, (w, b) in enumerate(layers):
        lin = nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(w)
            lin.bias.copy_(b)
        mods.append(lin)
        if i < len(layers) - 1:
            mods.append(nn.Tanh())
    return nn.Sequential(*mods)
