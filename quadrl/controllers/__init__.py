"""PD and PID laws, usable inside the SAS transform and as stand-alone baseline policies."""

from quadrl.controllers.laws import PRESETS, PDGains, get_preset, mix, pd_throttle, pd_torque
from quadrl.controllers.pd import PDController
from quadrl.controllers.pid import DEFAULT_PID_GAINS, PIDController, PIDGains

__all__ = [
    "DEFAULT_PID_GAINS",
    "PRESETS",
    "PDController",
    "PDGains",
    "PIDController",
    "PIDGains",
    "get_preset",
    "mix",
    "pd_throttle",
    "pd_torque",
]
