"""The bound monitor: the start conditions (54), (55), e_theta(t0), and D > 0, ||e|| < s.

Levels follow diagnostic_msgs/DiagnosticStatus: OK = 0, WARN = 1, ERROR = 2.
- ERROR while D <= 0 (the law is past the jump of arctan(N/D); atan2 keeps it finite) and
  while inputs are stale (the controller then commands zero);
- WARN while ||e|| >= s, when the start lay outside the guaranteed region, while a command
  limit is active, and when input messages were dropped;
- OK otherwise.
While the reference is slower than the envelope's v_r,min (a received trajectory slower
than the envelope the bounds were computed for, or its slow ends), Assumption 1 does not
hold for these bounds: the monitor says the guarantee does not apply there (OK, with
`bounds: do not apply here`) and judges neither D > 0 nor ||e|| < s, so it raises no error.
The first violation of each run-time condition is kept with its time and value.

The bounds are the cascade law's. For another law (gains of core/law/baselines.py) the monitor
evaluates none of them: `applies` is False, `bounds` is None, and the status says that the
paper's bounds do not apply (stale inputs, limits and dropped messages are still reported).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

from ..law.bounds import (
    DEFAULT_Q1_FACTOR, BoundReport, StartCheck, check_start, compute_bounds, d_positive, within_s)
from ..law.cascade import Gains, LawOutput
from ..law.registry import LawGains
from ..reference.envelope import Envelope

__all__ = ['ERROR', 'OK', 'WARN', 'BoundMonitor', 'MonitorStatus']

OK, WARN, ERROR = 0, 1, 2
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}


@dataclass(frozen=True)
class MonitorStatus:
    """What the monitor reports: a level, one message, and key/value details."""

    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


class BoundMonitor:
    """Tracks the paper's conditions along a run; cheap enough to call every step."""

    def __init__(self, gains: LawGains, envelope: Envelope, *,
                 q1_factor: float = DEFAULT_Q1_FACTOR) -> None:
        self._envelope = envelope
        self._q1_factor = q1_factor
        self.law = gains.law
        self.applies = isinstance(gains, Gains)
        self.bounds: BoundReport | None = (
            compute_bounds(gains, envelope, q1_factor=q1_factor) if isinstance(gains, Gains)
            else None)
        self.start: StartCheck | None = None
        # The bounds the start was checked against.
        self._start_bounds: BoundReport | None = self.bounds
        self.first_d_violation: tuple[float, float] | None = None
        self.first_s_violation: tuple[float, float] | None = None
        self.d_ok = True
        self.s_ok = True
        self.samples = 0
        self.last_t = math.nan
        self.last_e = math.nan
        self.last_d = math.nan
        self.slow: tuple[float, float] | None = None  # (t, v_r) while v_r < v_r,min
        self.slow_samples = 0

    def set_gains(self, gains: LawGains) -> None:
        """Recompute the bounds for new gains of the same law (the start check is kept)."""
        if gains.law != self.law:
            raise ValueError(f'the monitor was built for {self.law}, not {gains.law}')
        if isinstance(gains, Gains):
            self.bounds = compute_bounds(gains, self._envelope, q1_factor=self._q1_factor)

    def update(self, t: float, out: LawOutput, v_r: float | None = None) -> None:
        """Record one law evaluation at time t (s), for a reference speed v_r if given."""
        e = math.hypot(out.e_x, out.e_y)
        if self.bounds is None:
            self.samples += 1
            self.last_t, self.last_e, self.last_d = t, e, out.D
            return
        if v_r is not None and v_r < self._envelope.v_r_min:
            self.samples += 1
            self.slow_samples += 1
            self.slow = (t, v_r)
            self.last_t, self.last_e, self.last_d = t, e, out.D
            self.d_ok = self.s_ok = True  # not judged: the bounds do not apply here
            return
        self.slow = None
        if self.start is None:
            self.start = check_start(self.bounds, out.e_x, out.e_y, out.e_theta, out.mu)
            self._start_bounds = self.bounds
        self.samples += 1
        self.last_t, self.last_e, self.last_d = t, e, out.D
        self.d_ok = d_positive(out.D)
        self.s_ok = within_s(e, self.bounds.s)
        if not self.d_ok and self.first_d_violation is None:
            self.first_d_violation = (t, out.D)
        if not self.s_ok and self.first_s_violation is None:
            self.first_s_violation = (t, e)

    @property
    def level_key(self) -> tuple[bool, bool, bool, bool]:
        """Return what the level of status() depends on, besides its arguments.

        Two calls with the same key and the same arguments' truth values give the same level:
        the start check, once made, is fixed (and so is what it says), and the slow-reference
        note is OK.
        """
        return (self.samples > 0, self.d_ok, self.s_ok, self.start is None)

    def margins(self, e_norm: float, mu: float) -> tuple[float, float]:
        """Return the margins (s - ||e||, mu0_bound - |mu|) of a sample; NaN without bounds."""
        b = self.bounds
        if b is None:
            return math.nan, math.nan
        return b.s - e_norm, b.mu0_bound - abs(mu)

    def status(self, *, stale: str = '', dropped: int = 0, saturated: str = '') -> MonitorStatus:
        """Combine the conditions into one status; the worst condition names the message."""
        b = self.bounds
        if b is None:
            return self._status_without_bounds(stale, dropped, saturated)
        values = {
            's': f'{b.s:.4f}', 'e0_bound': f'{b.e0_bound:.4f}', 'mu0_bound': f'{b.mu0_bound:.4f}',
            'e_theta0_bound': f'{b.e_theta0_bound:.4f}', 'q1_factor': f'{self._q1_factor:g}',
            'samples': str(self.samples), 'dropped': str(dropped),
        }
        problems: list[tuple[int, str]] = []
        if stale:
            problems.append((ERROR, stale))
        if self.samples and not self.d_ok:
            problems.append((ERROR, f'D = {self.last_d:.3f} <= 0 at t = {self.last_t:.2f} s'))
        if self.samples and not self.s_ok:
            problems.append((WARN, f'||e|| = {self.last_e:.3f} >= s = {b.s:.3f} at '
                                   f't = {self.last_t:.2f} s'))
        if self.start is not None:
            st, sb = self.start, self._start_bounds or b
            values.update(e0=f'{st.e0_norm:.4f}', mu0=f'{st.mu0:.4f}',
                          e_theta0=f'{st.e_theta0:.4f}')
            failed = []
            if not st.e0_ok:
                failed.append(f'||e(t0)|| = {st.e0_norm:.3f} >= {sb.e0_bound:.3f} (54)')
            if not st.mu0_ok:
                failed.append(f'|mu(t0)| = {abs(st.mu0):.3f} >= {sb.mu0_bound:.3f} (55)')
            empty = not st.e_theta0_ok and sb.e_theta0_bound <= 0.0
            if not st.e_theta0_ok and not empty:
                failed.append(f'|e_theta(t0)| = {abs(st.e_theta0):.3f} >= '
                              f'{sb.e_theta0_bound:.3f}')
            if failed:
                problems.append(
                    (WARN, 'start outside the guaranteed region: ' + ', '.join(failed)))
            if empty:
                # 2 mu-bound - alpha_max <= 0: no start satisfies it, not even e = 0.
                problems.append((WARN, 'the bounds guarantee no start for these gains and '
                                       'this envelope: the e_theta(t0) condition is empty '
                                       f'(2 mu-bound - alpha_max = {sb.e_theta0_bound:.3f})'))
        if saturated:
            problems.append((WARN, f'command limited ({saturated}): no exponential guarantee'))
        if dropped:
            problems.append((WARN, f'{dropped} input message(s) dropped'))
        if self.slow is not None:
            t, v_r = self.slow
            values['bounds'] = 'do not apply here'
            problems.append((OK, f"v_r = {v_r:.3f} m/s is below the envelope's v_r,min = "
                                 f'{self._envelope.v_r_min:.3f} m/s at t = {t:.2f} s: the '
                                 "paper's guarantee does not apply here"))
        if self.slow_samples:
            values['slow_samples'] = str(self.slow_samples)
        if self.first_d_violation is not None:
            t, d = self.first_d_violation
            values['first_D_violation'] = f'D = {d:.4f} at t = {t:.2f} s'
        if self.first_s_violation is not None:
            t, e = self.first_s_violation
            values['first_s_violation'] = f'||e|| = {e:.4f} at t = {t:.2f} s'
        if not problems:
            if not self.samples:
                return MonitorStatus(OK, 'waiting for the first sample', values)
            return MonitorStatus(OK, f'D > 0 and ||e|| < s = {b.s:.3f} hold', values)
        return _combine(problems, values)

    def _status_without_bounds(self, stale: str, dropped: int, saturated: str
                               ) -> MonitorStatus:
        """Return the status of a law that the paper's bounds do not cover."""
        note = f"law {self.law}: the paper's bounds (51), (54), (55) do not apply"
        values = {'law': self.law, 'bounds': 'do not apply', 'samples': str(self.samples),
                  'dropped': str(dropped)}
        problems: list[tuple[int, str]] = []
        if stale:
            problems.append((ERROR, stale))
        if saturated:
            problems.append((WARN, f'command limited ({saturated})'))
        if dropped:
            problems.append((WARN, f'{dropped} input message(s) dropped'))
        if not problems:
            if not self.samples:
                return MonitorStatus(OK, f'waiting for the first sample; {note}', values)
            return MonitorStatus(OK, note, values)
        values['note'] = note
        return _combine(problems, values)


def _combine(problems: list[tuple[int, str]], values: dict[str, str]) -> MonitorStatus:
    """Return the status of the worst problems, the others under `also`."""
    level = max(level for level, _ in problems)
    message = '; '.join(text for lvl, text in problems if lvl == level)
    others = [text for lvl, text in problems if lvl != level]
    if others:
        values['also'] = '; '.join(others)
    return MonitorStatus(level, message, values)
