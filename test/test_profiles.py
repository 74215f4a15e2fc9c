"""Tests of the reference profiles against closed forms, scipy integrations and derivatives."""

from __future__ import annotations

import math
from pathlib import Path
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from unicycle_tracking.core.errors import ProfileError
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.reference.figure_eight import FigureEight
from unicycle_tracking.core.reference.profile import Profile
from unicycle_tracking.core.reference.spline import TrajectoryFile
from unicycle_tracking.core.reference.terms import Rational, Sinusoid, TermsProfile, TimeSeries

# ---------------------------------------------------------------------------------------
# The paper's time-varying references, written as TermsProfile and as plain formulas.

# Sec. 4.1: v_r = 1.6 - 0.1 sin t, omega_r = 0.5 sin(0.25 t), q_r(0) = (0, 0, 0).
CURVILINEAR_V = TimeSeries(1.6, (Sinusoid(-0.1, 1.0),))
CURVILINEAR_W = TimeSeries(0.0, (Sinusoid(0.5, 0.25),))
# Sec. 4.3: v_r = 5/(t + 5), omega_r = 1.2 + 1/(t + 5), q_r(0) = (0, 0, 1).
SPIRAL_V = TimeSeries(0.0, (), (Rational(0.0, 5.0, 5.0),))
SPIRAL_W = TimeSeries(1.2, (), (Rational(0.0, 1.0, 5.0),))


def curvilinear() -> TermsProfile:
    return TermsProfile(CURVILINEAR_V, CURVILINEAR_W)


def spiral() -> TermsProfile:
    return TermsProfile(SPIRAL_V, SPIRAL_W, theta0=1.0)


def curvilinear_twist(t: float) -> tuple[float, float]:
    return 1.6 - 0.1 * math.sin(t), 0.5 * math.sin(0.25 * t)


def spiral_twist(t: float) -> tuple[float, float]:
    return 5.0 / (t + 5.0), 1.2 + 1.0 / (t + 5.0)


def curvilinear_heading(t: float) -> float:
    # int_0^t 0.5 sin(0.25 s) ds = 2 (1 - cos(0.25 t))
    return 2.0 * (1.0 - math.cos(0.25 * t))


def spiral_heading(t: float) -> float:
    # 1 + int_0^t (1.2 + 1/(s + 5)) ds = 1 + 1.2 t + ln((t + 5) / 5)
    return 1.0 + 1.2 * t + math.log((t + 5.0) / 5.0)


def integrate_unicycle(twist, start: tuple[float, float, float], times: list[float]):
    """Integrate the unicycle (16) driven by a closed-form twist with DOP853 at 1e-12."""
    def rhs(t: float, q: np.ndarray) -> list[float]:
        v, w = twist(t)
        return [v * math.cos(q[2]), v * math.sin(q[2]), w]

    sol = solve_ivp(rhs, (0.0, max(times)), list(start), method='DOP853', t_eval=times,
                    rtol=1e-12, atol=1e-12)
    assert sol.success
    return sol.y


TERMS_CASES = [
    pytest.param(curvilinear, curvilinear_twist, curvilinear_heading, (0.0, 0.0, 0.0),
                 id='curvilinear-4.1'),
    pytest.param(spiral, spiral_twist, spiral_heading, (0.0, 0.0, 1.0), id='spiral-4.3'),
]


@pytest.mark.parametrize(('make', 'twist', 'heading', 'start'), TERMS_CASES)
def test_terms_pose_matches_independent_integration(make, twist, heading, start) -> None:
    profile = make()
    times = [0.0, 0.013, 0.5, 1.0, 2.718, 7.77, 12.0, 20.0]
    expected = integrate_unicycle(twist, start, times)
    for k, t in enumerate(times):
        ref = profile.sample(t)
        assert ref.t == t
        assert ref.x == pytest.approx(expected[0, k], abs=1e-9)
        assert ref.y == pytest.approx(expected[1, k], abs=1e-9)
        assert ref.theta == pytest.approx(expected[2, k], abs=1e-9)
        # theta_r against the hand-computed closed-form integral of omega_r
        assert ref.theta == pytest.approx(heading(t), abs=1e-12)
        v, w = twist(t)
        assert ref.v == pytest.approx(v, abs=1e-14)
        assert ref.omega == pytest.approx(w, abs=1e-14)


@pytest.mark.parametrize(('make', 'twist', 'heading', 'start'), TERMS_CASES)
def test_terms_stepwise_pose_matches_independent_integration(make, twist, heading,
                                                             start) -> None:
    # As the simulator and the generator sample it: every t_k = k dt, in order, over 20 s at
    # dt = 0.01.
    profile = make()
    times = [k * 0.01 for k in range(2001)]
    expected = integrate_unicycle(twist, start, times)
    for k, t in enumerate(times):
        ref = profile.sample(t)
        if k % 97 == 0 or k == 2000:
            assert ref.x == pytest.approx(expected[0, k], abs=1e-9)
            assert ref.y == pytest.approx(expected[1, k], abs=1e-9)


def test_terms_samples_are_the_same_bits_in_any_order() -> None:
    # Each sample integrates from the panel boundary below it, whatever came before (say,
    # DOP853 going back after a rejected step): the same t gives the same sample, bit for bit.
    straight, jumpy = curvilinear(), curvilinear()
    forward = [straight.sample(k * 0.01) for k in range(601)]
    for t in (3.0, 6.0, 2.537, 4.2, 1.0e-3):
        jumpy.sample(t)
    assert [jumpy.sample(k * 0.01) for k in range(601)] == forward


def test_terms_samples_do_not_depend_on_query_order() -> None:
    # The panel cache does not change the answer: late-first and early-first agree.
    forward, backward = curvilinear(), curvilinear()
    times = [0.37, 3.1, 9.05, 15.5]
    first = [forward.sample(t) for t in times]
    second = [backward.sample(t) for t in reversed(times)][::-1]
    for a, b in zip(first, second):
        assert a.x == pytest.approx(b.x, abs=1e-13)
        assert a.y == pytest.approx(b.y, abs=1e-13)


def test_terms_derivatives_closed_form() -> None:
    # 4.1: v_r' = -0.1 cos t, omega_r' = 0.125 cos(0.25 t); 4.3: -5/(t+5)^2, -1/(t+5)^2.
    for t in (0.0, 1.0, 4.0):
        ref = curvilinear().sample(t)
        assert ref.dv == pytest.approx(-0.1 * math.cos(t), abs=1e-15)
        assert ref.domega == pytest.approx(0.125 * math.cos(0.25 * t), abs=1e-15)
        ref = spiral().sample(t)
        assert ref.dv == pytest.approx(-5.0 / (t + 5.0) ** 2, abs=1e-15)
        assert ref.domega == pytest.approx(-1.0 / (t + 5.0) ** 2, abs=1e-15)


def test_time_series_integral_with_phase_and_rational_a() -> None:
    # f = 0.3 + 0.7 sin(2 t + 0.4) + (0.2 + 1.5 / (t + 2)); integral by hand.
    series = TimeSeries(0.3, (Sinusoid(0.7, 2.0, 0.4),), (Rational(0.2, 1.5, 2.0),))
    for t in (0.0, 0.9, 6.0):
        by_hand = (0.3 * t - 0.35 * (math.cos(2.0 * t + 0.4) - math.cos(0.4))
                   + 0.2 * t + 1.5 * math.log((t + 2.0) / 2.0))
        assert series.integral(t) == pytest.approx(by_hand, abs=1e-14)
        assert series.value(t) == pytest.approx(
            0.3 + 0.7 * math.sin(2.0 * t + 0.4) + 0.2 + 1.5 / (t + 2.0), abs=1e-15)


# ---------------------------------------------------------------------------------------
# Every profile type: derivatives and pose consistent with the twist (16).

FIGURE_EIGHT = FigureEight(2.0, 1.0, 30.0, cx=0.5, cy=-0.25)


def figure_eight_file(path: Path, profile: FigureEight = FIGURE_EIGHT, *, samples: int = 400,
                      t_offset: float = 0.0, with_twist: bool = False) -> Path:
    """Write `samples` samples of one period of a figure-eight as a CSV."""
    lines = ['t,x,y,theta,v,omega' if with_twist else 't,x,y,theta']
    for t in np.linspace(0.0, profile.period, samples):
        ref = profile.sample(float(t))
        fields = [ref.t + t_offset, ref.x, ref.y, ref.theta]
        if with_twist:
            fields += [ref.v, ref.omega]
        lines.append(','.join(repr(float(value)) for value in fields))
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def profile_cases(tmp_path: Path) -> dict[str, tuple[Profile, list[float]]]:
    """Each profile type with a few interior times where it is evaluated."""
    general = [0.3, 1.7, 4.2, 7.5, 11.0, 16.25]
    return {
        'line': (ConstantTwist(1.3, 0.0, 1.0, -2.0, 0.7), general),
        'circle': (ConstantTwist(0.8, -0.6, 0.2, 0.1, 2.5), general),
        'terms-4.1': (curvilinear(), general),
        'terms-4.3': (spiral(), general),
        'figure-eight': (FIGURE_EIGHT, general + [22.4, 28.9]),
        'file': (TrajectoryFile.from_csv(str(figure_eight_file(tmp_path / 'f8.csv'))),
                 general + [22.4, 28.9]),
    }


CASE_NAMES = ['line', 'circle', 'terms-4.1', 'terms-4.3', 'figure-eight', 'file']


@pytest.mark.parametrize('name', CASE_NAMES)
def test_derivatives_match_finite_differences(name: str, tmp_path: Path) -> None:
    profile, times = profile_cases(tmp_path)[name]
    h = 1e-4
    for t in times:
        ref = profile.sample(t)
        plus, minus = profile.sample(t + h), profile.sample(t - h)
        assert ref.dv == pytest.approx((plus.v - minus.v) / (2 * h), abs=1e-7)
        assert ref.domega == pytest.approx((plus.omega - minus.omega) / (2 * h), abs=1e-7)


@pytest.mark.parametrize('name', CASE_NAMES)
def test_pose_is_consistent_with_twist(name: str, tmp_path: Path) -> None:
    profile, times = profile_cases(tmp_path)[name]
    h = 1e-4
    for t in times:
        ref = profile.sample(t)
        assert ref.v > 0.0
        plus, minus = profile.sample(t + h), profile.sample(t - h)
        # x' = v cos theta, y' = v sin theta, theta' = omega (theta unwrapped across +-pi)
        assert (plus.x - minus.x) / (2 * h) == pytest.approx(ref.v * math.cos(ref.theta),
                                                             abs=1e-7)
        assert (plus.y - minus.y) / (2 * h) == pytest.approx(ref.v * math.sin(ref.theta),
                                                             abs=1e-7)
        turn = math.remainder(plus.theta - minus.theta, 2.0 * math.pi)
        assert turn / (2 * h) == pytest.approx(ref.omega, abs=1e-7)


@pytest.mark.parametrize('name', CASE_NAMES)
def test_twist_vectorised_matches_sample(name: str, tmp_path: Path) -> None:
    profile, times = profile_cases(tmp_path)[name]
    v, omega = profile.twist(np.asarray(times))
    for k, t in enumerate(times):
        ref = profile.sample(t)
        assert v[k] == pytest.approx(ref.v, abs=1e-12)
        assert omega[k] == pytest.approx(ref.omega, abs=1e-12)


# ---------------------------------------------------------------------------------------
# Closed forms.

def test_constant_twist_circle_closed_form() -> None:
    v, w, x0, y0, th0 = 0.8, -0.6, 0.2, 0.1, 2.5
    profile = ConstantTwist(v, w, x0, y0, th0)
    radius = v / w
    for t in (0.0, 0.25, 3.0, 10.0, 31.4):
        ref = profile.sample(t)
        # x = x0 + R (sin(th0 + w t) - sin th0), y = y0 - R (cos(th0 + w t) - cos th0)
        assert ref.x == pytest.approx(x0 + radius * (math.sin(th0 + w * t) - math.sin(th0)),
                                      abs=1e-12)
        assert ref.y == pytest.approx(y0 - radius * (math.cos(th0 + w * t) - math.cos(th0)),
                                      abs=1e-12)
        assert ref.theta == pytest.approx(th0 + w * t, abs=1e-12)
        assert (ref.v, ref.omega, ref.dv, ref.domega) == (v, w, 0.0, 0.0)
        # every point is on the circle about the centre (x0 - R sin th0, y0 + R cos th0)
        centre = (x0 - radius * math.sin(th0), y0 + radius * math.cos(th0))
        assert math.hypot(ref.x - centre[0], ref.y - centre[1]) == pytest.approx(
            abs(radius), abs=1e-12)


def test_constant_twist_line_closed_form() -> None:
    profile = ConstantTwist(1.6, 0.0)
    for t in (0.0, 1.0, 12.5):
        ref = profile.sample(t)
        assert (ref.x, ref.y, ref.theta) == (pytest.approx(1.6 * t, abs=1e-12), 0.0, 0.0)


def test_figure_eight_closed_form() -> None:
    w = 2.0 * math.pi / 30.0
    for t in (0.0, 5.0, 13.0, 21.0):
        ref = FIGURE_EIGHT.sample(t)
        assert ref.x == pytest.approx(0.5 + 2.0 * math.sin(w * t), abs=1e-14)
        assert ref.y == pytest.approx(-0.25 + math.sin(2 * w * t), abs=1e-14)
        dx, dy = 2.0 * w * math.cos(w * t), 2.0 * w * math.cos(2 * w * t)
        assert ref.v == pytest.approx(math.hypot(dx, dy), abs=1e-14)
        assert math.remainder(ref.theta - math.atan2(dy, dx), 2 * math.pi) == pytest.approx(
            0.0, abs=1e-12)


# ---------------------------------------------------------------------------------------
# Trajectory files.

def assert_reproduces(profile: TrajectoryFile, truth: FigureEight, t_shift: float = 0.0
                      ) -> None:
    """Assert that the interpolated file is the figure-eight within tolerances."""
    for t in np.linspace(0.0, truth.period, 301):
        got, want = profile.sample(float(t)), truth.sample(float(t) + t_shift)
        # a quintic spline through 400 samples: errors shrink like h^6 (h = 75 ms)
        assert got.x == pytest.approx(want.x, abs=1e-9)
        assert got.y == pytest.approx(want.y, abs=1e-9)
        assert math.remainder(got.theta - want.theta, 2 * math.pi) == pytest.approx(0, abs=1e-9)
        assert got.v == pytest.approx(want.v, abs=1e-8)
        assert got.omega == pytest.approx(want.omega, abs=1e-7)
        assert got.dv == pytest.approx(want.dv, abs=1e-7)
        assert got.domega == pytest.approx(want.domega, abs=1e-5)


def test_trajectory_file_reproduces_figure_eight(tmp_path: Path) -> None:
    path = figure_eight_file(tmp_path / 'f8.csv')
    profile = TrajectoryFile.from_csv(str(path))
    assert profile.t_end == pytest.approx(30.0, abs=1e-12)
    assert_reproduces(profile, FIGURE_EIGHT)


def test_trajectory_file_with_twist_columns_and_offset_stamps(tmp_path: Path) -> None:
    # Stamps start at 100 s: the profile's t = 0 is the first stamp.
    path = figure_eight_file(tmp_path / 'f8.csv', t_offset=100.0, with_twist=True)
    profile = TrajectoryFile.from_csv(str(path))
    assert profile.t0 == pytest.approx(100.0)
    assert profile.t_end == pytest.approx(30.0, abs=1e-9)
    assert_reproduces(profile, FIGURE_EIGHT)


def test_trajectory_file_comments_are_skipped(tmp_path: Path) -> None:
    path = figure_eight_file(tmp_path / 'f8.csv')
    path.write_text('# a figure-eight\n# a = 2, b = 1\n' + path.read_text(), encoding='utf-8')
    assert_reproduces(TrajectoryFile.from_csv(str(path)), FIGURE_EIGHT)


# ---------------------------------------------------------------------------------------
# Errors.

def straight_samples(n: int = 20) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, 5.0, n)
    return {'t': t, 'x': 2.0 * t, 'y': np.zeros(n), 'theta': np.zeros(n)}


def write_columns(path: Path, data: dict[str, np.ndarray]) -> Path:
    lines = [','.join(data)] + [','.join(repr(float(v)) for v in row)
                                for row in zip(*data.values())]
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def test_error_unsorted_times(tmp_path: Path) -> None:
    data = straight_samples()
    data['t'][[4, 5]] = data['t'][[5, 4]]
    with pytest.raises(ProfileError, match='unsorted times at rows 5 and 6'):
        TrajectoryFile.from_csv(str(write_columns(tmp_path / 'a.csv', data)))


def test_error_duplicate_times(tmp_path: Path) -> None:
    data = straight_samples()
    data['t'][7] = data['t'][6]
    with pytest.raises(ProfileError, match='duplicate times at rows 7 and 8'):
        TrajectoryFile.from_csv(str(write_columns(tmp_path / 'a.csv', data)))


def test_error_non_numeric_field_names_its_line(tmp_path: Path) -> None:
    path = write_columns(tmp_path / 'a.csv', straight_samples())
    lines = path.read_text().splitlines()
    lines[4] = lines[4].split(',')[0] + ',abc,0.0,0.0'
    # a comment line above must not shift the reported line number
    path.write_text('# header comment\n' + '\n'.join(lines) + '\n', encoding='utf-8')
    with pytest.raises(ProfileError) as info:
        TrajectoryFile.from_csv(str(path))
    message = str(info.value)
    # lines[4] is line 5 of the table, line 6 of the file after the comment
    assert f'{path}:6:' in message
    assert "x = 'abc' is not a number" in message


def test_error_missing_column(tmp_path: Path) -> None:
    data = straight_samples()
    del data['theta']
    with pytest.raises(ProfileError, match='missing theta'):
        TrajectoryFile.from_csv(str(write_columns(tmp_path / 'a.csv', data)))


def test_error_missing_and_empty_file(tmp_path: Path) -> None:
    with pytest.raises(ProfileError, match='cannot read the trajectory file'):
        TrajectoryFile.from_csv(str(tmp_path / 'nothing.csv'))
    (tmp_path / 'empty.csv').write_text('')
    with pytest.raises(ProfileError, match='empty'):
        TrajectoryFile.from_csv(str(tmp_path / 'empty.csv'))


def test_error_constant_twist_zero_speed() -> None:
    with pytest.raises(ProfileError, match=r'v_r must be > 0'):
        ConstantTwist(0.0, 0.5)
    with pytest.raises(ProfileError, match=r'v_r must be > 0'):
        ConstantTwist(-1.0, 0.0)


def test_error_terms_nonpositive_initial_speed() -> None:
    # v_r(0) = 0.2 - 0.2 = 0
    with pytest.raises(ProfileError, match=r'v_r\(0\) = 0'):
        TermsProfile(TimeSeries(0.2, (), (Rational(0.0, -0.2, 1.0),)), TimeSeries())
    with pytest.raises(ProfileError, match=r'v_r must be > 0'):
        TermsProfile(TimeSeries(-0.1), TimeSeries(0.3))


def test_error_envelope_speed_crosses_zero() -> None:
    # v_r = 0.5 + sin t is positive at 0 but below 0 on (7 pi / 6, 11 pi / 6)
    profile = TermsProfile(TimeSeries(0.5, (Sinusoid(1.0, 1.0),)), TimeSeries(0.2))
    envelope = profile.envelope(3.0)
    assert envelope.v_r_min == pytest.approx(0.5, abs=1e-12)
    assert envelope.v_r_max == pytest.approx(1.5, abs=1e-4)
    with pytest.raises(ProfileError, match=r'v_r must be > 0') as info:
        profile.envelope(10.0)
    # the reported time and value are those of the minimum at 3 pi / 2
    found = re.search(r'v_r\(([0-9.]+) s\) = (-?[0-9.]+) m/s', str(info.value))
    assert found is not None
    assert float(found.group(1)) == pytest.approx(1.5 * math.pi, abs=0.005)
    assert float(found.group(2)) == pytest.approx(-0.5, abs=1e-4)


def test_error_sampling_file_outside_its_span(tmp_path: Path) -> None:
    profile = TrajectoryFile.from_csv(str(write_columns(tmp_path / 'a.csv', straight_samples())))
    assert profile.sample(5.0).x == pytest.approx(10.0, abs=1e-9)
    for t in (-0.01, 5.01, 100.0):
        with pytest.raises(ProfileError, match='outside the trajectory'):
            profile.sample(t)


def test_error_heading_inconsistent_with_path(tmp_path: Path) -> None:
    data = straight_samples()
    data['theta'][10] = 0.5  # moving along +x with a heading of 0.5 rad
    with pytest.raises(ProfileError, match='differs from the path direction by 0.500 rad'):
        TrajectoryFile.from_csv(str(write_columns(tmp_path / 'a.csv', data)))
    data = straight_samples()
    data['x'] = -data['x']  # reversing: heading 0 but moving along -x
    with pytest.raises(ProfileError, match='differs from the path direction'):
        TrajectoryFile.from_csv(str(write_columns(tmp_path / 'b.csv', data)))


def test_error_twist_columns_inconsistent_with_path(tmp_path: Path) -> None:
    data = straight_samples()
    data['v'] = np.full(len(data['t']), 2.0)
    data['omega'] = np.zeros(len(data['t']))
    TrajectoryFile.from_csv(str(write_columns(tmp_path / 'good.csv', data)))
    data['v'][3] = 2.5
    with pytest.raises(ProfileError, match='v at t = .* but the path moves at 2 m/s'):
        TrajectoryFile.from_csv(str(write_columns(tmp_path / 'v.csv', data)))
    data['v'][3] = 2.0
    data['omega'][3] = 0.4
    with pytest.raises(ProfileError, match='omega at t = .* but the path turns at'):
        TrajectoryFile.from_csv(str(write_columns(tmp_path / 'w.csv', data)))


# ---------------------------------------------------------------------------------------
# Envelope.

def test_envelope_of_curvilinear() -> None:
    # v_r = 1.6 - 0.1 sin t spans [1.5, 1.7] and |omega_r| = |0.5 sin(t/4)| reaches 0.5
    # within 20 s (t = 2 pi); the envelope bounds them, tight up to rounding.
    envelope = curvilinear().envelope(20.0)
    assert envelope.v_r_min == pytest.approx(1.5, abs=1e-12)
    assert envelope.v_r_max == pytest.approx(1.7, abs=1e-12)
    assert envelope.omega_r_max == pytest.approx(0.5, abs=1e-12)
    assert envelope.v_r_min <= 1.5 and envelope.v_r_max >= 1.7 and envelope.omega_r_max >= 0.5


def test_envelope_of_spiral_is_its_endpoints() -> None:
    # v_r and omega_r decrease monotonically: extremes at t = 0 and t = duration.
    envelope = spiral().envelope(15.0)
    assert envelope.v_r_min == pytest.approx(5.0 / 20.0, abs=1e-12)
    assert envelope.v_r_max == pytest.approx(1.0, abs=1e-12)
    assert envelope.omega_r_max == pytest.approx(1.2 + 1.0 / 5.0, abs=1e-12)


# -- uneven samples: an interpolation that runs backwards between rows ------------------

def _file(t: list[float], x: list[float], **options: float) -> TrajectoryFile:
    return TrajectoryFile(t, x, [0.0] * len(t), [0.0] * len(t), source='f.csv', **options)


def test_a_spline_that_runs_backwards_between_rows_is_refused() -> None:
    """Rows where x always increases, with a slow 5 cm step between 1 m ones.

    The quintic spline overshoots and turns back between the rows at 1 and 2 s: theta_r
    would flip by pi there, and the law answer with a huge turn rate.
    """
    x = [0, 1, 1.05, 2.05, 4.05, 5.05, 6.05, 8.05, 9.05, 10.05, 12.05, 13.05, 13.35]
    t = [float(k) for k in range(len(x))]
    with pytest.raises(ProfileError, match=r'f.csv: the interpolated path runs backwards '
                                           r'between the rows at t = 1 and 2 s'):
        _file(t, x)
    # Evenly sampled, the same kind of motion is accepted, and moves forwards throughout.
    even = _file(t, [1.0 * k for k in range(len(x))])
    dense = np.linspace(0.0, even.t_end, 5000)
    assert np.all(even.twist(dense)[0] > 0.0)
    assert np.all(np.abs([even.sample(float(s)).theta for s in dense[::50]]) < 1e-9)


def test_a_stop_between_rows_is_named_as_a_stop() -> None:
    t = [0.1 * k for k in range(30)]
    x = [min(s, 1.0) if s < 1.5 else s - 0.5 for s in t]  # held at 1.0 from 1.0 to 1.5 s
    with pytest.raises(ProfileError, match=r'the trajectory stops between the rows at '
                                           r't = 1 and 1.1 s \(the same position twice\)'):
        _file(t, x)


def test_only_the_part_in_use_is_checked() -> None:
    """A recording that ends at rest: accepted when the scenario's duration stops before."""
    t = [0.1 * k for k in range(101)]
    x = [s if s <= 8.0 else 8.0 + (s - 8.0) - (s - 8.0) ** 2 / 4.0 for s in t]  # v: 1 -> 0
    with pytest.raises(ProfileError, match='v_r must be > 0'):
        _file(t, x)
    profile = _file(t, x, check_until=7.0)
    assert profile.sample(7.0).v == pytest.approx(1.0, abs=1e-6)
    assert profile.t_end == pytest.approx(10.0)
