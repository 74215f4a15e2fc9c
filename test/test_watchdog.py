"""The controller's odometry watchdog (core.controller.watchdog), without ROS."""

from __future__ import annotations

from unicycle_tracking.core.controller.watchdog import OdometryWatchdog


def test_fresh_odometry_passes_and_the_timeout_is_inclusive() -> None:
    dog = OdometryWatchdog(0.5)
    dog.feed(10.0)
    assert dog.check(10.3, have_odometry=True) is None
    assert dog.check(10.5, have_odometry=True) is None  # exactly the timeout: still fresh
    assert dog.stale == ''


def test_the_first_expiry_is_announced_as_a_failure_then_only_reported() -> None:
    dog = OdometryWatchdog(0.5)
    dog.feed(10.0)
    first = dog.check(10.75, have_odometry=True)
    assert first is not None and first.failure
    assert first.announcement == 'no fresh odometry for 0.5 s: stopping the robot'
    assert first.stale == dog.stale == ('odometry stale: none fresh for 0.75 s > '
                                        'odom_timeout = 0.5 s; commanding zero')
    again = dog.check(11.0, have_odometry=True)
    assert again is not None and again.announcement == '' and not again.failure
    assert again.stale.startswith('odometry stale: none fresh for 1.00 s')
    assert dog.feed(11.1)  # back: ends the stale spell
    assert dog.stale == '' and not dog.feed(11.2)


def test_no_odometry_after_activation_is_a_wait_not_a_failure() -> None:
    dog = OdometryWatchdog(0.3)
    assert dog.check(5.0, have_odometry=False) is not None  # never armed: stale at once
    dog = OdometryWatchdog(0.3)
    dog.arm(5.0)  # activation: odometry has the timeout from now
    assert dog.check(5.2, have_odometry=False) is None
    expiry = dog.check(5.4, have_odometry=False)
    assert expiry is not None and not expiry.failure
    assert expiry.announcement == ('no odometry yet 0.3 s after activation: commanding zero '
                                   'until it comes')


def test_arming_never_moves_the_last_odometry_back_and_the_age_is_capped() -> None:
    dog = OdometryWatchdog(1.0)
    dog.feed(20.0)
    dog.arm(19.0)
    assert dog.received == 20.0
    expiry = OdometryWatchdog(1.0).check(1.0, have_odometry=False)
    assert expiry is not None and 'none fresh for 1000000000.00 s' in expiry.stale
