"""core.geometry: the one yaw <-> quaternion pair, against scipy's rotations."""

from __future__ import annotations

import math

from hypothesis import given, strategies as st
import pytest
from scipy.spatial.transform import Rotation

from unicycle_tracking.core.geometry import quaternion_yaw, yaw_of, yaw_quaternion

ANGLES = st.floats(-math.pi, math.pi, allow_nan=False)


@given(ANGLES)
def test_yaw_quaternion_is_scipys_rotation_about_z(theta: float) -> None:
    expected = Rotation.from_euler('z', theta).as_quat()  # (x, y, z, w)
    got = yaw_quaternion(theta)
    sign = 1.0 if expected[3] * got[3] + expected[2] * got[2] >= 0.0 else -1.0
    assert got == pytest.approx(tuple(sign * c for c in expected), abs=1e-12)


@given(ANGLES)
def test_the_pair_round_trips(theta: float) -> None:
    yaw = quaternion_yaw(*yaw_quaternion(theta))
    assert yaw is not None
    assert abs(math.remainder(yaw - theta, math.tau)) < 1e-12


@given(ANGLES, st.floats(0.5, 2.0))
def test_yaw_of_is_scale_free_and_unchecked(theta: float, scale: float) -> None:
    q = tuple(scale * c for c in yaw_quaternion(theta))
    assert abs(math.remainder(yaw_of(*q) - theta, math.tau)) < 1e-12
    if abs(scale - 1.0) > 2e-3:
        assert quaternion_yaw(*q) is None
