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
