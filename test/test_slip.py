"""Skid-steer slip: the calibrated emulated base and the ICR slip compensation, without ROS.

Expectations are independent of the code under test: the kinematic identity between the
two emulated bases, hand-computed circles of a base whose centre of rotation lies ahead of
base_link, least-squares estimates computed here from their definition, and properties of
the closed loop on core.basesim (no divergence, the stop, noise).
"""

from __future__ import annotations

import dataclasses
import random

import pytest

from unicycle_tracking.core.diffdrive import DiffDriveConfig, DiffDriveModel, OdomSchedule
from unicycle_tracking.core.scenario import (
    base_from_params, load_parameter_file, merge_sections, resolve_scenario_path)


def base(name: str) -> tuple[DiffDriveConfig, OdomSchedule]:
    path = resolve_scenario_path(name)
    return base_from_params(merge_sections(load_parameter_file(path), str(path)),
                            where=str(path))


def test_the_calibrated_base_is_the_skid_base_behind_a_calibrated_driver() -> None:
    skid, skid_clock = base('skid_steer')
    calibrated, clock = base('skid_steer_calibrated')
    # Same base, limits and odometry clock; only the driver's conversion differs.
    assert clock == skid_clock
    assert calibrated.yaw_efficiency == 1.0 and calibrated.lateral_slip == 0.1
    assert dataclasses.replace(calibrated, wheel_separation=skid.wheel_separation,
                               yaw_efficiency=skid.yaw_efficiency) == skid
    # A driver that converts with the effective track b / eta: the skid base (with eta
    # exactly b / b_eff) told omega b_eff / b moves exactly as the calibrated one told omega,
    # sub-step for sub-step, while the angular limits (on the command) do not bind.
    ratio = calibrated.wheel_separation / skid.wheel_separation
    assert ratio == pytest.approx(1.0 / skid.yaw_efficiency, rel=1e-4)
    free = {'angular_speed_max': float('inf'), 'angular_accel_max': float('inf')}
    a = DiffDriveModel(dataclasses.replace(skid, yaw_efficiency=1.0 / ratio, **free))
    b = DiffDriveModel(dataclasses.replace(calibrated, **free))
    rng = random.Random(1)
    for _ in range(400):
        v, omega = rng.uniform(-0.5, 1.0), rng.uniform(-1.0, 1.0)
        a.advance(v, omega * ratio, 0.02, 0.005)
        b.advance(v, omega, 0.02, 0.005)
    assert a.true_pose == pytest.approx(b.true_pose, abs=1e-9)
    assert a.true_pose != pytest.approx((0.0, 0.0, 0.0), abs=0.1)
