"""Every law through the three nodes in lockstep equals the pure simulator (launch-free)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers.ros import collect, scenario_args

import rclpy  # noqa: E402

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from unicycle_tracking.core.errors import ScenarioError  # noqa: E402
from unicycle_tracking.core.law.baselines import KanayamaGains  # noqa: E402
from unicycle_tracking.core.params.scenario import load_scenario  # noqa: E402
from unicycle_tracking.core.sim.pure import simulate_sampled  # noqa: E402
from unicycle_tracking.nodes.kinematic_plant import KinematicPlant  # noqa: E402
from unicycle_tracking.nodes.reference_generator import ReferenceGenerator  # noqa: E402
from unicycle_tracking.nodes.tracking_controller import TrackingController  # noqa: E402
from unicycle_tracking.ros.conversions import STATE_FIELDS, time_to_ns  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402

pytestmark = pytest.mark.ros


def lockstep_poses(name: str, duration: float, *overrides: str
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[DiagnosticArray],
                              list[Float64MultiArray], str]:
    """Run the stack in lockstep; return odometry stamps, x, y, diagnostics, states."""
    args = scenario_args(name, f'duration:={duration}', *overrides)
    with private_context() as ctx:
        plant = KinematicPlant(context=ctx, cli_args=args)
        controller = TrackingController(context=ctx, cli_args=args + ['-p', 'autostart:=true'])
        stack = NodeStack(ctx, [ReferenceGenerator(context=ctx, cli_args=args), controller, plant])
        spy = stack.add(rclpy.create_node('spy', context=ctx))
        odom: list[Odometry] = []
        diags: list[DiagnosticArray] = []
        states: list[Float64MultiArray] = []
        collect(spy, Odometry, 'odom', odom)
        collect(spy, DiagnosticArray, '/diagnostics', diags)
        collect(spy, Float64MultiArray, 'tracking/state', states)
        try:
            assert stack.spin_until(lambda: plant.lockstep.finished, timeout=60.0), \
                'lockstep stalled'
            stack.spin_until(lambda: len(odom) >= plant.lockstep.steps + 1, timeout=5.0)
            message = controller.status().message
        finally:
            stack.close()
    odom.sort(key=lambda m: time_to_ns(m.header.stamp))
    t = np.array([time_to_ns(m.header.stamp) * 1e-9 for m in odom])
    x = np.array([m.pose.pose.position.x for m in odom])
    y = np.array([m.pose.pose.position.y for m in odom])
    return t, x, y, diags, states, message


@pytest.mark.parametrize('law', ['kanayama', 'linear_cascade'])
@pytest.mark.parametrize('name', ['curvilinear', 'spiral_comparative'])
def test_every_law_in_lockstep_equals_the_pure_simulator(name: str, law: str) -> None:
    duration = 3.0
    t, x, y, diags, states, message = lockstep_poses(name, duration, f'law:={law}')
    sc = load_scenario(name, duration=duration, law=law)
    assert sc.law_gains.law == law
    pure = simulate_sampled(sc.profile, sc.law_gains, sc.start, dt=sc.dt, duration=duration)
    assert len(t) == len(pure.t) == 301
    np.testing.assert_array_equal(t, pure.t)
    assert np.max(np.hypot(x - pure.x, y - pure.y)) < 1e-9
    # The monitor says the paper's bounds do not apply, and reports OK otherwise.
    assert "the paper's bounds (51), (54), (55) do not apply" in message
    assert diags and all(d.status[0].level == b'\x00' for d in diags)
    # The controller's own status: the plant reports on /diagnostics too (its cmd_vel check),
    # and its last report may come after the controller's.
    monitor = [d.status[0] for d in diags if d.status[0].name.endswith(': bound monitor')]
    assert monitor
    values = {kv.key: kv.value for kv in monitor[-1].values}
    assert values['law'] == law and values['bounds'] == 'do not apply'
    # mu, D and the margins are the cascade law's: NaN in the state for a baseline.
    fields = {name: i for i, name in enumerate(STATE_FIELDS)}
    row = states[-1].data
    for field in ('mu', 'alpha', 'D', 's_margin', 'mu_margin'):
        assert math.isnan(row[fields[field]]), field
    assert row[fields['e_norm']] == pytest.approx(math.hypot(row[fields['e_x']],
                                                             row[fields['e_y']]))


def test_explicit_baseline_gains_reach_the_law() -> None:
    # Gains given as parameters replace the matched ones, in the node and the simulator alike.
    overrides = ('law:=kanayama', 'gains.k_x:=1.2', 'gains.k_y:=0.7', 'gains.k_theta:=1.9')
    t, x, y, _, _, _ = lockstep_poses('straight_test1', 2.0, *overrides)
    sc = load_scenario('straight_test1', duration=2.0, law='kanayama', gains__k_x=1.2,
                       gains__k_y=0.7, gains__k_theta=1.9)
    assert sc.law_gains == KanayamaGains(1.2, 0.7, 1.9)
    pure = simulate_sampled(sc.profile, sc.law_gains, sc.start, dt=sc.dt, duration=2.0)
    assert np.max(np.hypot(x - pure.x, y - pure.y)) < 1e-9


def test_baseline_gains_are_validated_at_start_up_and_at_run_time() -> None:
    with private_context() as ctx:
        with pytest.raises(ScenarioError, match=r'gains.c3: -2.0 is outside \[-1, 1e\+06\]'):
            TrackingController(context=ctx, cli_args=scenario_args(
                'curvilinear', 'law:=linear_cascade', 'gains.c3:=-2.0'))
        with pytest.raises(ScenarioError, match='gains.k_y: must be finite, got inf'):
            TrackingController(context=ctx, cli_args=scenario_args(
                'curvilinear', 'law:=kanayama', 'gains.k_y:=.inf'))
        with pytest.raises(ScenarioError, match="law: 'pid' is not one of"):
            TrackingController(context=ctx, cli_args=scenario_args('curvilinear', 'law:=pid'))
        node = TrackingController(context=ctx, cli_args=scenario_args(
            'curvilinear', 'law:=kanayama'))
        try:
            matched = node.core.gains
            assert isinstance(matched, KanayamaGains) and matched.k_x == 0.5
            result = node.set_parameters([Parameter('gains.k_theta', value=0.0)])[0]
            assert not result.successful
            assert result.reason == 'kanayama: gain k_theta must be > 0, got 0.0'
            result = node.set_parameters([Parameter('gains.k_e', value=1.0)])[0]
            assert not result.successful and 'not a gain of the running law kanayama' in \
                result.reason
            assert node.set_parameters([Parameter('gains.k_theta', value=2.5)])[0].successful
            assert node.core.gains == KanayamaGains(matched.k_x, matched.k_y, 2.5)
            assert node.set_parameters([Parameter('law', value='cascade')])[0].successful \
                is False  # read-only
        finally:
            node.destroy_node()
