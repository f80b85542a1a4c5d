"""The env's adapter over the actuator, sensor and disturbance models of
:mod:`quadrl.dynamics` (rotor lag, command delay, sensor noise and bias, external torques).

:class:`NonidealModels` holds the per-env model parameters (refreshed whenever the env
redraws them), the state a model carries across steps lives in the tensordict (keys in
:mod:`quadrl.keys`), so a collector's carrier or a checkpoint holds it. A model is *on*
when any env may have a nonzero setting (its value or its randomisation range); a model
that is off costs nothing in the step.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor
from torchrl.data import Bounded, Unbounded

from quadrl import keys
from quadrl.dynamics import NonidealParams, QuadrotorParams
from quadrl.dynamics.actuators import delay_command, lag_decay, rotor_lag
from quadrl.dynamics.disturbances import (
    control_authority,
    draw_impulses,
    draw_torque,
    inertia,
    torque_to_acceleration,
)
from quadrl.dynamics.sensors import draw_bias, measure

_DEG = math.pi / 180.0


class NonidealModels:
    """Per-env parameters and step functions of the non-ideal models.

    Args:
        highest: the largest value each :class:`NonidealParams` field may take in any env
            (its value or its randomisation range's upper end); decides which models are on
            and the length of the delay line.
        num_envs: N. device: torch device. dtype: state dtype. dt: control step (s).
    """

    def __init__(
        self,
        highest: dict[str, float],
        num_envs: int,
        device: torch.device,
        dtype: torch.dtype,
        dt: float,
        track_command: bool = False,
    ) -> None:
        self.n, self.device, self.dtype, self.dt = num_envs, device, dtype, dt
        self.track_command = track_command  # keep the last command (action-rate penalty)
        self.lag = highest["motor_tau_rise"] > 0 or highest["motor_tau_fall"] > 0
        self.max_delay = int(highest["command_delay"])
        self.delay = self.max_delay > 0
        self.noise = highest["noise_attitude_deg"] > 0 or highest["noise_rates_deg"] > 0
        self.bias = highest["bias_attitude_deg"] > 0 or highest["bias_rates_deg"] > 0
        self.disturbance = highest["disturbance_torque"] > 0
        self.impulses = highest["impulse_prob"] > 0 and highest["impulse_torque"] > 0

    @property
    def actuated(self) -> bool:
        """Whether the applied throttle differs from the command (lag or delay on)."""
        return self.lag or self.delay

    @property
    def sensed(self) -> bool:
        """Whether the measured state differs from the true one (noise or bias on)."""
        return self.noise or self.bias

    @property
    def disturbed(self) -> bool:
        return self.disturbance or self.impulses

    def refresh(self, values: dict[str, Tensor], airframe: QuadrotorParams) -> None:
        """Derive the step's per-env tensors from the ``(N,)`` float64 ``values`` of every
        :class:`NonidealParams` field and the (per-env) airframe."""
        v = {k: values[k].to(self.dtype) for k in NonidealParams.fields()}
        self.decay_rise = lag_decay(v["motor_tau_rise"], self.dt)
        self.decay_fall = lag_decay(v["motor_tau_fall"], self.dt)
        self.delay_steps = values["command_delay"].round().long()
        att = torch.stack([v["noise_attitude_deg"] * _DEG] * 3, -1)
        rat = torch.stack([v["noise_rates_deg"] * _DEG] * 3, -1)
        self.noise_std = torch.cat((att, rat), -1)
        att = torch.stack([v["bias_attitude_deg"] * _DEG] * 3, -1)
        rat = torch.stack([v["bias_rates_deg"] * _DEG] * 3, -1)
        self.bias_range = torch.cat((att, rat), -1)
        self.authority = control_authority(airframe, self.n, self.device, self.dtype)
        self.inertia = inertia(airframe, self.n, self.device, self.dtype)
        self.disturbance_fraction = v["disturbance_torque"]
        self.impulse_prob = v["impulse_prob"]
        self.impulse_fraction = v["impulse_torque"]

    # ------------------------------------------------------------------ specs and reset
    def specs(self) -> dict[str, object]:
        """Observation-spec entries of the state the models carry."""
        n, dev, dt = self.n, self.device, self.dtype
        out: dict[str, object] = {}
        if self.actuated or self.track_command:
            out[keys.COMMANDED_ACTION] = Bounded(0.0, 1.0, (n, 4), device=dev, dtype=dt)
        if self.lag:
            out[keys.ROTOR_SPEED] = Bounded(0.0, 1.0, (n, 4), device=dev, dtype=dt)
        if self.delay:
            shape = (n, self.max_delay, 4)
            out[keys.COMMAND_BUFFER] = Bounded(0.0, 1.0, shape, device=dev, dtype=dt)
        if self.disturbance:
            out[keys.DISTURBANCE_TORQUE] = Unbounded((n, 3), device=dev, dtype=dt)
        if self.bias:
            out[keys.SENSOR_BIAS] = Unbounded((n, 6), device=dev, dtype=dt)
        if self.sensed:
            out[keys.MEASURED_ATTITUDE] = Unbounded((n, 3), device=dev, dtype=dt)
            out[keys.MEASURED_RATES] = Unbounded((n, 3), device=dev, dtype=dt)
        return out

    def reset_state(self, hover: Tensor, generator: torch.Generator) -> dict[str, Tensor]:
        """Fresh model state for every env (TorchRL keeps the old one where an env is not
        reset): rotors and the delay line at the hover throttle ``hover`` ``(N,)``, a new
        per-episode disturbance torque and sensor bias."""
        out: dict[str, Tensor] = {}
        hover4 = hover.to(self.dtype).unsqueeze(-1).expand(self.n, 4)
        if self.actuated or self.track_command:
            out[keys.COMMANDED_ACTION] = hover4.clone()
        if self.lag:
            out[keys.ROTOR_SPEED] = hover4.sqrt()
        if self.delay:
            out[keys.COMMAND_BUFFER] = hover4.unsqueeze(1).expand(-1, self.max_delay, 4).clone()
        if self.disturbance:
            out[keys.DISTURBANCE_TORQUE] = draw_torque(
                self.authority, self.disturbance_fraction, generator
            )
        if self.bias:
            out[keys.SENSOR_BIAS] = draw_bias(self.bias_range, generator)
        return out

    # ------------------------------------------------------------------ step
    def actuate(self, td, command: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """Delay, then lag the commanded throttle ``(N, 4)``: the throttle applied over the
        step and the models' next state."""
        out: dict[str, Tensor] = {keys.COMMANDED_ACTION: command}
        throttle = command
        if self.delay:
            throttle, out[keys.COMMAND_BUFFER] = delay_command(
                td.get(keys.COMMAND_BUFFER), command, self.delay_steps
            )
        if self.lag:
            speed = rotor_lag(
                td.get(keys.ROTOR_SPEED), throttle.sqrt(), self.decay_rise, self.decay_fall
            )
            out[keys.ROTOR_SPEED] = speed
            # the speed reached at the end of the step is held over it (exact for a step)
            throttle = speed.square()
        return throttle, out

    def external_acceleration(self, td, generator: torch.Generator) -> Tensor:
        """``(N, 3)`` angular acceleration (rad/s^2) of this step's external torque: the
        episode's constant torque plus a random impulse."""
        torque = td.get(keys.DISTURBANCE_TORQUE) if self.disturbance else None
        if self.impulses:
            kick = draw_impulses(
                self.authority, self.impulse_prob, self.impulse_fraction, generator
            )
            torque = kick if torque is None else torque + kick
        assert torque is not None
        return torque_to_acceleration(torque, self.inertia)

    def measure(
        self, attitude: Tensor, rates: Tensor, td, generator: torch.Generator
    ) -> tuple[Tensor, Tensor]:
        """Measured ``(attitude, rates)``, each ``(N, 3)``: true state + bias + noise."""
        bias = td.get(keys.SENSOR_BIAS) if self.bias else torch.zeros_like(self.noise_std)
        std = self.noise_std if self.noise else torch.zeros_like(self.noise_std)
        m = measure(torch.cat((attitude, rates), -1), bias, std, generator)
        return m[:, :3], m[:, 3:]
