"""TensorDict keys of the quadrotor domain, named in one place.

TorchRL's own keys (``"action"``, ``("next", "reward")``, ``"done"``, ``"state_value"``,
``"action_log_prob"``) keep their default names and are not repeated here.
"""

OBSERVATION = "observation"
"""(*B, 6) normalised ``[e_phi, e_theta, e_psi] / angle_limit`` and ``[p, q, r] / rate_limit``."""

ATTITUDE = "attitude"
"""(*B, 3) Euler angles ``[phi, theta, psi]`` in rad."""

RATES = "rates"
"""(*B, 3) angular rates ``[phi_dot, theta_dot, psi_dot]`` in rad/s."""

DESIRED_ATTITUDE = "desired_attitude"
"""(*B, 3) target Euler angles in rad."""

STEP_COUNT = "step_count"
"""(*B, 1) int64 steps taken in the current episode."""

APPLIED_ACTION = "applied_action"
"""(*B, 4) rotor throttles actually applied on the transition into this state, in [0, 1]."""

ARM_LENGTH = "arm_length"
"""(*B, 1) arm length of each env's airframe in m (per-env parameters may vary)."""

LOG_PROB_DIMS = "action_log_prob_dims"
"""(*B, 4) per-dimension log-probability of ``"action"`` under the behaviour policy,
stored at collection time (DWC ratios are taken against it)."""

LOC = "loc"
SCALE = "scale"

# Actuator, sensor and disturbance models (quadrl.dynamics.nonideal); present only when the
# model is on.
COMMANDED_ACTION = "commanded_action"
"""(*B, 4) throttle commanded on the transition into this state (before delay and lag)."""

ROTOR_SPEED = "rotor_speed"
"""(*B, 4) normalised rotor speeds ``Omega / Omega_m`` of the rotor lag, in [0, 1]."""

COMMAND_BUFFER = "command_buffer"
"""(*B, D, 4) the last D commanded throttles, most recent first (command delay)."""

DISTURBANCE_TORQUE = "disturbance_torque"
"""(*B, 3) constant external body torque of the episode in N m."""

SENSOR_BIAS = "sensor_bias"
"""(*B, 6) per-episode bias of the measured ``[attitude (rad), rates (rad/s)]``."""

MEASURED_ATTITUDE = "measured_attitude"
"""(*B, 3) attitude as the sensors report it (rad): true + bias + noise."""

MEASURED_RATES = "measured_rates"
"""(*B, 3) rates as the sensors report them (rad/s)."""

PRIVILEGED = "privileged"
"""(*B, P) privileged information for an asymmetric critic (true parameters and state);
see :meth:`quadrl.envs.QuadrotorAttitudeEnv.privileged_layout`."""


def measured_state(tensordict) -> tuple:
    """``(attitude, rates)`` as the sensors report them: the measured keys when the env
    has a sensor model on, else the true state."""
    att = tensordict.get(MEASURED_ATTITUDE, None)
    if att is None:
        return tensordict.get(ATTITUDE), tensordict.get(RATES)
    return att, tensordict.get(MEASURED_RATES)
