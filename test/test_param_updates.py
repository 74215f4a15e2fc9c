"""Run-time parameter updates (core.params.updates): the refusals and what an update changes."""

from __future__ import annotations

from unicycle_tracking.core.law.baselines import KanayamaGains
from unicycle_tracking.core.law.cascade import Gains
from unicycle_tracking.core.law.registry import LawGains
from unicycle_tracking.core.params.updates import (
    GAIN_PARAMETERS, ControllerUpdate, Setting, base_switches, base_update_refusal,
    controller_update, controller_update_refusal)

CASCADE = Gains(0.5, 3.3)
KANAYAMA = KanayamaGains(0.5, 0.25, 1.0)


def settings(pairs: list[tuple[str, object]]) -> list[Setting]:
    return [Setting(name, value) for name, value in pairs]


def refusal(update: list[tuple[str, object]], law: str = 'cascade', current: LawGains = CASCADE,
            period: float = 0.01) -> str | None:
    return controller_update_refusal(law, current, settings(update), period=period)


def changes(update: list[tuple[str, object]], law: str = 'cascade',
            current: LawGains = CASCADE) -> ControllerUpdate:
    return controller_update(law, current, settings(update))


def test_every_law_s_gains_are_parameters() -> None:
    assert {'gains.k_e', 'gains.k_mu', 'gains.k_x', 'gains.k_y', 'gains.k_theta', 'gains.c1',
            'gains.c2', 'gains.c3'} == set(GAIN_PARAMETERS)


def test_valid_gains_change_the_running_ones() -> None:
    update = [('gains.k_e', 1.0)]
    assert refusal(update) is None
    assert changes(update) == ControllerUpdate(Gains(1.0, 3.3))
    # The same gains again change nothing; other parameters are not the controller's to judge.
    assert changes([('gains.k_mu', 3.3)]).gains is None
    assert refusal([('publish_state', True)]) is None
    assert changes([('publish_state', True)]) == \
        ControllerUpdate()


def test_a_gain_must_be_a_valid_double_of_the_running_law() -> None:
    assert refusal([('gains.k_e', 1)]) == 'gains.k_e must be a double'
    assert refusal([('gains.k_e', 0.0)]) == 'k_e must be finite and > 0, got 0.0'
    assert refusal([('gains.k_x', 1.0)]) == 'gains.k_x is not a gain of the running law cascade'
    assert refusal([('gains.k_e', 1.0)], 'kanayama', KANAYAMA) == \
        'gains.k_e is not a gain of the running law kanayama'
    assert refusal([('gains.k_theta', 0.0)], 'kanayama', KANAYAMA) == \
        'kanayama: gain k_theta must be > 0, got 0.0'
    assert refusal([('gains.k_theta', 2.5)], 'kanayama', KANAYAMA) is None
    assert changes([('gains.k_theta', 2.5)], 'kanayama', KANAYAMA).gains == \
        KanayamaGains(0.5, 0.25, 2.5)


def test_the_first_refusal_in_the_update_s_order_is_the_reason() -> None:
    assert refusal([('gains.k_e', 1), ('gains.k_x', 1.0)]) == 'gains.k_e must be a double'
    assert refusal([('gains.k_x', 1.0), ('gains.k_e', 1)]) == \
        'gains.k_x is not a gain of the running law cascade'


def test_cascade_gains_whose_sampled_loop_is_unstable_are_refused() -> None:
    # k_mu dt = 250 * 0.01 = 2.5 >= 2 at the control period.
    reason = refusal([('gains.k_mu', 250.0)])
    assert reason is not None and reason.startswith(
        'the sampled loop is unstable with these gains at dt = 0.01 s')
    assert refusal([('gains.k_mu', 250.0)], period=0.001) is None
    # The running gains are not judged again: an update that leaves them is accepted.
    assert refusal([('odom_timeout', 0.5)], current=Gains(0.5, 250.0)) is None


def test_odom_timeout_must_be_a_double_above_zero() -> None:
    for bad in (0.0, -1.0, 1, 'x'):
        assert refusal([('odom_timeout', bad)]) == 'odom_timeout must be a double > 0'
    assert refusal([('odom_timeout', 0.25)]) is None
    assert changes([('odom_timeout', 0.25), ('gains.k_e', 0.5), ('odom_timeout', 0.5)]) == \
        ControllerUpdate(None, 0.5)


def test_the_base_s_switches_are_bools() -> None:
    assert base_update_refusal(settings([('base.publish_odom', 1)])) == \
        'base.publish_odom must be a bool'
    assert base_update_refusal(settings([('base.publish_ground_truth', 'no')])) == \
        'base.publish_ground_truth must be a bool'
    update = [('base.publish_odom', False), ('base.wheel_radius', 0.1),
              ('base.publish_ground_truth', True)]
    assert base_update_refusal(settings(update)) is None
    assert base_switches(settings(update)) == [
        ('base.publish_odom', 'publish_odom', False),
        ('base.publish_ground_truth', 'publish_ground_truth', True)]
