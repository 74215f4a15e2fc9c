"""Tests of the node configurations: built from the schema, defaults in one place, checked."""

from __future__ import annotations

from dataclasses import fields
import math
from pathlib import Path
import re

import pytest

from unicycle_tracking.core.errors import ConfigError, ScenarioError
from unicycle_tracking.core.limits import CommandLimits
from unicycle_tracking.core.params.config import (
    RECORDER_TOPICS, BaseConfig, ControllerConfig, NodeConfig, PlantConfig, RecorderConfig,
    ReferenceConfig)
from unicycle_tracking.core.params.schema import PARAMETERS
from unicycle_tracking.core.sim.diffdrive import DiffDriveConfig

NODES = Path(__file__).resolve().parents[1] / 'unicycle_tracking' / 'nodes'
CONFIGS: list[type[NodeConfig]] = [PlantConfig, ReferenceConfig, ControllerConfig, BaseConfig]


@pytest.mark.parametrize('config', CONFIGS, ids=lambda c: c.__name__)
def test_defaults_are_the_schema_defaults(config: type[NodeConfig]) -> None:
    built = config()
    names = config.parameter_names()
    assert len(names) == len(fields(config)) and len(set(names)) == len(names)
    for item in fields(config):
        spec = PARAMETERS[item.metadata['param']]
        value = getattr(built, item.name)
        if spec.type.endswith('_array'):
            assert value == tuple(spec.default or ()), item.name
        else:
            assert value == spec.default and type(value) is type(spec.default), item.name


@pytest.mark.parametrize('config', CONFIGS, ids=lambda c: c.__name__)
def test_from_params_takes_given_values_and_defaults_the_rest(config: type[NodeConfig]) -> None:
    assert config.from_params({}) == config()
    given = {'mode': 'realtime'} if 'mode' in config.parameter_names() else {}
    built = config.from_params({**given, 'no.such.key': 1, 'gains.k_e': 0.7})
    assert getattr(built, 'mode', 'realtime') == 'realtime'


def test_plant_config_values_and_errors() -> None:
    config = PlantConfig.from_params({'dt': 0.02, 'lockstep_retry': 0.3, 'start.y': -1.5,
                                      'wait_for_nodes': ['recorder']})
    assert (config.dt, config.lockstep_retry, config.start.y) == (0.02, 0.3, -1.5)
    assert config.wait_for_nodes == ('recorder',) and config.stamped
    assert PlantConfig.from_params({'cmd_vel_type': 'twist'}).stamped is False
    with pytest.raises(ScenarioError, match=r'^node x: lockstep_retry: 0.0 is outside'):
        PlantConfig.from_params({'lockstep_retry': 0.0}, where='node x')
    with pytest.raises(ScenarioError, match=r'^node x: start.x: must be finite, got inf'):
        PlantConfig.from_params({'start.x': math.inf}, where='node x')
    with pytest.raises(ScenarioError, match=r'^PlantConfig: mode: .*not one of'):
        PlantConfig(mode='fast')
    with pytest.raises(ScenarioError, match=r'^PlantConfig: dt: expected a float, got int'):
        PlantConfig(dt=1)


def test_controller_config_limits() -> None:
    config = ControllerConfig.from_params({'limits.v_max': 0.8, 'limits.alpha_max': 2.0})
    assert config.limits == CommandLimits(v_max=0.8, alpha_max=2.0)
    assert ControllerConfig().limits == CommandLimits()  # inf everywhere: none


def test_base_config_matches_the_core_physics_defaults() -> None:
    # core.sim.diffdrive keeps defaults of its own for library use: they must be the schema's
    assert BaseConfig().model() == DiffDriveConfig()
    with pytest.raises(ConfigError, match='pose_covariance_diagonal needs 6 values'):
        BaseConfig(pose_covariance_diagonal=(1.0, 2.0)).model()


def test_recorder_config() -> None:
    from unicycle_tracking.bag import DEFAULT_FLUSH_INTERVAL

    config = RecorderConfig(bag_path='bags/x')
    assert config.flush_interval == DEFAULT_FLUSH_INTERVAL  # the writer's own default
    assert config.topics == RECORDER_TOPICS and not config.record_all
    assert RecorderConfig(bag_path='b', topics=['all']).record_all
    assert RecorderConfig(bag_path='b', flush_interval=2).flush_interval == 2.0
    for kwargs, phrase in (({'bag_path': ' '}, 'bag_path is required'),
                           ({'topics': []}, 'non-empty list'),
                           ({'topics': ['all', 'odom']}, "use ['all'] alone"),
                           ({'flush_interval': 61.0}, 'flush_interval must be in [0, 60] s'),
                           ({'flush_interval': math.nan}, 'flush_interval must be in')):
        with pytest.raises(ConfigError, match=re.escape(phrase)):
            RecorderConfig(**{'bag_path': 'b', **kwargs})


def test_nodes_repeat_no_default_literals() -> None:
    # The nodes read self.config.<field>; a `params.get(name, default)` would be a second
    # copy of a schema default that silently outlives a change of the schema.
    for path in sorted(NODES.glob('*.py')):
        text = path.read_text(encoding='utf-8')
        found = re.findall(r'\b(?:p|params|given)\.get\(', text)
        assert not found, f'{path.name} reads parameters with .get(): {found}'


def test_one_q1_default_everywhere() -> None:
    from unicycle_tracking.analysis.inspection import DEFAULT_Q1_FACTOR as INSPECT_DEFAULT
    from unicycle_tracking.core.controller.monitor import BoundMonitor
    from unicycle_tracking.core.controller.tracking import TrackingCore
    from unicycle_tracking.core.law.bounds import (
        DEFAULT_Q1_FACTOR, Q1_PRINTED, Q1_PROOF, READINGS, compute_bounds)
    from unicycle_tracking.core.params.scenario import load_scenario

    assert READINGS == {'printed': 1.0, 'proof': 2.0} and DEFAULT_Q1_FACTOR == Q1_PRINTED
    sc = load_scenario('curvilinear')
    assert PARAMETERS['monitor.q1_factor'].default == INSPECT_DEFAULT == DEFAULT_Q1_FACTOR
    assert sc.bounds() == compute_bounds(sc.gains, sc.envelope) == compute_bounds(
        sc.gains, sc.envelope, q1_factor=Q1_PRINTED)
    assert BoundMonitor(sc.gains, sc.envelope).bounds == sc.bounds()
    assert TrackingCore(sc.gains, sc.envelope).monitor.bounds == sc.bounds()
    assert ControllerConfig().q1_factor == DEFAULT_Q1_FACTOR
    # a scenario that sets monitor.q1_factor gets that reading from Scenario.bounds()
    proof = load_scenario('curvilinear', **{'monitor.q1_factor': Q1_PROOF})
    assert proof.bounds().q1_factor == Q1_PROOF
    assert proof.bounds().mu0_bound < sc.bounds().mu0_bound


def test_one_extrapolation_default() -> None:
    from unicycle_tracking.core.controller.tracking import TrackingCore
    from unicycle_tracking.core.law.cascade import Gains
    from unicycle_tracking.core.reference.alignment import MAX_EXTRAPOLATION, ReferenceBuffer
    from unicycle_tracking.core.reference.envelope import Envelope

    assert MAX_EXTRAPOLATION == 0.1  # the README's figure
    core = TrackingCore(Gains(0.5, 3.3), Envelope(1.0, 2.0, 0.5))
    assert core.references._max_extrapolation_ns == ReferenceBuffer()._max_extrapolation_ns \
        == round(MAX_EXTRAPOLATION * 1e9)
    # nobody passes a number of their own (the analysis used 0.05 s)
    package = NODES.parent
    for path in sorted(package.rglob('*.py')):
        assert not re.search(r'max_extrapolation=[0-9]', path.read_text(encoding='utf-8')), path


def test_every_shipped_scenario_is_a_scenario() -> None:
    from unicycle_tracking.core.params.scenario import SHIPPED_SCENARIOS, load_scenario

    config = NODES.parents[1] / 'config'
    assert set(SHIPPED_SCENARIOS) == {p.stem for p in config.glob('*.yaml')}
    for name in SHIPPED_SCENARIOS:
        scenario = load_scenario(name)
        assert scenario.name == name and scenario.envelope.v_r_min > 0.0
        assert scenario.bounds().s > 0.0
