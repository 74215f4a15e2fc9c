"""Names of a robot's stack in a namespace: resolution and status names, both ways."""

from __future__ import annotations

import pytest

from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.naming import (
    check_namespace, qualified_name, resolve_name, status_name, status_owner, strip_namespace)


@pytest.mark.parametrize(('given', 'expected'), [
    ('', '/'), ('/', '/'), ('r1', '/r1'), ('/r1', '/r1'), ('/fleet/r_2', '/fleet/r_2')])
def test_namespaces_are_made_absolute(given: str, expected: str) -> None:
    assert check_namespace(given) == expected


@pytest.mark.parametrize('bad', ['/r1/', '//r1', '/1r', '/r-1', '/r 1', '/r1/../r2'])
def test_invalid_namespaces_are_refused(bad: str) -> None:
    with pytest.raises(ConfigError, match='is not a ROS namespace'):
        check_namespace(bad)


def test_relative_names_resolve_in_the_namespace_and_absolute_ones_stay() -> None:
    assert resolve_name('/', 'odom') == '/odom'
    assert resolve_name('/r1', 'odom') == '/r1/odom'
    assert resolve_name('/r1', 'tracking/state') == '/r1/tracking/state'
    assert resolve_name('/r1', '/clock') == '/clock'
    assert qualified_name('/r1', 'tracking_controller') == '/r1/tracking_controller'


@pytest.mark.parametrize('namespace', ['/', '/r1', '/fleet/r2'])
def test_status_names_read_back(namespace: str) -> None:
    name = status_name(namespace, 'tracking_controller', 'bound monitor')
    assert status_owner(name) == (namespace, 'tracking_controller', 'bound monitor')
    assert strip_namespace(name, namespace) == 'tracking_controller: bound monitor'
    other = '/elsewhere' if namespace != '/elsewhere' else '/'
    assert strip_namespace(name, other) is None


def test_root_status_names_are_diagnostic_updaters() -> None:
    assert status_name('/', 'kinematic_plant', 'cmd_vel') == 'kinematic_plant: cmd_vel'
    assert status_name('/r1', 'kinematic_plant', 'cmd_vel') == '/r1/kinematic_plant: cmd_vel'


def test_foreign_statuses_belong_to_the_root() -> None:
    assert status_owner('battery') == ('/', '', 'battery')
    assert strip_namespace('battery', '/') == 'battery'
    assert strip_namespace('battery', '/r1') is None
