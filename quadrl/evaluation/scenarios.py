"""Evaluation scenarios of Sec. IV (Figs. 8-19) and their expansion into batched runs.

A scenario is a set of initial attitudes (explicit and/or seeded random draws), a set of
arm lengths and, in ``params``, a value or a list of values for any other airframe or
actuator/sensor field (``params: {motor_tau_rise: [0.01, 0.05]}``). It expands to R runs,
all simulated in one batched rollout:

- ``combine="product"`` (default): every start with every arm length and every value of
  every swept field, start-major (run ``i * A + j`` = start ``i``, arm length ``j`` when
  nothing else is swept; the ``params`` fields vary fastest, in their key order).
- ``combine="zip"``: run ``i`` takes the ``i``-th start, arm length and value of every
  list; the lists must be equally long, or of length 1 (broadcast).
- ``params_zip=True``: the ``params`` lists are first zipped into one sweep axis (equally
  long, or of length 1), e.g. ``motor_tau_rise`` and ``motor_tau_fall`` together.

:data:`SCENARIOS` is the one definition of the built-in scenarios: the library uses it
directly, and :func:`quadrl.evaluation.config.register_eval_configs` registers each entry as
an option of the Hydra ``scenario`` group (``scripts/eval.py scenario=worst_case``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, is_dataclass, make_dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from quadrl.dynamics.randomization import check_field_value, randomisable_fields
from quadrl.schema import doc

COMBINE = ("product", "zip")

SWEEPABLE = tuple(k for k in randomisable_fields() if k != "arm_length")
"""Fields a scenario may sweep under ``params`` (``arm_length`` has its own key)."""

ScenarioParams = make_dataclass(
    "ScenarioParams",
    [
        (
            name,
            Any,
            doc(
                None,
                help=f"value(s) of env.params.{name} per run; null = the env's",
                valid="null, a number or a non-empty list",
            ),
        )
        for name in SWEEPABLE
    ],
)
ScenarioParams.__module__ = __name__
ScenarioParams.__doc__ = (
    "Per-field values swept by a scenario: None (the env's value), a number or a list; "
    "a typed node so that ``scenario.params.motor_tau_rise=[0.01,0.05]`` is a plain "
    "override and a misspelt field an error."
)


class ScenarioError(ValueError):
    """A scenario value is malformed or out of range."""


@dataclass
class ScenarioConfig:
    """One evaluation scenario, in degrees, metres and seconds (``combine``: see the module
    docstring)."""

    name: str = doc("custom", help="scenario name (used in file names and tables)")
    initial_attitude_deg: Any = doc(
        None,
        help="explicit starts: [roll, pitch, yaw] or a list of them; null for none",
        unit="deg",
        valid="triples strictly inside the envelope",
        source="Sec. IV",
    )
    random_starts: int = doc(
        0,
        help="extra starts drawn uniformly per axis in +-random_range_deg (after the explicit "
        "ones)",
        valid="int >= 0",
        source="Sec. IV (Fig. 12)",
    )
    random_range_deg: float = doc(
        30.0,
        help="half-width of the random starts",
        unit="deg",
        valid="[0, angle_limit_deg)",
        source="Sec. IV (Fig. 12), decision 30",
    )
    seed: int = doc(0, help="seed of the random starts (numpy default_rng) and of the env")
    arm_length: Any = doc(
        None,
        help="arm length(s) L, a number or a list; null = env.params.arm_length; inertia, "
        "mass and drag stay those of env.params",
        unit="m",
        valid="null, > 0 or a non-empty list of > 0",
        source="Sec. IV (Figs. 10/11), decision 25",
    )
    combine: str = doc(
        "product",
        help="product: every start with every arm length and swept params value "
        "(start-major); zip: pairwise",
        valid="product, zip",
    )
    duration_s: float = doc(
        10.0,
        help="simulated time; the rollout has round(duration_s / dt) steps",
        unit="s",
        valid=">= env.params.dt",
        source="Sec. IV",
    )
    desired_attitude_deg: list[float] = doc(
        factory=lambda: [0.0, 0.0, 0.0],
        help="target [roll, pitch, yaw], the same for all runs",
        unit="deg",
        valid="one triple strictly inside the envelope",
        source="Sec. IV",
    )
    params: ScenarioParams = doc(  # type: ignore[valid-type]
        factory=ScenarioParams,
        help="per-run values of any other airframe or actuator/sensor field: "
        "params.<field>=value or =[values], swept like arm_length (e.g. "
        "params.motor_tau_rise=[0.01,0.05]); null fields keep env.params",
        valid="numbers valid for the field (SI units as env.params; _deg fields in deg)",
        source="quadrl",
    )
    params_zip: bool = doc(
        False,
        help="zip the params lists into one sweep axis (equally long) before combine",
        valid="true, false",
    )

    def to_dict(self) -> dict[str, Any]:
        """Plain values; ``params`` holds only the swept fields."""
        out = asdict(self)
        out["params"] = {k: v.tolist() for k, v in swept_params(self).items()}
        return out


SCENARIOS: dict[str, ScenarioConfig] = {
    # Fig. 8/9: PPO vs PPO-DWC from [-30, -20, -10] deg, 10 s.
    "tracking": ScenarioConfig(
        name="tracking", initial_attitude_deg=[[-30.0, -20.0, -10.0]], duration_s=10.0
    ),
    # Figs. 10/11, robustness case I: 12 arm lengths 0.1 ... 1.2 m, 10 s.
    "robustness_size": ScenarioConfig(
        name="robustness_size",
        initial_attitude_deg=[[-15.0, -10.0, -10.0]],
        arm_length=[round(0.1 * k, 1) for k in range(1, 13)],
        duration_s=10.0,
    ),
    # Fig. 12, robustness case II: 20 seeded random starts in +-30 deg, 10 s.
    "robustness_init": ScenarioConfig(
        name="robustness_init", random_starts=20, random_range_deg=30.0, seed=0, duration_s=10.0
    ),
    # Fig. 15/16: stability test from [-30, -30, -30] deg, 8 s.
    "stability": ScenarioConfig(
        name="stability", initial_attitude_deg=[[-30.0, -30.0, -30.0]], duration_s=8.0
    ),
    # Fig. 19: worst case, L = 1.5 m from [-40, -40, -40] deg, 10 s.
    "worst_case": ScenarioConfig(
        name="worst_case",
        initial_attitude_deg=[[-40.0, -40.0, -40.0]],
        arm_length=[1.5],
        duration_s=10.0,
    ),
    # Robustness map (not in the paper): 15 arm lengths x 8 start magnitudes.
    "robustness_grid": ScenarioConfig(
        name="robustness_grid",
        initial_attitude_deg=[[-5.0 * k, -5.0 * k, -5.0 * k] for k in range(1, 9)],
        arm_length=[round(0.1 * k, 1) for k in range(1, 16)],
        duration_s=10.0,
    ),
}


SCENARIO_DOCS: dict[str, str] = {
    "tracking": "Figs. 8/9 (Sec. IV.A.1): from [-30, -20, -10] deg to level, 10 s.",
    "robustness_size": "Figs. 10/11, robustness case I: arm length 0.1 ... 1.2 m (12 runs, "
    "inertia and mass unchanged) from [-15, -10, -10] deg, 10 s.",
    "robustness_init": "Fig. 12, robustness case II: 20 seeded random starts, uniform in "
    '+-30 deg per axis (the "safe range"), 10 s.',
    "stability": "Figs. 15/16 (Sec. IV.B.2): from [-30, -30, -30] deg, 8 s.",
    "worst_case": "Fig. 19 (Sec. IV.C.2): L = 1.5 m from [-40, -40, -40] deg, 10 s.",
    "robustness_grid": "Robustness map (not in the paper): 15 arm lengths 0.1 ... 1.5 m x 8 "
    "starts [-5k, -5k, -5k] deg (k = 1 ... 8), 120 runs in one batch, 10 s.",
}
"""What each built-in scenario is (docs/configuration.md's group table)."""


def get_scenario(name: str) -> ScenarioConfig:
    """A copy of a built-in scenario by name."""
    try:
        return ScenarioConfig(**SCENARIOS[name].to_dict())
    except KeyError:
        raise ScenarioError(
            f"unknown scenario {name!r}; expected one of {sorted(SCENARIOS)}"
        ) from None


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _angles(value: Any, key: str, limit_deg: float) -> NDArray[np.float64]:
    rows = value
    if isinstance(rows, list | tuple) and len(rows) == 3 and all(_finite(x) for x in rows):
        rows = [rows]
    ok = (
        isinstance(rows, list | tuple)
        and len(rows) > 0
        and all(
            isinstance(r, list | tuple) and len(r) == 3 and all(_finite(x) for x in r) for r in rows
        )
    )
    if not ok:
        raise ScenarioError(
            f"scenario.{key}={value!r} is invalid: expected [roll, pitch, yaw] or a non-empty "
            f"list of such triples of finite numbers in degrees, e.g. [[-30,-20,-10],[10,0,5]] "
            "(null for no explicit starts)"
        )
    a = np.array(rows, dtype=np.float64).reshape(-1, 3)
    if (np.abs(a) >= limit_deg).any():
        raise ScenarioError(
            f"scenario.{key}={value!r} is invalid: every angle must lie strictly inside the "
            f"+-{limit_deg:g} deg flight envelope"
        )
    return a


def initial_attitudes(sc: ScenarioConfig, limit_deg: float = 45.0) -> NDArray[np.float64]:
    """``(S, 3)`` starts in deg: the explicit ones, then ``random_starts`` seeded draws."""
    parts = []
    if sc.initial_attitude_deg is not None:
        parts.append(_angles(sc.initial_attitude_deg, "initial_attitude_deg", limit_deg))
    n = sc.random_starts
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ScenarioError(f"scenario.random_starts={n!r} is invalid: expected an int >= 0")
    if n:
        r = sc.random_range_deg
        if not (_finite(r) and 0 <= r < limit_deg):
            raise ScenarioError(
                f"scenario.random_range_deg={r!r} is invalid: expected 0 <= range < {limit_deg:g}"
            )
        rng = np.random.default_rng(sc.seed)
        parts.append(rng.uniform(-r, r, size=(n, 3)))
    if not parts:
        raise ScenarioError(
            f"scenario {sc.name!r} has no starts: set scenario.initial_attitude_deg "
            "(e.g. [[-30,-20,-10]]) or scenario.random_starts > 0"
        )
    return np.concatenate(parts, axis=0)


def arm_lengths(sc: ScenarioConfig, default: float) -> NDArray[np.float64]:
    """``(A,)`` arm lengths in m (``default`` where the scenario gives none)."""
    value = sc.arm_length
    if value is None:
        value = [default]
    elif _finite(value):
        value = [value]
    ok = isinstance(value, list | tuple) and len(value) > 0 and all(_finite(x) for x in value)
    if not ok or any(x <= 0 for x in value):
        raise ScenarioError(
            f"scenario.arm_length={sc.arm_length!r} is invalid: expected a number or a "
            "non-empty list of finite arm lengths > 0 in metres, e.g. [0.31, 0.6]"
        )
    return np.array(value, dtype=np.float64)


def swept_params(sc: ScenarioConfig) -> dict[str, NDArray[np.float64]]:
    """``{field: (P,)}`` values of every ``scenario.params`` field, validated."""
    given: Any = sc.params if sc.params is not None else {}
    if is_dataclass(given) and not isinstance(given, type):
        given = {f.name: getattr(given, f.name) for f in fields(given)}
    if not isinstance(given, Mapping):
        raise ScenarioError(f"scenario.params={given!r} is invalid: expected a mapping")
    out: dict[str, NDArray[np.float64]] = {}
    for name, value in given.items():
        if value is None:
            continue
        if name not in SWEEPABLE:
            raise ScenarioError(
                f"scenario.params.{name} is invalid: expected one of {SWEEPABLE} "
                "(arm lengths: scenario.arm_length)"
            )
        values = [value] if _finite(value) else value
        ok = isinstance(values, list | tuple) and len(values) > 0
        if not ok or not all(_finite(x) for x in values):
            raise ScenarioError(
                f"scenario.params.{name}={value!r} is invalid: expected a number or a "
                "non-empty list of finite numbers"
            )
        for x in values:
            try:
                check_field_value(name, x)
            except (TypeError, ValueError) as err:
                raise ScenarioError(f"scenario.params.{name}={value!r} is invalid: {err}") from None
        out[str(name)] = np.array(values, dtype=np.float64)
    return out


@dataclass(frozen=True)
class ScenarioRuns:
    """A scenario expanded to R runs.

    Attributes:
        initial_attitude_deg: ``(R, 3)`` deg.
        arm_length: ``(R,)`` m.
        desired_attitude_deg: ``(3,)`` deg.
        num_steps: control steps per run.
        params: ``{field: (R,)}`` per-run values of the swept ``scenario.params`` fields.
    """

    initial_attitude_deg: NDArray[np.float64]
    arm_length: NDArray[np.float64]
    desired_attitude_deg: NDArray[np.float64]
    num_steps: int
    params: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def num_runs(self) -> int:
        return int(self.arm_length.shape[0])


def expand(
    sc: ScenarioConfig, dt: float, default_arm_length: float, limit_deg: float = 45.0
) -> ScenarioRuns:
    """Validate a scenario and expand it to runs; raises :class:`ScenarioError`.

    Args:
        sc: the scenario.
        dt: control step (s).
        default_arm_length: the env's arm length (m), used where the scenario has none.
        limit_deg: flight-envelope half-width (deg).
    """
    starts = initial_attitudes(sc, limit_deg)
    arms = arm_lengths(sc, default_arm_length)
    desired = _angles(sc.desired_attitude_deg, "desired_attitude_deg", limit_deg)
    if desired.shape[0] != 1:
        raise ScenarioError(
            f"scenario.desired_attitude_deg={sc.desired_attitude_deg!r} is invalid: expected "
            "one [roll, pitch, yaw] triple in degrees"
        )
    if not (_finite(sc.duration_s) and sc.duration_s >= dt):
        raise ScenarioError(
            f"scenario.duration_s={sc.duration_s!r} is invalid: expected a number >= dt={dt:g} s"
        )
    swept = swept_params(sc)
    if sc.params_zip and swept:
        p = max(len(v) for v in swept.values())
        if any(len(v) not in (1, p) for v in swept.values()):
            lengths = {k: len(v) for k, v in swept.items()}
            raise ScenarioError(
                f"scenario.params_zip=true needs equally long params lists (or length 1), "
                f"got {lengths}"
            )
        swept = {k: np.resize(v, p) for k, v in swept.items()}
        sizes = [len(starts), len(arms), p]
    else:
        sizes = [len(starts), len(arms), *(len(v) for v in swept.values())]
    if sc.combine == "product":
        idx = np.unravel_index(np.arange(int(np.prod(sizes))), sizes)
    elif sc.combine == "zip":
        r = max(sizes)
        if any(n not in (1, r) for n in sizes):
            names = ["starts", "arm lengths", *(f"params.{k}" for k in swept)]
            got = ", ".join(f"{n} {name}" for n, name in zip(sizes, names, strict=True))
            raise ScenarioError(
                "scenario.combine=zip needs as many starts as arm lengths and swept values "
                f"(or one of any), got {got}"
            )
        idx = tuple(np.arange(r) % n for n in sizes)
    else:
        raise ScenarioError(
            f"scenario.combine={sc.combine!r} is invalid: expected one of {COMBINE}"
        )
    return ScenarioRuns(
        initial_attitude_deg=starts[idx[0]],
        arm_length=arms[idx[1]],
        desired_attitude_deg=desired[0],
        num_steps=max(1, round(sc.duration_s / dt)),
        params=(
            {k: v[idx[2]] for k, v in swept.items()}
            if sc.params_zip and swept
            else {k: v[i] for (k, v), i in zip(swept.items(), idx[2:], strict=True)}
        ),
    )
