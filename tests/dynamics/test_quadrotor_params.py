"""QuadrotorParams: Table 2 defaults and validation that names the bad value."""

from __future__ import annotations

import math
import re

import pytest
import torch

from quadrl.dynamics import DynamicsCoefficients, QuadrotorParams


def test_table2_defaults_and_decisions():
    p = QuadrotorParams()
    assert (p.arm_length, p.thrust_coeff, p.yaw_coeff, p.rotor_inertia) == (
        0.31, 0.000572, 0.000172, 0.0073,
    )  # fmt: skip
    assert (p.inertia_x, p.inertia_y, p.inertia_z) == (0.008, 0.008, 0.03)
    assert (p.drag_x, p.drag_y, p.drag_z) == (0.001, 0.001, 0.001)
    assert (p.omega_max, p.total_lift, p.dt) == (100.0, 2.0, 0.02)
    assert p.rate_limit == pytest.approx(math.radians(258.0))
    assert p.angle_limit == pytest.approx(math.radians(45.0))
    assert (p.integrator, p.substeps) == ("euler", 1)
    assert p.hover_throttle == 0.5
    # docs/deviations.md row 1 sanity check: 4 rotors at 0.5 throttle lift about 11.4 N
    assert 4 * p.thrust_coeff * p.omega_max**2 * 0.5 == pytest.approx(11.44)


def test_folded_coefficients_by_hand():
    c = DynamicsCoefficients.from_params(QuadrotorParams(), dtype=torch.float64)
    assert c.roll_gain == pytest.approx(0.31 * 0.000572 * 100.0**2 / 0.008)
    assert c.pitch_gain == pytest.approx(0.31 * 0.000572 * 100.0**2 / 0.008)
    assert c.yaw_gain == pytest.approx(0.000172 * 100.0**2 / 0.03)
    assert c.gyro_x == pytest.approx(0.0073 * 100.0 / 0.008)
    assert c.cross_x == pytest.approx((0.008 - 0.03) / 0.008)
    assert c.cross_y == pytest.approx((0.03 - 0.008) / 0.008)
    assert c.cross_z == 0.0


@pytest.mark.parametrize("field", ["inertia_x", "inertia_y", "inertia_z"])
@pytest.mark.parametrize("value", [0.0, -0.008])
def test_non_positive_inertia_raises(field, value):
    with pytest.raises(ValueError, match=re.escape(f"{field} must be > 0.0, got {value!r}")):
        QuadrotorParams(**{field: value})


def test_non_positive_inertia_in_a_per_env_tensor_raises():
    with pytest.raises(
        ValueError, match=re.escape("inertia_y must be > 0.0, got tensor([ 0.0080, -0.0010])")
    ):
        QuadrotorParams(inertia_y=torch.tensor([0.008, -0.001]))


@pytest.mark.parametrize("dt", [0.0, -0.02, math.nan, math.inf])
def test_bad_dt_raises(dt):
    with pytest.raises(ValueError, match=rf"dt must be .*got {dt!r}"):
        QuadrotorParams(dt=dt)


@pytest.mark.parametrize("field", ["dt", "rate_limit", "angle_limit"])
def test_bool_numerical_field_raises(field):
    # True was taken as 1 (a 1 s control step, a 1 rad envelope)
    with pytest.raises(TypeError, match=f"{field} must be a float, got True"):
        QuadrotorParams(**{field: True})


def test_tensor_dt_raises():
    with pytest.raises(TypeError, match="dt must be a float"):
        QuadrotorParams(dt=torch.tensor(0.02))


@pytest.mark.parametrize(
    "field", ["arm_length", "thrust_coeff", "rotor_inertia", "drag_z", "omega_max"]
)
def test_nan_raises(field):
    with pytest.raises(ValueError, match=rf"{field} must be finite, got nan"):
        QuadrotorParams(**{field: math.nan})
    with pytest.raises(ValueError, match=rf"{field} must be finite"):
        QuadrotorParams(**{field: torch.tensor([0.3, math.nan])})


@pytest.mark.parametrize("shape", [(2, 3), (1, 1), (4, 1)])
def test_wrong_tensor_shape_raises(shape):
    with pytest.raises(
        ValueError,
        match=re.escape(f"arm_length must be a scalar or a (N,) tensor, got shape {shape}"),
    ):
        QuadrotorParams(arm_length=torch.full(shape, 0.3))


def test_per_env_tensors_of_different_lengths_are_rejected():
    p = QuadrotorParams(arm_length=torch.full((3,), 0.3), inertia_x=torch.full((4,), 0.008))
    with pytest.raises(ValueError, match=r"disagree in length: \[3, 4\]"):
        _ = p.batch_size


def test_integer_tensor_raises():
    with pytest.raises(TypeError, match="arm_length must be a floating tensor"):
        QuadrotorParams(arm_length=torch.tensor([1, 2]))


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"rotor_inertia": -1e-3}, "rotor_inertia must be >= 0"),
        ({"drag_x": -1e-3}, "drag_x must be >= 0"),
        ({"total_lift": 4.5}, r"total_lift must be in \(0, 4\], got 4.5"),
        ({"total_lift": 0.0}, "total_lift must be > 0"),
        ({"angle_limit": 2.0}, "angle_limit must be below pi/2 rad, got 2.0"),
        ({"rate_limit": 0.0}, "rate_limit must be > 0"),
        ({"integrator": "rk45"}, "integrator must be one of .*got 'rk45'"),
        ({"substeps": 0}, "substeps must be >= 1, got 0"),
        ({"arm_length": "0.3"}, "arm_length must be a number or tensor, got '0.3'"),
        ({"arm_length": True}, "arm_length must be a number or tensor, got True"),
    ],
)
def test_other_invalid_values_raise(changes, match):
    with pytest.raises((ValueError, TypeError), match=match):
        QuadrotorParams(**changes)


def test_substeps_must_be_int():
    with pytest.raises(TypeError, match="substeps must be an int, got 2.0"):
        QuadrotorParams(substeps=2.0)


def test_replace_validates_again():
    p = QuadrotorParams()
    assert p.replace(arm_length=0.6).arm_length == 0.6
    with pytest.raises(ValueError, match="arm_length must be > 0.0, got -0.6"):
        p.replace(arm_length=-0.6)


def test_zero_rotor_inertia_and_drag_are_allowed():
    p = QuadrotorParams(rotor_inertia=0.0, drag_x=0.0, drag_y=0.0, drag_z=0.0)
    assert p.rotor_inertia == 0.0


def test_batch_size():
    assert QuadrotorParams().batch_size is None
    assert QuadrotorParams(arm_length=torch.full((7,), 0.3)).batch_size == 7
    assert QuadrotorParams(arm_length=torch.tensor(0.3)).batch_size is None
