"""BoundMonitor with the Sec. 4.1 gains and envelope: levels, messages, first violations.

The bounds are recomputed here from the formulas of docs/control_law.md (s of (51), the fixed
point of (55) by a root finder, (54) at its delta) and the law outputs are built with
cascade_law at hand-picked errors whose D, N, ||e|| and mu are known in closed form.
"""

from __future__ import annotations

import math

import pytest
from scipy.optimize import brentq

from unicycle_tracking.core.controller.monitor import ERROR, OK, WARN, BoundMonitor
from unicycle_tracking.core.law.baselines import KanayamaGains
from unicycle_tracking.core.law.cascade import Gains, LawOutput, cascade_law
from unicycle_tracking.core.reference.envelope import Envelope

GAINS = Gains(0.5, 3.3)
ENVELOPE = Envelope(1.5, 1.7, 0.5)


def expected_bounds(k_e: float, k_mu: float, q1_factor: float = 1.0
                    ) -> tuple[float, float, float]:
    """Return (s, mu0_bound, e0_bound) straight from (51), (55) and (54)."""
    gain_norm = math.sqrt(k_e ** 2 + ENVELOPE.omega_r_max ** 2)
    s = ENVELOPE.v_r_min / gain_norm
    q1, q2 = q1_factor * ENVELOPE.v_r_max, 2.0 * gain_norm
    rho1 = rho2 = 1.0 / (2.0 * k_e)
    rho3, rho4 = 1.0, 1.0 / k_e
    beta = rho3 / (2.0 * rho2)

    def delta(mu0: float) -> float:
        return math.exp(rho4 * q2 * abs(mu0) / (2.0 * rho1 * k_mu))

    mu_bound = brentq(lambda m: m - 2.0 * rho1 * beta * s / (rho4 * q1 * delta(m)), 0.0, 10.0,
                      xtol=1e-15)
    return s, mu_bound, math.sqrt(rho1 / rho2) * s / delta(mu_bound)


S, MU0_BOUND, E0_BOUND = expected_bounds(0.5, 3.3)


def law(e_x: float, e_y: float, e_theta: float, v_r: float = 1.6, omega_r: float = 0.0
        ) -> LawOutput:
    return cascade_law(e_x, e_y, e_theta, v_r, omega_r, 0.0, 0.0, GAINS.k_e, GAINS.k_mu)


def start_41() -> LawOutput:
    # The 4.1 start: e(0) = (1.2, 1.2, 0.3), v_r(0) = 1.6, omega_r(0) = 0, v_r' = -0.1,
    # omega_r' = 0.125. D = 1.6 - 0.6 = 1.0, N = -0.6, alpha = atan2(-0.6, 1).
    return cascade_law(1.2, 1.2, 0.3, 1.6, 0.0, -0.1, 0.125, 0.5, 3.3)


def monitor(q1_factor: float = 1.0) -> BoundMonitor:
    return BoundMonitor(GAINS, ENVELOPE, q1_factor=q1_factor)


def started() -> BoundMonitor:
    m = monitor()
    m.update(0.0, start_41())
    return m


def test_levels_are_those_of_diagnostic_status() -> None:
    assert (OK, WARN, ERROR) == (0, 1, 2)


def test_bounds_match_the_formulas() -> None:
    b = monitor().bounds
    assert S == pytest.approx(1.5 / math.sqrt(0.5), rel=1e-15)  # 2.1213, as the paper prints
    assert b.s == pytest.approx(S, rel=1e-14)
    assert b.mu0_bound == pytest.approx(MU0_BOUND, rel=1e-12)
    assert b.e0_bound == pytest.approx(E0_BOUND, rel=1e-12)
    assert round(b.mu0_bound, 2) == 0.50  # the paper's printed 4.1 value (printed reading)


def test_no_sample_yet_is_ok_and_waiting() -> None:
    status = monitor().status()
    assert status.level == OK
    assert status.message == 'waiting for the first sample'
    assert status.values['samples'] == '0'


def test_the_41_start_is_inside_the_region_and_ok() -> None:
    out = start_41()
    assert (out.D, out.N) == pytest.approx((1.0, -0.6), abs=1e-15)
    m = started()
    st = m.start
    assert st is not None and st.ok
    assert st.e0_norm == pytest.approx(1.2 * math.sqrt(2.0), abs=1e-15)
    assert st.mu0 == pytest.approx((0.3 + math.atan2(0.6, 1.0)) / 2.0, abs=1e-15)  # 0.4202
    assert st.e0_norm < E0_BOUND and abs(st.mu0) < MU0_BOUND
    status = m.status()
    assert status.level == OK
    assert status.message == f'D > 0 and ||e|| < s = {S:.3f} hold'
    assert status.message == 'D > 0 and ||e|| < s = 2.121 hold'
    assert status.values['e0'] == '1.6971' and status.values['mu0'] == '0.4202'
    assert status.values['samples'] == '1' and status.values['q1_factor'] == '1'


def test_the_41_start_violates_55_as_the_proof_derives_it() -> None:
    # With q1 = 2 v_r_max (the proof), the mu bound is ~0.28 rad and mu0 = 0.420 violates it.
    _, mu_bound, e0_bound = expected_bounds(0.5, 3.3, q1_factor=2.0)
    assert 0.27 < mu_bound < 0.29
    m = monitor(q1_factor=2.0)
    m.update(0.0, start_41())
    status = m.status()
    assert status.level == WARN
    assert status.message.startswith('start outside the guaranteed region: ')
    assert f'|mu(t0)| = 0.420 >= {mu_bound:.3f} (55)' in status.message
    assert 1.2 * math.sqrt(2.0) < e0_bound  # (54) itself holds there
    assert '(54)' not in status.message


def test_an_empty_e_theta_condition_is_said_as_such_even_for_a_start_on_the_reference(
        ) -> None:
    # The proof's reading of 4.1: 2 mu-bound - alpha_max = 2 (0.277) - 0.726 < 0: no start
    # satisfies |e_theta(t0)| < it, not even e = 0, which (54) and (55) admit.
    m = monitor(q1_factor=2.0)
    bound = m.bounds.e_theta0_bound
    assert bound < 0.0
    m.update(0.0, law(0.0, 0.0, 0.0))
    status = m.status()
    assert status.level == WARN
    assert status.message == ('the bounds guarantee no start for these gains and this '
                              'envelope: the e_theta(t0) condition is empty (2 mu-bound - '
                              f'alpha_max = {bound:.3f})')
    assert m.start is not None and m.start.e0_ok and m.start.mu0_ok


def test_start_outside_54_names_54() -> None:
    # e = (1.8, 0), omega_r = 0: N = 0, alpha = 0, mu = e_theta / 2 = 0; only (54) fails.
    m = monitor()
    m.update(0.0, law(1.8, 0.0, 0.0))
    status = m.status()
    assert status.level == WARN
    assert status.message == ('start outside the guaranteed region: '
                              f'||e(t0)|| = 1.800 >= {E0_BOUND:.3f} (54)')
    assert status.message.endswith('1.800 >= 1.710 (54)')
    assert m.start is not None and not m.start.e0_ok and m.start.mu0_ok


def test_start_outside_55_names_55() -> None:
    # e = (0.1, 0), omega_r = 0: alpha = 0, mu = e_theta / 2 = 0.6 > 0.503.
    m = monitor()
    m.update(0.0, law(0.1, 0.0, 1.2))
    status = m.status()
    assert status.level == WARN
    assert f'|mu(t0)| = 0.600 >= {MU0_BOUND:.3f} (55)' in status.message
    assert '(54)' not in status.message
    assert '|e_theta(t0)| = 1.200 >= ' in status.message  # 1.2 > 2 mu_bound - alpha_max too


def test_the_start_is_checked_once_at_the_first_sample() -> None:
    m = started()
    m.update(0.01, law(1.8, 0.0, 0.0))  # would fail (54) as a start, but is not the start
    assert m.start is not None and m.start.ok
    assert m.status().level == OK


def test_d_not_positive_is_an_error_with_its_time_and_value() -> None:
    # omega_r = 0, e_y = 0: D = v_r - k_e e_x = 1.6 - 0.5 * 3.262 = -0.031.
    m = started()
    out = law(3.262, 0.0, 0.0)
    assert out.D == pytest.approx(-0.031, abs=1e-12)
    m.update(3.2, out)
    status = m.status()
    assert status.level == ERROR
    assert status.message == 'D = -0.031 <= 0 at t = 3.20 s'
    # ||e|| = 3.262 >= s as well: a WARN, reported under 'also'.
    assert status.values['also'] == '||e|| = 3.262 >= s = 2.121 at t = 3.20 s'


def test_d_exactly_zero_is_an_error() -> None:
    m = started()
    out = law(3.2, 0.0, 0.0)  # 1.6 - 0.5 * 3.2 = 0 exactly
    assert out.D == 0.0
    m.update(1.0, out)
    assert m.status().level == ERROR
    assert m.status().message == 'D = 0.000 <= 0 at t = 1.00 s'


def test_error_norm_at_or_beyond_s_warns() -> None:
    m = started()
    m.update(1.5, law(0.0, 2.2, 0.0))  # D = 1.6 > 0, ||e|| = 2.2 > s = 2.1213
    status = m.status()
    assert status.level == WARN
    assert status.message == '||e|| = 2.200 >= s = 2.121 at t = 1.50 s'
    m.update(1.51, law(S, 0.0, 0.0))  # exactly s: the bound is strict
    assert m.status().level == WARN and not m.s_ok
    m.update(1.52, law(S * (1.0 - 1e-12), 0.0, 0.0))
    assert m.status().level == OK and m.s_ok


def test_first_violations_are_kept_with_time_and_value() -> None:
    m = started()
    first = law(3.262, 0.0, 0.0)
    m.update(3.2, first)
    m.update(3.3, law(4.2, 0.0, 0.0))  # D = -0.5, ||e|| = 4.2: worse, but not the first
    m.update(3.4, law(0.2, 0.0, 0.0))  # back inside
    assert m.first_d_violation == (3.2, first.D)
    assert m.first_s_violation == (3.2, 3.262)
    status = m.status()
    assert status.level == OK  # the conditions hold again now
    assert status.values['first_D_violation'] == 'D = -0.0310 at t = 3.20 s'
    assert status.values['first_s_violation'] == '||e|| = 3.2620 at t = 3.20 s'
    assert status.values['samples'] == '4'


def test_set_gains_recomputes_s_and_keeps_the_start() -> None:
    m = started()
    start = m.start
    m.set_gains(Gains(0.2, 0.7))
    s, mu_bound, e0_bound = expected_bounds(0.2, 0.7)
    assert s == pytest.approx(1.5 / math.sqrt(0.2 ** 2 + 0.5 ** 2), rel=1e-15)
    assert m.bounds.s == pytest.approx(s, rel=1e-14)
    assert m.bounds.mu0_bound == pytest.approx(mu_bound, rel=1e-12)
    assert m.bounds.e0_bound == pytest.approx(e0_bound, rel=1e-12)
    assert m.start is start
    m.update(0.5, law(0.0, 2.5, 0.0))  # 2.5 >= 2.121 but < 2.785: inside the new s
    status = m.status()
    assert status.level == OK
    assert status.values['s'] == f'{s:.4f}' == '2.7854'


def test_start_message_after_set_gains_states_the_bound_it_was_checked_against() -> None:
    # A start that failed (54) keeps failing after a gain change, and the message must not
    # claim ||e(t0)|| >= a bound that it is in fact below.
    m = monitor()
    m.update(0.0, law(1.8, 0.0, 0.0))
    _, _, new_e0_bound = expected_bounds(0.2, 0.7)
    assert new_e0_bound > 1.8  # the new gains would have admitted this start
    m.set_gains(Gains(0.2, 0.7))
    status = m.status()
    assert status.level == WARN
    assert f'||e(t0)|| = 1.800 >= {E0_BOUND:.3f} (54)' in status.message


def test_stale_inputs_are_an_error() -> None:
    m = started()
    status = m.status(stale='no odometry for 0.60 s')
    assert status.level == ERROR
    assert status.message == 'no odometry for 0.60 s'
    assert monitor().status(stale='no reference').level == ERROR  # even before any sample


def test_dropped_messages_warn() -> None:
    m = started()
    status = m.status(dropped=3)
    assert status.level == WARN
    assert status.message == '3 input message(s) dropped'
    assert status.values['dropped'] == '3'
    assert m.status(dropped=0).level == OK


def test_saturation_warns() -> None:
    status = started().status(saturated='v_max,accel')
    assert status.level == WARN
    assert status.message == 'command limited (v_max,accel): no exponential guarantee'


def test_the_worst_level_names_the_message_and_the_rest_go_to_also() -> None:
    m = started()
    status = m.status(stale='odometry stale', dropped=2, saturated='omega_max')
    assert status.level == ERROR
    assert status.message == 'odometry stale'
    assert status.values['also'] == ('command limited (omega_max): no exponential guarantee; '
                                     '2 input message(s) dropped')
    warn = m.status(dropped=2, saturated='omega_max')
    assert warn.level == WARN
    assert warn.message == ('command limited (omega_max): no exponential guarantee; '
                            '2 input message(s) dropped')
    assert 'also' not in warn.values


def test_the_level_key_decides_the_level() -> None:
    # Along a run of starts, violations, slow stretches and a gain change: wherever the key
    # (and the arguments) are the same, so is the level.
    baseline = BoundMonitor(KanayamaGains(0.5, 0.25, 1.0), ENVELOPE)
    levels: dict[tuple[object, ...], int] = {}
    for m in (monitor(), baseline):
        for t, out, v_r in ((0.0, start_41(), 1.6), (0.1, law(0.0, 0.0, 0.0), 1.6),
                            (0.2, law(4.0, 0.0, 0.0), 1.6), (0.3, law(4.0, 0.0, 0.0), 1.0),
                            (0.4, law(0.1, 0.0, 0.0), 1.6), (0.5, law(1.2, 0.0, 0.0), 1.6)):
            for args in ({}, {'stale': 'stale'}, {'dropped': 2}, {'saturated': 'v_max'}):
                key = (m.bounds is None, m.level_key, *(bool(v) for v in args.values()),
                       tuple(args))
                level = m.status(**args).level  # type: ignore[arg-type]
                assert levels.setdefault(key, level) == level, (t, args)
            m.update(t, out, v_r)
            if t == 0.3 and m.bounds is not None:
                m.set_gains(Gains(0.2, 0.7))  # new bounds; the start check stays
    assert monitor().level_key == (False, True, True, True)
    m = started()
    assert m.level_key == (True, True, True, False)
    m.update(1.0, law(4.0, 0.0, 0.0))  # D = 1.6 - 0.5 * 4 < 0, ||e|| >= s
    assert m.level_key == (True, False, False, False)


def test_margins_are_to_s_and_the_mu_bound_and_nan_without_bounds() -> None:
    m = monitor()
    assert m.margins(0.5, -0.1) == pytest.approx((S - 0.5, MU0_BOUND - 0.1), rel=1e-9)
    baseline = BoundMonitor(KanayamaGains(0.5, 0.25, 1.0), ENVELOPE)
    assert all(math.isnan(v) for v in baseline.margins(0.5, 0.1))
