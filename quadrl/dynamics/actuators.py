"""Actuator models: a first-order rotor-speed lag and an integer command delay.

Pure torch; device and dtype follow the inputs. Throttles are ``a = Omega^2 / Omega_m^2``
in [0, 1] (as in :mod:`quadrl.dynamics.model`), rotor speeds ``w = Omega / Omega_m =
sqrt(a)``. Per-env parameters have shape ``(N,)`` and broadcast over the rotors.
"""

from __future__ import annotations

import torch
from torch import Tensor


def lag_decay(tau: Tensor, dt: float) -> Tensor:
    """``exp(-dt / tau)``, the exact per-step decay of a first-order lag; 0 where
    ``tau == 0`` (no lag)."""
    safe = torch.where(tau > 0, tau, torch.ones_like(tau))
    return torch.where(tau > 0, torch.exp(-dt / safe), torch.zeros_like(tau))


def rotor_lag(speed: Tensor, command: Tensor, decay_rise: Tensor, decay_fall: Tensor) -> Tensor:
    """One control step of the rotor-speed lag ``w' = (w_c - w) / tau``.

    The lag acts on the rotor speed (as in learning-to-fly / RLtools), not on the throttle:
    the motor's electrical and mechanical dynamics set how fast ``Omega`` follows its
    command. The command is held over the step, so the step is the lag's exact solution
    ``w(t + dt) = w_c + (w(t) - w_c) exp(-dt / tau)``, with ``tau`` the rise constant while
    ``w_c >= w`` and the fall constant otherwise (Aerial Gym's tau_inc / tau_dec).

    Args:
        speed: ``(N, 4)`` rotor speeds ``w`` at the start of the step, in [0, 1].
        command: ``(N, 4)`` commanded speeds ``w_c = sqrt(a_c)``, in [0, 1].
        decay_rise: ``(N,)`` or scalar ``exp(-dt / tau_rise)`` (:func:`lag_decay`).
        decay_fall: ``(N,)`` or scalar ``exp(-dt / tau_fall)``.

    Returns:
        ``(N, 4)`` rotor speeds at the end of the step.
    """
    rise = decay_rise.unsqueeze(-1) if decay_rise.ndim else decay_rise
    fall = decay_fall.unsqueeze(-1) if decay_fall.ndim else decay_fall
    decay = torch.where(command >= speed, rise, fall)
    return command + (speed - command) * decay


def delay_command(buffer: Tensor, command: Tensor, delay: Tensor) -> tuple[Tensor, Tensor]:
    """Push ``command`` into the delay line and read the command issued ``delay`` steps ago.

    Args:
        buffer: ``(N, D, 4)`` the last D commands, most recent first (D >= max delay).
        command: ``(N, 4)`` this step's command.
        delay: ``(N,)`` int64 delays in control steps, each in [0, D].

    Returns:
        ``(applied, buffer)``: ``(N, 4)`` the command of step ``t - delay`` and the
        ``(N, D, 4)`` updated line.
    """
    line = torch.cat((command.unsqueeze(1), buffer), dim=1)  # (N, D + 1, 4), newest first
    idx = delay.view(-1, 1, 1).expand(-1, 1, line.shape[-1])
    applied = line.gather(1, idx).squeeze(1)
    return applied, line[:, : buffer.shape[1]]
