"""PD and PID laws, usable inside the SAS transform and as stand-alone baseline policies."""

from quadrl.controllers.laws import PRESETS, PDGains, get_preset, mix, pd_throttle, pd_torque
from quadrl.controllers.pd import PDController

__all__ = ["PRESETS", "PDController", "PDGains", "get_preset", "mix", "pd_throttle", "pd_torque"]
