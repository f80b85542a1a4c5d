"""The PD law of Eqs. (16)-(17) as a stand-alone baseline policy."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from quadrl import keys
from quadrl.controllers.laws import PDGains, check_total_lift, get_preset, pd_throttle
from quadrl.dynamics.params import ParamValue


class PDController(TensorDictModuleBase):
    """PD attitude controller with the interface of a trained actor on the bare env.

    Reads ``"attitude"``, ``"rates"`` (or ``"measured_attitude"`` / ``"measured_rates"``
    where the env has a sensor model on) and ``"desired_attitude"`` (present in every env
    tensordict, unaffected by observation normalisation) and writes ``"action"``: the
    rotor throttles ``clip(k(s), 0, 1)``, shape ``(*B, 4)``.

    Args:
        gains: :class:`PDGains` or a Table 3 preset name.
        total_lift: T of Eq. (17), a float or a ``(N,)`` tensor (read at every call:
            ``env.total_lift`` follows a randomised lift redrawn at the env's resets).
    """

    in_keys = [keys.ATTITUDE, keys.RATES, keys.DESIRED_ATTITUDE]
    out_keys = ["action"]

    def __init__(self, gains: PDGains | str = "param_iii", total_lift: ParamValue = 2.0) -> None:
        super().__init__()
        self.gains = get_preset(gains) if isinstance(gains, str) else gains
        if not isinstance(self.gains, PDGains):
            raise TypeError(f"PDController.gains must be PDGains or a preset name, got {gains!r}")
        check_total_lift(total_lift, "PDController.total_lift")
        self.total_lift = total_lift

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        attitude, rates = keys.measured_state(tensordict)  # what the sensors report
        error = attitude - tensordict.get(keys.DESIRED_ATTITUDE)
        lift = self.total_lift
        if isinstance(lift, torch.Tensor):
            lift = lift.to(error)
        throttle = pd_throttle(error, rates, self.gains, lift)
        tensordict.set("action", throttle.clamp(0.0, 1.0))
        return tensordict
