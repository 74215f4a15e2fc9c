"""The baseline laws, the law registry, gain validation and matched gains.

Every law is checked against an implementation written here from docs/laws.md /
docs/control_law.md alone: world-frame poses, the robot-frame errors from their definition, the
law's formula, and the unicycle arc in its textbook form (x += v/omega (sin(theta + omega dt)
- sin theta), ...). The continuous loop is checked against scipy on docs/laws.md's error
dynamics in the robot frame, which exercises the conversion of conventions on its own.
"""

from __future__ import annotations

import math

from hypothesis import given, strategies as st
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.law.baselines import (
    KanayamaGains, LinearCascadeGains, kanayama_law, linear_cascade_law, robot_frame_error)
from unicycle_tracking.core.law.cascade import Gains, tracking_error
from unicycle_tracking.core.law.registry import (
    LAW_NAMES, LAWS, evaluate_law, law_spec, make_gains, matched_gains, override_gains,
    parse_gain_overrides)
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.reference.envelope import Envelope
from unicycle_tracking.core.sim.pure import StartPose, simulate_continuous, simulate_sampled

angle = st.floats(-20.0, 20.0, allow_nan=False)
coord = st.floats(-50.0, 50.0, allow_nan=False)


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def robot_frame(x: float, y: float, th: float, xr: float, yr: float, thr: float
                ) -> tuple[float, float, float]:
    """docs/laws.md: the reference seen from the robot."""
    return (math.cos(th) * (xr - x) + math.sin(th) * (yr - y),
            -math.sin(th) * (xr - x) + math.cos(th) * (yr - y),
            wrap(thr - th))


def arc(x: float, y: float, th: float, v: float, w: float, dt: float
        ) -> tuple[float, float, float]:
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th
    return (x + v / w * (math.sin(th + w * dt) - math.sin(th)),
            y - v / w * (math.cos(th + w * dt) - math.cos(th)), th + w * dt)


def kanayama_by_hand(xe: float, ye: float, te: float, vr: float, wr: float,
                     g: KanayamaGains) -> tuple[float, float]:
    return (vr * math.cos(te) + g.k_x * xe,
            wr + vr * (g.k_y * ye + g.k_theta * math.sin(te)))


def linear_cascade_by_hand(xe: float, ye: float, te: float, vr: float, wr: float,
                           g: LinearCascadeGains) -> tuple[float, float]:
    return vr + g.c2 * xe - g.c3 * wr * ye, wr + g.c1 * te


def cascade_by_hand(x: float, y: float, th: float, ref: tuple[float, ...], g: Gains
                    ) -> tuple[float, float]:
    """docs/control_law.md (17)-(23), written out in real arithmetic."""
    xr, yr, thr, vr, wr, dvr, dwr = ref
    ex = math.cos(thr) * (x - xr) + math.sin(thr) * (y - yr)
    ey = -math.sin(thr) * (x - xr) + math.cos(thr) * (y - yr)
    eth = wrap(th - thr)
    d = vr - g.k_e * ex - wr * ey
    n = wr * ex - g.k_e * ey
    v = math.hypot(d, n)
    alpha = math.atan2(n, d)
    mu = wrap(eth - alpha) / 2
    exd = -vr + wr * ey + v * math.cos(eth)
    eyd = -wr * ex + v * math.sin(eth)
    nd = dwr * ex + wr * exd - g.k_e * eyd
    dd = dvr - g.k_e * exd - dwr * ey - wr * eyd
    return v, wr + (nd * d - n * dd) / (d * d + n * n) - 2 * g.k_mu * mu


@given(coord, coord, angle, coord, coord, angle)
def test_robot_frame_error_is_the_definition(x: float, y: float, th: float,
                                             xr: float, yr: float, thr: float) -> None:
    want = robot_frame(x, y, th, xr, yr, thr)
    got = robot_frame_error(*tracking_error(x, y, th, xr, yr, thr))
    assert got[0] == pytest.approx(want[0], abs=1e-9)
    assert got[1] == pytest.approx(want[1], abs=1e-9)
    assert math.cos(got[2] - want[2]) == pytest.approx(1.0, abs=1e-12)
    assert -math.pi < got[2] <= math.pi


def test_robot_frame_error_by_hand() -> None:
    # Reference at the origin heading +x, robot at (-1, 0) heading +90 deg: the reference is
    # 1 m ahead of the robot along world x, i.e. to the robot's right: (x_e, y_e) = (0, -1).
    xe, ye, te = robot_frame_error(*tracking_error(-1.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0))
    assert (xe, ye) == pytest.approx((0.0, -1.0), abs=1e-15)
    assert te == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize('law', ['kanayama', 'linear_cascade'])
def test_baseline_command_by_hand(law: str) -> None:
    # Robot-frame errors (0.5, -0.8, 0.6) at v_r = 1.2, omega_r = 0.3; the paper's errors
    # are e = -R(e_theta) (x_e, y_e) with e_theta = -0.6.
    e_paper = (-0.5 * math.cos(0.6) + 0.8 * math.sin(0.6),
               0.5 * math.sin(0.6) + 0.8 * math.cos(0.6), -0.6)
    assert robot_frame_error(*e_paper) == pytest.approx((0.5, -0.8, 0.6), abs=1e-15)
    if law == 'kanayama':
        out = kanayama_law(*e_paper, 1.2, 0.3, 0.0, 0.0, 2.0, 3.0, 4.0)
        want = (1.2 * math.cos(0.6) + 1.0, 0.3 + 1.2 * (-2.4 + 4.0 * math.sin(0.6)))
    else:
        out = linear_cascade_law(*e_paper, 1.2, 0.3, 0.0, 0.0, 2.0, 3.0, 4.0)
        want = (1.2 + 1.5 + 4.0 * 0.3 * 0.8, 0.3 + 1.2)
    assert (out.v, out.omega) == pytest.approx(want, abs=1e-14)
    assert out[2:5] == pytest.approx(e_paper)
    assert all(math.isnan(value) for value in (out.mu, out.alpha, out.alpha_dot, out.D, out.N))


GAINS = {
    'cascade': Gains(0.5, 3.3),
    'kanayama': KanayamaGains(0.7, 0.4, 1.3),
    'linear_cascade': LinearCascadeGains(2.0, 1.1, 0.5),
}


@pytest.mark.parametrize('law', LAW_NAMES)
@pytest.mark.parametrize('name', ['curvilinear', 'spiral_comparative'])
def test_sampled_loop_matches_a_hand_written_loop(law: str, name: str) -> None:
    sc = load_scenario(name)
    gains = GAINS[law]
    dt, steps = 0.05, 60
    start = StartPose(sc.start.x + 0.3, sc.start.y - 0.6, sc.start.theta + 1.0)
    sim = simulate_sampled(sc.profile, gains, start, dt=dt, duration=steps * dt)
    x, y, th = start.x, start.y, start.theta
    for k in range(steps + 1):
        assert (sim.x[k], sim.y[k]) == pytest.approx((x, y), abs=1e-9), k
        ref = sc.profile.sample(k * dt)
        if law == 'cascade':
            v, w = cascade_by_hand(x, y, th, tuple(ref)[1:], gains)  # type: ignore[arg-type]
        else:
            xe, ye, te = robot_frame(x, y, th, ref.x, ref.y, ref.theta)
            fn = kanayama_by_hand if law == 'kanayama' else linear_cascade_by_hand
            v, w = fn(xe, ye, te, ref.v, ref.omega, gains)  # type: ignore[operator]
        assert (sim.v[k], sim.omega[k]) == pytest.approx((v, w), abs=1e-9), k
        x, y, th = arc(x, y, th, v, w, dt)


@pytest.mark.parametrize('law', ['kanayama', 'linear_cascade'])
def test_continuous_loop_matches_the_robot_frame_error_dynamics(law: str) -> None:
    # On a circle (v_r = 1.2, omega_r = 0.4), integrate docs/laws.md's error dynamics
    # x_e' = omega y_e - v + v_r cos theta_e, y_e' = -omega x_e + v_r sin theta_e,
    # theta_e' = omega_r - omega with scipy, and compare with the pose-based simulator.
    vr, wr = 1.2, 0.4
    profile = ConstantTwist(vr, wr)
    gains = GAINS[law]
    start = StartPose(-0.4, 0.7, 0.9)
    fn = kanayama_by_hand if law == 'kanayama' else linear_cascade_by_hand

    def rhs(_: float, s: np.ndarray) -> list[float]:
        xe, ye, te = s
        v, w = fn(xe, ye, te, vr, wr, gains)  # type: ignore[operator]
        return [w * ye - v + vr * math.cos(te), -w * xe + vr * math.sin(te), wr - w]

    e0 = robot_frame(start.x, start.y, start.theta, 0.0, 0.0, 0.0)
    t_eval = np.linspace(0.0, 6.0, 61)
    ode = solve_ivp(rhs, (0.0, 6.0), e0, method='DOP853', t_eval=t_eval, rtol=1e-12,
                    atol=1e-12)
    sim = simulate_continuous(profile, gains, start, duration=6.0, sample_dt=0.1)
    for k in range(len(t_eval)):
        got = robot_frame_error(sim.e_x[k], sim.e_y[k], sim.e_theta[k])
        assert got[:2] == pytest.approx(tuple(ode.y[:2, k]), abs=1e-7), k
        assert math.cos(got[2] - ode.y[2, k]) == pytest.approx(1.0, abs=1e-12), k


def straight_line_start(xe: float, ye: float, te: float) -> StartPose:
    """Return the pose whose robot-frame error against the reference at the origin is given."""
    th = -te
    return StartPose(-(math.cos(th) * xe - math.sin(th) * ye),
                     -(math.sin(th) * xe + math.cos(th) * ye), th)


def test_linear_cascade_does_not_converge_on_a_straight_line() -> None:
    # docs/laws.md's check: v_r = 1, omega_r = 0, robot-frame start (0.5, -0.8, 0.6),
    # c = (1, 1, 0.5): after 40 s ||(x_e, y_e)|| is still 0.28 m; with omega_r = 0.3 it
    # converges. The cascade law converges from the same start on the same line.
    start = straight_line_start(0.5, -0.8, 0.6)
    assert robot_frame(start.x, start.y, start.theta, 0, 0, 0) == pytest.approx(
        (0.5, -0.8, 0.6))
    gains = LinearCascadeGains(1.0, 1.0, 0.5)
    line = simulate_sampled(ConstantTwist(1.0, 0.0), gains, start, dt=0.01, duration=40.0)
    e = line.e_norm
    assert 0.25 < e[-1] < 0.32
    # It has stopped moving: theta_e and x_e are gone, y_e is frozen (y_e' = v_r sin theta_e).
    xe, ye, te = robot_frame_error(line.e_x[-1], line.e_y[-1], line.e_theta[-1])
    assert abs(xe) < 1e-6 and abs(te) < 1e-6 and abs(ye) == pytest.approx(e[-1])
    assert e[2000] - e[-1] < 1e-6
    # The limit, from scipy on the error dynamics (an independent implementation): the
    # continuous loop reaches it to 1e-7, the sampled one within its O(dt) (dt = 0.01).
    ode = solve_ivp(
        lambda _, s: [s[2] * s[1] - s[0] + math.cos(s[2]) - 1.0,
                      -s[2] * s[0] + math.sin(s[2]), -s[2]],
        (0.0, 40.0), [0.5, -0.8, 0.6], method='DOP853', rtol=1e-12, atol=1e-12)
    limit = math.hypot(*ode.y[:2, -1])
    continuous = simulate_continuous(ConstantTwist(1.0, 0.0), gains, start, duration=40.0,
                                     sample_dt=0.1)
    assert continuous.e_norm[-1] == pytest.approx(limit, abs=1e-7)
    assert e[-1] == pytest.approx(limit, abs=5e-3)
    turning = simulate_sampled(ConstantTwist(1.0, 0.3), gains, start, dt=0.01, duration=40.0)
    assert turning.e_norm[-1] < 1e-3
    cascade = simulate_sampled(ConstantTwist(1.0, 0.0), Gains(0.5, 3.3), start, dt=0.01,
                               duration=40.0)
    assert cascade.e_norm[-1] < 1e-3


def test_gain_conditions() -> None:
    KanayamaGains(1e-9, 1e-9, 1e-9)
    LinearCascadeGains(1e-9, 1e-9, -0.999)
    bad = [
        (lambda: KanayamaGains(0.0, 1.0, 1.0), 'kanayama: gain k_x must be > 0, got 0.0'),
        (lambda: KanayamaGains(1.0, -1.0, 1.0), 'kanayama: gain k_y must be > 0, got -1.0'),
        (lambda: KanayamaGains(1.0, 1.0, math.inf), 'kanayama: gain k_theta must be finite'),
        (lambda: KanayamaGains(1.0, True, 1.0), 'kanayama: gain k_y must be a number'),
        (lambda: LinearCascadeGains(0.0, 1.0, 0.0), 'linear_cascade: gain c1 must be > 0'),
        (lambda: LinearCascadeGains(1.0, 0.0, 0.0), 'linear_cascade: gain c2 must be > 0'),
        (lambda: LinearCascadeGains(1.0, 1.0, -1.0), 'linear_cascade: gain c3 must be > -1'),
        (lambda: LinearCascadeGains(1.0, 1.0, math.nan), 'linear_cascade: gain c3 must be '
                                                        'finite'),
        (lambda: Gains(0.5, 0.0), 'k_mu must be finite and > 0'),
    ]
    for build, message in bad:
        with pytest.raises(ConfigError) as info:
            build()
        assert str(info.value).startswith(message)
        assert '\n' not in str(info.value)


def test_registry() -> None:
    assert LAW_NAMES == ('cascade', 'kanayama', 'linear_cascade')
    for name, spec in LAWS.items():
        assert spec.gains_type.law == name
        assert law_spec(name) is spec
    assert LAWS['kanayama'].gain_names == ('k_x', 'k_y', 'k_theta')
    assert make_gains('linear_cascade', {'c1': 1.0, 'c2': 2.0, 'c3': 0.0}) == \
        LinearCascadeGains(1.0, 2.0, 0.0)
    with pytest.raises(ConfigError, match="unknown law 'pid': use one of cascade, kanayama"):
        law_spec('pid')
    with pytest.raises(ConfigError, match='kanayama: gain k_theta is missing'):
        make_gains('kanayama', {'k_x': 1.0, 'k_y': 1.0})
    with pytest.raises(ConfigError, match="cascade: unknown gain 'c1'"):
        make_gains('cascade', {'k_e': 1.0, 'k_mu': 1.0, 'c1': 1.0})
    # evaluate_law dispatches on the gains' own law.
    args = (0.3, -0.2, 0.4, 1.5, 0.2, 0.01, -0.02)
    assert evaluate_law(GAINS['kanayama'], *args) == kanayama_law(*args, 0.7, 0.4, 1.3)
    assert evaluate_law(GAINS['cascade'], *args).v == pytest.approx(
        math.hypot(1.5 - 0.5 * 0.3 + 0.2 * 0.2, 0.2 * 0.3 + 0.5 * 0.2))


def test_gain_overrides() -> None:
    parsed = parse_gain_overrides('kanayama:k_x=1,k_y=0.5,linear_cascade:c3=0')
    assert parsed == {'kanayama': {'k_x': 1.0, 'k_y': 0.5}, 'linear_cascade': {'c3': 0.0}}
    new = override_gains(GAINS['kanayama'], parsed['kanayama'])
    assert new == KanayamaGains(1.0, 0.5, 1.3)
    for text, message in [
        ('k_x=1', "gain 'k_x=1' has no law"),
        ('pid:k=1', "unknown law 'pid'"),
        ('kanayama:c1=1', "kanayama: unknown gain 'c1'"),
        ('kanayama:k_x', "gain 'k_x' is not NAME=VALUE"),
        ('kanayama:k_x=fast', "kanayama: gain k_x = 'fast' is not a number"),
        ('kanayama:k_x=nan', 'kanayama: gain k_x must be finite'),
        ('kanayama:k_x=1,,k_y=2', 'empty item'),
    ]:
        with pytest.raises(ConfigError, match=message):
            parse_gain_overrides(text)
    with pytest.raises(ConfigError, match='linear_cascade: gain c3 must be > -1'):
        override_gains(GAINS['linear_cascade'], {'c3': -2.0})


def linearised_rates(law: str, gains: KanayamaGains | LinearCascadeGains, vr: float,
                     wr: float) -> np.ndarray:
    """Eigenvalues of the robot-frame error dynamics under the law, at e = 0 (by differences)."""
    fn = kanayama_by_hand if law == 'kanayama' else linear_cascade_by_hand

    def f(s: np.ndarray) -> np.ndarray:
        xe, ye, te = s
        v, w = fn(xe, ye, te, vr, wr, gains)  # type: ignore[operator]
        return np.array([w * ye - v + vr * math.cos(te), -w * xe + vr * math.sin(te), wr - w])

    h = 1e-6
    jac = np.column_stack([(f(h * unit) - f(-h * unit)) / (2 * h) for unit in np.eye(3)])
    return np.linalg.eigvals(jac)


@pytest.mark.parametrize('name', ['curvilinear', 'straight_test2', 'spiral_comparative'])
def test_matched_gains_share_the_cascade_slowest_rate(name: str) -> None:
    sc = load_scenario(name)
    env = sc.envelope
    matched = matched_gains(sc.gains, env)
    assert matched['cascade'] == sc.gains
    k_e = sc.gains.k_e
    # Kanayama about a straight reference at v_r,max: every pole at -k_e (a double pole).
    kan = linearised_rates('kanayama', matched['kanayama'], env.v_r_max, 0.0)
    assert np.max(kan.real) == pytest.approx(-k_e, abs=2e-3)
    assert np.min(kan.real) == pytest.approx(-k_e, abs=2e-3)
    lin = matched['linear_cascade']
    assert isinstance(lin, LinearCascadeGains) and lin.c1 == sc.gains.k_mu
    if env.omega_r_max > 0.0:
        rates = linearised_rates('linear_cascade', lin, env.v_r_max, env.omega_r_max)
        assert np.max(rates.real) == pytest.approx(-k_e, abs=2e-3)
    else:
        # On a straight line one pole is at 0 whatever the gains: y_e does not converge.
        rates = linearised_rates('linear_cascade', lin, env.v_r_max, 0.0)
        assert np.max(rates.real) == pytest.approx(0.0, abs=1e-6)


def test_matched_linear_cascade_on_a_slow_turn_raises_c3() -> None:
    env = Envelope(1.0, 2.0, 0.25)
    lin = matched_gains(Gains(0.5, 3.3), env)['linear_cascade']
    assert isinstance(lin, LinearCascadeGains)
    assert lin.c3 == pytest.approx(0.25 / 0.0625 - 1.0)
    rates = linearised_rates('linear_cascade', lin, 2.0, 0.25)
    assert np.max(rates.real) == pytest.approx(-0.5, abs=2e-3)
