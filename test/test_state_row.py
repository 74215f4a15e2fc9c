"""The tracking/state row (core.controller.state_row): its values by the names of STATE_FIELDS."""

from __future__ import annotations

import math

import pytest

from unicycle_tracking.core.controller.monitor import BoundMonitor
from unicycle_tracking.core.controller.state_layout import STATE_FIELDS
from unicycle_tracking.core.controller.state_row import state_row
from unicycle_tracking.core.controller.tracking import ControlStep
from unicycle_tracking.core.law.baselines import KanayamaGains
from unicycle_tracking.core.law.cascade import Gains, cascade_law
from unicycle_tracking.core.reference.envelope import Envelope

ENVELOPE = Envelope(1.5, 1.7, 0.5)


def test_the_row_lists_every_field_in_order() -> None:
    monitor = BoundMonitor(Gains(0.5, 3.3), ENVELOPE)
    law = cascade_law(0.3, 0.4, 0.1, 1.6, 0.0, 0.0, 0.0, 0.5, 3.3)
    step = ControlStep(2_000_000_000, law.v, law.omega, law, 'v_max')
    row = dict(zip(STATE_FIELDS, state_row(1_990_000_000, step, monitor, -1, 3), strict=True))
    assert row['t'] == pytest.approx(1.99)
    assert (row['e_x'], row['e_y'], row['e_theta']) == (0.3, 0.4, 0.1)
    assert (row['mu'], row['alpha'], row['D'], row['N'], row['alpha_dot']) == \
        (law.mu, law.alpha, law.D, law.N, law.alpha_dot)
    assert (row['v'], row['omega']) == (law.v, law.omega)
    assert row['e_norm'] == pytest.approx(0.5)
    assert monitor.bounds is not None
    assert row['s_margin'] == pytest.approx(monitor.bounds.s - 0.5)
    assert row['mu_margin'] == pytest.approx(monitor.bounds.mu0_bound - abs(law.mu))
    assert (row['level'], row['saturated'], row['dropped']) == (0.0, 1.0, 3.0)
    row = dict(zip(STATE_FIELDS, state_row(0, step._replace(saturated=''), monitor, 1, 0)))
    assert (row['level'], row['saturated']) == (1.0, 0.0)


def test_a_law_without_bounds_has_nan_margins() -> None:
    monitor = BoundMonitor(KanayamaGains(0.5, 0.25, 1.0), ENVELOPE)
    law = cascade_law(0.3, 0.4, 0.1, 1.6, 0.0, 0.0, 0.0, 0.5, 3.3)
    row = dict(zip(STATE_FIELDS, state_row(0, ControlStep(0, 0.0, 0.0, law, ''), monitor, 0, 0)))
    assert math.isnan(row['s_margin']) and math.isnan(row['mu_margin'])
