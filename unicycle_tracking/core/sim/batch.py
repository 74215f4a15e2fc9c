"""The sampled-data closed loop of simulate_sampled, vectorised over N initial states.

The loop is the simulator's, step for step: at t_k = k dt every robot sees the exact
reference sample (one precomputed reference, shared by all N), the cascade law (19)-(23)
with the analytic alpha' gives (v, omega), and that command is held over [t_k, t_k+1)
while the robot moves on the exact arc. What changes is only how the same numbers are
computed, so that one step of N robots costs a few dozen numpy passes over N values:

- Poses and headings are complex: p = x + i y and P = exp(i theta). The error (17) is
  e = e_x + i e_y = (p - p_r) exp(-i theta_r), and D + i N = v_r - K e with K = k_e - i omega_r,
  so v = |D + i N|, and with E = exp(i e_theta) = P exp(-i theta_r)

      2 mu = arg(E conj(D + i N))            (= wrap(e_theta - alpha), one atan2)
      alpha' = Im((D + i N)' conj(D + i N)) / v^2,
      (D + i N)' = v_r' + K v_r + i (omega_r' + omega_r K) e - K v E,

  which is (18) and the law's alpha' = (N' D - N D') / v^2 written in complex numbers.
- The exact arc over dt is p += v dt P q(h), P *= exp(i h) = 1 - h c + i h s, theta += h, with
  h = omega dt and q(h) = s(h) + i c(h) = (exp(i h) - 1) / (i h), the chord factors
  s = sin(h)/h and c = (1 - cos h)/h of kinematics.integrate_arc. s and c are evaluated by
  their Taylor series (the small-turn series, extended): each step takes as many terms as
  the largest |h| of the batch needs for full precision of the dtype, which is 2-5 terms
  for the usual |omega| dt < 0.2. Past |h| = 0.8 rad per step the closed forms are used.
  No sin or cos of the state is evaluated per step: P is re-derived from theta only every
  REFRESH steps, to keep the rotation's rounding from accumulating.
- Per-state metrics are the tracking_metrics ones over the samples t_0..t_n: max ||e||, the
  5 cm settling time (first time after which ||e|| stays below the threshold) and min D.
  ||e||^2 goes into a block of BLOCK rows that is reduced once per block.
- With full_metrics, also compare's figures (core.study.comparison.law_metrics), as running
  reductions, never a time series: the settling time to fine_threshold (1 cm), the effort
  (the trapezoid of v^2 + omega^2: dt (sum - (first + last) / 2)), peak |v| and |omega|, and
  the share of the held commands (samples 0..n-1) that a limit changed.
- With limits (limits.CommandLimits), each command is limited after the law exactly as
  CommandLimits.apply does in simulate_sampled: |v| and |omega| clipped, then the change
  from the previous command clipped to accel_max dt and alpha_max dt (none at t_0).
- gain_values gives each start its own gains (a column per gain of the law, in the order of
  gains.values()): a batch then spans a grid of gain pairs. For the cascade law the
  per-step scalars that depend on k_e (-K, i (omega_r' + omega_r K), v_r' + K v_r) become
  per-robot arrays, written into buffers each step.

Arrays are float64 or float32 (complex128 or complex64 inside); the dtype is kept
throughout, reference samples included (they are computed in float64 and rounded once per
use). States are processed in chunks of `chunk` robots, which keeps the working set in the
cache; chunks are independent, so they run one after the other.

At the law's singular point (v < V_SINGULAR) the law sets alpha' = 0, as cascade_law does.

The baselines of core/law/baselines.py run through the same loop (the gains' law is used): their
robot-frame errors are x_e + i y_e = -conj(E) e, cos theta_e = Re E and sin theta_e = -Im E,
so Kanayama's law needs no transcendental function at all and the linear cascaded law one
atan2 for theta_e. For them mu and min_D, which only the cascade law defines, are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from ..law.cascade import Gains, V_SINGULAR
from ..law.registry import LawGains
from ..limits import CommandLimits
from ..reference.profile import Profile
from .pure import step_count, step_time_ns

__all__ = ['BLOCK', 'BatchReference', 'BatchResult', 'DEFAULT_CHUNK', 'REFRESH',
           'simulate_batch']

FloatArray = npt.NDArray[np.floating[Any]]
ComplexArray = npt.NDArray[np.complexfloating[Any, Any]]

# Robots per chunk: about 25 arrays of this many values stay in a 2 MiB L2 cache.
DEFAULT_CHUNK = 8192
# Steps between re-deriving P = exp(i theta) from theta (float64 sin/cos are slow in numpy).
REFRESH = 64
# Samples of ||e||^2 kept before they are reduced into the max and the settling index.
BLOCK = 32
# Past this |h| = |omega| dt (rad) the chord factors come from sin and cos, not the series.
SERIES_LIMIT = 0.8
_MAX_TERMS = 8
_TWO_PI = 2.0 * math.pi


def _term_limits(unit_roundoff: float) -> tuple[float, ...]:
    """Return, for m = 1.._MAX_TERMS terms, the largest |h| at which m terms are exact.

    The first omitted term of s is h^(2m) / (2m+1)!, and of c / (h/2) it is
    2 h^(2m) / (2m+2)! (smaller); m terms are enough when it is below the unit roundoff.
    """
    return tuple((unit_roundoff * math.factorial(2 * m + 1)) ** (1.0 / (2 * m))
                 for m in range(1, _MAX_TERMS + 1))


# s(h) = sum_k (-1)^k h^2k / (2k+1)!,  c(h) = h sum_k (-1)^k h^2k / (2k+2)!
_S_COEFFS = tuple((-1) ** k / math.factorial(2 * k + 1) for k in range(_MAX_TERMS))
_C_COEFFS = tuple((-1) ** k / math.factorial(2 * k + 2) for k in range(_MAX_TERMS))
_LIMITS = {np.dtype(np.float64): _term_limits(2.0 ** -53),
           np.dtype(np.float32): _term_limits(2.0 ** -24)}


@dataclass(frozen=True)
class BatchReference:
    """The reference sampled once at t_k = k dt, k = 0..steps (float64, length steps + 1)."""

    dt: float
    t: npt.NDArray[np.float64]
    x: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    theta: npt.NDArray[np.float64]
    v: npt.NDArray[np.float64]
    omega: npt.NDArray[np.float64]
    dv: npt.NDArray[np.float64]
    domega: npt.NDArray[np.float64]

    @classmethod
    def sample(cls, profile: Profile, *, dt: float, duration: float) -> BatchReference:
        """Sample the profile on the simulator's grid (step_time_ns), as simulate_sampled does."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be finite and > 0, got {dt}')
        n = step_count(duration, dt)
        rows = [profile.sample(step_time_ns(k, dt) * 1e-9) for k in range(n + 1)]
        columns = np.array(rows, dtype=np.float64).T
        t, x, y, theta, v, omega, dv, domega = columns
        return cls(dt, t, x, y, theta, v, omega, dv, domega)

    @property
    def steps(self) -> int:
        """Return the number of zero-order-hold steps (samples - 1)."""
        return len(self.t) - 1


@dataclass(frozen=True)
class BatchResult:
    """Per-state outcome of a batch run; every array has one value per initial state.

    Final values are at the last sample t_n = duration. settle_time is the first sample time
    after which ||e|| < settle_threshold holds at every sample (NaN when ||e|| is still at
    or above it at t_n, or is NaN); max_e and min_D are over the samples t_0..t_n.
    """

    dtype: np.dtype[Any]
    steps: int
    t_final: float
    x: FloatArray
    y: FloatArray
    theta: FloatArray
    e_x: FloatArray
    e_y: FloatArray
    e_theta: FloatArray
    mu: FloatArray
    max_e: FloatArray
    settle_time: FloatArray
    settle_threshold: float
    min_D: FloatArray
    # full_metrics only (else None): see the module docstring.
    settle_time_fine: FloatArray | None = None
    effort: FloatArray | None = None
    peak_v: FloatArray | None = None
    peak_omega: FloatArray | None = None
    saturated: FloatArray | None = None

    @property
    def size(self) -> int:
        """Return the number of initial states N."""
        return len(self.x)

    @property
    def e_norm(self) -> FloatArray:
        """Return the final ||e||."""
        norm: FloatArray = np.hypot(self.e_x, self.e_y)
        return norm


def _wrap(angle: FloatArray) -> FloatArray:
    """Wrap to (-pi, pi] as kinematics.wrap_angle does (fmod, then shift)."""
    wrapped: FloatArray = np.fmod(angle + math.pi, _TWO_PI)
    wrapped[wrapped <= 0.0] += _TWO_PI
    result: FloatArray = wrapped - math.pi
    return result


@dataclass
class _Schedule:
    """The per-step scalars of the law, as Python numbers (cheap to broadcast)."""

    p_r: list[complex]      # x_r + i y_r
    rot: list[complex]      # exp(-i theta_r)
    v_r: list[float]
    omega_r: list[float]
    minus_k: list[complex]  # -K = -(k_e - i omega_r)   (cascade law only)
    g: list[complex]        # i (omega_r' + omega_r K)
    h0: list[complex]       # v_r' + K v_r
    t: list[float]
    theta_r_last: float
    dv: list[float]
    domega: list[float]

    @classmethod
    def build(cls, ref: BatchReference, gains: LawGains) -> _Schedule:
        k_e = gains.k_e if isinstance(gains, Gains) else 0.0
        k_law = k_e - 1j * ref.omega
        return cls(
            p_r=(ref.x + 1j * ref.y).tolist(),
            rot=np.exp(-1j * ref.theta).tolist(),
            v_r=ref.v.tolist(),
            omega_r=ref.omega.tolist(),
            minus_k=(-k_law).tolist(),
            g=(1j * (ref.domega + ref.omega * k_law)).tolist(),
            h0=(ref.dv + k_law * ref.v).tolist(),
            t=ref.t.tolist(),
            theta_r_last=float(ref.theta[-1]),
            dv=ref.dv.tolist(),
            domega=ref.domega.tolist())


class _Chunk:
    """Preallocated buffers and the step loop for up to `size` robots."""

    def __init__(self, size: int, real: np.dtype[Any]) -> None:
        cplx = np.result_type(real, np.complex64)
        self.real_dtype = real
        self.limits = _LIMITS[real]

        def r() -> FloatArray:
            return np.empty(size, dtype=real)

        def c() -> ComplexArray:
            return np.empty(size, dtype=cplx)

        self.p, self.rot_p, self.e, self.big_e = c(), c(), c(), c()
        self.z, self.zd, self.zc, self.u, self.w, self.q = c(), c(), c(), c(), c(), c()
        self.theta, self.vsq, self.v, self.ad, self.phi = r(), r(), r(), r(), r()
        self.omega, self.h, self.h2, self.tmp = r(), r(), r(), r()
        self.min_d, self.max_e2 = r(), r()
        self.last_above = np.empty(size, dtype=np.int64)
        # full_metrics, limits and per-robot gains.
        self.last_fine = np.empty(size, dtype=np.int64)
        self.saturated = np.empty(size, dtype=np.int64)
        self.changed, self.changed2 = np.empty(size, bool), np.empty(size, bool)
        self.effort, self.peak_v, self.peak_w, self.y2, self.y_first = r(), r(), r(), r(), r()
        self.v_raw, self.w_raw, self.v_prev, self.w_prev, self.lo, self.hi = (
            r(), r(), r(), r(), r(), r())
        self.mk, self.gk, self.h0k = c(), c(), c()
        self.block = np.empty((BLOCK, size), dtype=real)

    def run(self, sched: _Schedule, gains: LawGains, dt: float, x0: FloatArray,
            y0: FloatArray, theta0: FloatArray, settle2: float, *,
            values: FloatArray | None = None, command_limits: CommandLimits | None = None,
            fine2: float | None = None) -> dict[str, FloatArray]:
        """Simulate the robots of this chunk over every step; return their metrics.

        values: per-robot gains (size, gains); command_limits: the limits; fine2: the
        square of the fine settling threshold, and with it the full metrics.
        """
        n = len(sched.t) - 1
        size = len(x0)
        sl = slice(0, size)
        p, rot_p, e, big_e = self.p[sl], self.rot_p[sl], self.e[sl], self.big_e[sl]
        z, zd, zc, u, w, q = (self.z[sl], self.zd[sl], self.zc[sl], self.u[sl], self.w[sl],
                              self.q[sl])
        theta, vsq, v, ad, phi = (self.theta[sl], self.vsq[sl], self.v[sl], self.ad[sl],
                                  self.phi[sl])
        omega, h, h2, tmp = self.omega[sl], self.h[sl], self.h2[sl], self.tmp[sl]
        min_d, max_e2, last_above = self.min_d[sl], self.max_e2[sl], self.last_above[sl]
        block = self.block[:, sl]
        p.real, p.imag = x0, y0
        theta[...] = theta0
        rot_p.real, rot_p.imag = np.cos(theta), np.sin(theta)
        min_d.fill(np.inf)
        max_e2.fill(0.0)
        last_above.fill(-1)
        limits = self.limits
        v_singular2 = V_SINGULAR * V_SINGULAR
        law = gains.law
        cascade = law == 'cascade'
        kanayama = law == 'kanayama'
        full = fine2 is not None
        cl = command_limits if command_limits is not None and command_limits.active else None
        gain_columns: tuple[Any, ...]
        if values is None:
            gain_columns = tuple(gains.values())
        else:
            gain_columns = tuple(values[:, j].astype(self.real_dtype)
                                 for j in range(values.shape[1]))
        g1, g2, g3 = (*gain_columns, 0.0, 0.0)[:3]
        minus_kmu = -g2
        per_robot = values is not None and cascade
        mk, gk, h0k = self.mk[sl], self.gk[sl], self.h0k[sl]
        if per_robot:
            np.negative(g1, out=mk.real)  # -K = -k_e + i omega_r: the real part is fixed
        last_fine, saturated = self.last_fine[sl], self.saturated[sl]
        changed, changed2 = self.changed[sl], self.changed2[sl]
        effort, peak_v, peak_w, y2, y_first = (self.effort[sl], self.peak_v[sl],
                                               self.peak_w[sl], self.y2[sl], self.y_first[sl])
        v_raw, w_raw, v_prev, w_prev, lo, hi = (self.v_raw[sl], self.w_raw[sl],
                                                self.v_prev[sl], self.w_prev[sl], self.lo[sl],
                                                self.hi[sl])
        if full:
            last_fine.fill(-1)
            saturated.fill(0)
            effort.fill(0.0)
            peak_v.fill(0.0)
            peak_w.fill(0.0)
        if not cascade:
            min_d.fill(np.nan)
            phi.fill(np.nan)
        re, im = np.real, np.imag
        mul, add, sub = np.multiply, np.add, np.subtract
        row = 0
        for k in range(n + 1):
            # The error (17), E = exp(i e_theta) and the law at sample k.
            rot = sched.rot[k]
            sub(p, sched.p_r[k], out=e)
            mul(e, rot, out=e)
            mul(rot_p, rot, out=big_e)
            if per_robot:
                omega_r, v_r = sched.omega_r[k], sched.v_r[k]
                mk.imag.fill(omega_r)
                gk.real.fill(omega_r * omega_r)
                mul(g1, omega_r, out=gk.imag)
                add(gk.imag, sched.domega[k], out=gk.imag)
                mul(g1, v_r, out=h0k.real)
                add(h0k.real, sched.dv[k], out=h0k.real)
                h0k.imag.fill(-omega_r * v_r)
                self._cascade(mk, gk, h0k, v_r, omega_r, minus_kmu, v_singular2, e, big_e,
                              z, zd, zc, u, w, vsq, v, ad, phi, omega, tmp, min_d)
            elif cascade:
                self._cascade(sched.minus_k[k], sched.g[k], sched.h0[k], sched.v_r[k],
                              sched.omega_r[k], minus_kmu, v_singular2, e, big_e, z, zd, zc,
                              u, w, vsq, v, ad, phi, omega, tmp, min_d)
            else:
                self._baseline(kanayama, g1, g2, g3, sched.v_r[k], sched.omega_r[k], e, big_e,
                               w, v, omega, tmp)
            if cl is not None:
                self._limit(cl, k, dt, v, omega, v_raw, w_raw, v_prev, w_prev, lo, hi)
            if full:
                self._commands(k, n, cl is not None, v, omega, v_raw, w_raw, changed,
                               changed2, saturated, effort, peak_v, peak_w, y2, y_first, tmp)
            # Metrics: ||e||^2 into the block (D into its minimum was the cascade's).
            er, ei = re(e), im(e)
            e2 = block[row]
            mul(er, er, out=e2)
            mul(ei, ei, out=tmp)
            add(e2, tmp, out=e2)
            row += 1
            if row == BLOCK or k == n:
                self._reduce(block[:row], k + 1 - row, max_e2, last_above, settle2)
                if fine2 is not None:
                    self._reduce(block[:row], k + 1 - row, max_e2, last_fine, fine2)
                row = 0
            if k == n:
                break
            # The exact arc over [t_k, t_k+1) with (v, omega) held.
            mul(omega, dt, out=h)
            h_max = max(float(h.max()), -float(h.min()))
            mul(h, h, out=h2)
            self._chord(h, h2, h_max, limits, q, tmp)
            mul(rot_p, q, out=w)
            mul(v, dt, out=tmp)
            mul(w, tmp, out=u)
            add(p, u, out=p)
            # exp(i h) = (1 - h c) + i h s, into u.
            mul(h, im(q), out=tmp)
            sub(1.0, tmp, out=re(u))
            mul(h, re(q), out=im(u))
            mul(rot_p, u, out=rot_p)
            add(theta, h, out=theta)
            if (k + 1) % REFRESH == 0:
                np.cos(theta, out=re(rot_p))
                np.sin(theta, out=im(rot_p))
        settle = np.full(size, np.nan, dtype=self.real_dtype)
        settled = last_above < n
        settle[settled] = np.asarray(sched.t)[last_above[settled] + 1]
        theta_r = sched.theta_r_last
        out = {
            'x': re(p).copy(), 'y': im(p).copy(), 'theta': theta.copy(),
            'e_x': re(e).copy(), 'e_y': im(e).copy(),
            'e_theta': _wrap(theta - theta_r).astype(self.real_dtype),
            'mu': (0.5 * phi).astype(self.real_dtype),
            'max_e': np.sqrt(max_e2), 'settle_time': settle, 'min_D': min_d.copy(),
        }
        if full:
            fine = np.full(size, np.nan, dtype=self.real_dtype)
            settled = last_fine < n
            fine[settled] = np.asarray(sched.t)[last_fine[settled] + 1]
            # The trapezoid: dt (sum over the samples - (first + last) / 2); y2 is the last.
            total = (effort - 0.5 * (y_first + y2)) * dt
            out.update({'settle_time_fine': fine, 'effort': total.astype(self.real_dtype),
                        'peak_v': peak_v.copy(), 'peak_omega': peak_w.copy(),
                        'saturated': (saturated / max(n, 1)).astype(self.real_dtype)})
        return out

    @staticmethod
    def _limit(cl: CommandLimits, k: int, dt: float, v: FloatArray, omega: FloatArray,
               v_raw: FloatArray, w_raw: FloatArray, v_prev: FloatArray, w_prev: FloatArray,
               lo: FloatArray, hi: FloatArray) -> None:
        """Limit (v, omega) in place as CommandLimits.apply does; keep the law's in *_raw."""
        np.copyto(v_raw, v)
        np.copyto(w_raw, omega)
        for value, bound in ((v, cl.v_max), (omega, cl.omega_max)):
            if math.isfinite(bound):
                np.clip(value, -bound, bound, out=value)
        if k > 0:
            for value, prev, rate in ((v, v_prev, cl.accel_max), (omega, w_prev, cl.alpha_max)):
                if math.isfinite(rate):
                    np.subtract(prev, rate * dt, out=lo)
                    np.add(prev, rate * dt, out=hi)
                    np.clip(value, lo, hi, out=value)
        np.copyto(v_prev, v)
        np.copyto(w_prev, omega)

    @staticmethod
    def _commands(k: int, n: int, limited: bool, v: FloatArray, omega: FloatArray,
                  v_raw: FloatArray, w_raw: FloatArray, changed: npt.NDArray[np.bool_],
                  changed2: npt.NDArray[np.bool_], saturated: npt.NDArray[np.int64],
                  effort: FloatArray, peak_v: FloatArray, peak_w: FloatArray, y2: FloatArray,
                  y_first: FloatArray, tmp: FloatArray) -> None:
        """Fold the command of sample k into the effort, the peaks and the saturation count."""
        np.multiply(v, v, out=y2)
        np.multiply(omega, omega, out=tmp)
        np.add(y2, tmp, out=y2)
        np.add(effort, y2, out=effort)
        if k == 0:
            np.copyto(y_first, y2)
        np.abs(v, out=tmp)
        np.maximum(peak_v, tmp, out=peak_v)
        np.abs(omega, out=tmp)
        np.maximum(peak_w, tmp, out=peak_w)
        if limited and k < n:
            np.not_equal(v, v_raw, out=changed)
            np.not_equal(omega, w_raw, out=changed2)
            np.logical_or(changed, changed2, out=changed)
            np.add(saturated, changed, out=saturated)

    @staticmethod
    def _baseline(kanayama: bool, g1: float, g2: float, g3: float, v_r: float, omega_r: float,
                  e: ComplexArray, big_e: ComplexArray, w: ComplexArray, v: FloatArray,
                  omega: FloatArray, tmp: FloatArray) -> None:
        """Evaluate Kanayama's or the linear cascaded law: (v, omega) from e, E = exp(i e_theta).

        w = conj(E) e = -(x_e + i y_e); cos theta_e = Re E, sin theta_e = -Im E.
        """
        re, im = np.real, np.imag
        mul, add = np.multiply, np.add
        np.conjugate(big_e, out=w)
        mul(w, e, out=w)
        if kanayama:
            # v = v_r cos theta_e + k_x x_e = v_r Re E - k_x Re w
            mul(re(big_e), v_r, out=v)
            mul(re(w), -g1, out=tmp)
            add(v, tmp, out=v)
            # omega = omega_r + v_r (k_y y_e + k_theta sin theta_e)
            #       = omega_r - v_r k_y Im w - v_r k_theta Im E
            mul(im(w), -v_r * g2, out=omega)
            mul(im(big_e), -v_r * g3, out=tmp)
            add(omega, tmp, out=omega)
            add(omega, omega_r, out=omega)
            return
        # theta_e = wrap(-e_theta) = -atan2(Im E, Re E), with -pi mapped to pi.
        np.arctan2(im(big_e), re(big_e), out=tmp)
        np.negative(tmp, out=tmp)
        tmp[tmp == -math.pi] = math.pi
        # omega = omega_r + c1 theta_e
        mul(tmp, g1, out=omega)
        add(omega, omega_r, out=omega)
        # v = v_r + c2 x_e - c3 omega_r y_e = v_r - c2 Re w + c3 omega_r Im w
        mul(re(w), -g2, out=v)
        mul(im(w), g3 * omega_r, out=tmp)
        add(v, tmp, out=v)
        add(v, v_r, out=v)

    def _cascade(self, minus_k: Any, g: Any, h0: Any, v_r: float, omega_r: float,
                 minus_kmu: Any, v_singular2: float, e: ComplexArray, big_e: ComplexArray,
                 z: ComplexArray, zd: ComplexArray, zc: ComplexArray, u: ComplexArray,
                 w: ComplexArray, vsq: FloatArray,
                 v: FloatArray, ad: FloatArray, phi: FloatArray, omega: FloatArray,
                 tmp: FloatArray, min_d: FloatArray) -> None:
        """Evaluate the cascade law (19)-(23) at one sample: (v, omega), 2 mu, D into min_d.

        minus_k, g, h0: -K, i (omega_r' + omega_r K) and v_r' + K v_r at the sample, scalars
        or (with per-robot gains) arrays.
        """
        re, im = np.real, np.imag
        mul, add, div = np.multiply, np.add, np.divide
        mul(e, minus_k, out=z)
        add(z, v_r, out=z)
        zr, zi = re(z), im(z)
        mul(zr, zr, out=vsq)
        mul(zi, zi, out=tmp)
        add(vsq, tmp, out=vsq)
        np.sqrt(vsq, out=v)
        mul(e, g, out=zd)
        add(zd, h0, out=zd)
        mul(big_e, minus_k, out=u)
        mul(u, v, out=u)
        add(zd, u, out=zd)
        np.conjugate(z, out=zc)
        mul(zd, zc, out=w)
        div(im(w), vsq, out=ad)
        mul(big_e, zc, out=w)
        np.arctan2(im(w), re(w), out=phi)
        if vsq.min() < v_singular2:
            self._singular(vsq < v_singular2, ad, phi, big_e, z)
        mul(phi, minus_kmu, out=omega)
        add(omega, ad, out=omega)
        add(omega, omega_r, out=omega)
        np.minimum(min_d, zr, out=min_d)

    @staticmethod
    def _chord(h: FloatArray, h2: FloatArray, h_max: float, limits: tuple[float, ...],
               q: ComplexArray, tmp: FloatArray) -> None:
        """Write q = s(h) + i c(h), the chord factors of the exact arc."""
        terms = next((m + 1 for m, limit in enumerate(limits) if h_max <= limit), _MAX_TERMS)
        s, c = np.real(q), np.imag(q)
        for coeffs, out in ((_S_COEFFS, s), (_C_COEFFS, c)):
            if terms == 1:
                out.fill(coeffs[0])
                continue
            np.multiply(h2, coeffs[terms - 1], out=tmp)
            for j in range(terms - 2, 0, -1):
                np.add(tmp, coeffs[j], out=tmp)
                np.multiply(tmp, h2, out=tmp)
            np.add(tmp, coeffs[0], out=out)
        np.multiply(c, h, out=c)
        if h_max > SERIES_LIMIT:
            far = np.abs(h) > SERIES_LIMIT
            hf = h[far]
            s[far] = np.sin(hf) / hf
            c[far] = (1.0 - np.cos(hf)) / hf

    @staticmethod
    def _singular(mask: npt.NDArray[np.bool_], ad: FloatArray, phi: FloatArray,
                  big_e: ComplexArray, z: ComplexArray) -> None:
        """At v < V_SINGULAR: alpha' = 0, and 2 mu = wrap(e_theta - atan2(N, D)) as in the law."""
        ad[mask] = 0.0
        zm = z[mask]
        phi[mask] = _wrap(np.angle(big_e[mask]) - np.arctan2(zm.imag, zm.real))

    @staticmethod
    def _reduce(rows: FloatArray, first: int, max_e2: FloatArray,
                last_above: npt.NDArray[np.int64], settle2: float) -> None:
        """Fold a block of ||e||^2 rows (samples first, first+1, ...) into the metrics."""
        peak = rows.max(axis=0)
        np.maximum(max_e2, peak, out=max_e2)  # NaN propagates
        unsettled = ~(peak < settle2)
        if not unsettled.any():
            return
        last_row = ~(rows[-1] < settle2)
        last_above[last_row] = first + len(rows) - 1
        inside = np.flatnonzero(unsettled & ~last_row)
        if inside.size:
            above = ~(rows[:, inside] < settle2)
            # The last row index at or above the threshold, for each of these robots.
            last = len(rows) - 1 - np.argmax(above[::-1], axis=0)
            last_above[inside] = first + last


def simulate_batch(
    reference: Profile | BatchReference,
    gains: LawGains,
    starts: npt.ArrayLike,
    *,
    dt: float | None = None,
    duration: float | None = None,
    dtype: npt.DTypeLike = np.float64,
    settle_threshold: float = 0.05,
    chunk: int = DEFAULT_CHUNK,
    gain_values: npt.ArrayLike | None = None,
    limits: CommandLimits | None = None,
    full_metrics: bool = False,
    fine_threshold: float = 0.01,
) -> BatchResult:
    """Run simulate_sampled's closed loop for N starts at once; return per-state results.

    reference: a Profile (then dt and duration are required and it is sampled here) or a
    BatchReference sampled once and reused. starts: (N, 3) poses (x, y, theta) at t = 0, or
    a single (3,) pose. dtype: float64 or float32, kept throughout. The law is the one the
    gains belong to (Gains: the cascade law; KanayamaGains, LinearCascadeGains: baselines).
    gain_values: per-start gains of that law, shape (N, number of gains), instead of the
    gains' own values. limits: the command limits (None: none). full_metrics: also the
    settling time to fine_threshold, the effort, the peaks and the saturated share.
    """
    real = np.dtype(dtype)
    if real not in _LIMITS:
        raise ValueError(f'dtype must be float64 or float32, got {real}')
    if isinstance(reference, BatchReference):
        if dt is not None and dt != reference.dt:
            raise ValueError(f'dt = {dt} differs from the reference dt = {reference.dt}')
        ref = reference
    else:
        if dt is None or duration is None:
            raise ValueError('a Profile needs dt and duration (or pass a BatchReference)')
        ref = BatchReference.sample(reference, dt=dt, duration=duration)
    poses = np.asarray(starts, dtype=np.float64)
    if poses.ndim == 1:
        poses = poses[np.newaxis, :]
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f'starts must have shape (N, 3) or (3,), got {np.shape(starts)}')
    if not (math.isfinite(settle_threshold) and settle_threshold > 0.0):
        raise ValueError(f'settle_threshold must be finite and > 0, got {settle_threshold}')
    if chunk < 1:
        raise ValueError(f'chunk must be >= 1, got {chunk}')
    count = len(poses)
    values = None
    if gain_values is not None:
        values = np.asarray(gain_values, dtype=np.float64)
        if values.shape != (count, len(gains.values())):
            raise ValueError(f'gain_values must have shape ({count}, {len(gains.values())}), '
                             f'got {values.shape}')
    if full_metrics and not (math.isfinite(fine_threshold) and fine_threshold > 0.0):
        raise ValueError(f'fine_threshold must be finite and > 0, got {fine_threshold}')
    sched = _Schedule.build(ref, gains)
    names: tuple[str, ...] = ('x', 'y', 'theta', 'e_x', 'e_y', 'e_theta', 'mu', 'max_e',
                              'settle_time', 'min_D')
    if full_metrics:
        names += ('settle_time_fine', 'effort', 'peak_v', 'peak_omega', 'saturated')
    fine2 = fine_threshold * fine_threshold if full_metrics else None
    out = {name: np.empty(count, dtype=real) for name in names}
    work = _Chunk(min(chunk, max(count, 1)), real)
    settle2 = settle_threshold * settle_threshold
    with np.errstate(all='ignore'):
        for start in range(0, count, chunk):
            part = poses[start:start + chunk].astype(real)
            part_values = None if values is None else values[start:start + chunk]
            result = work.run(sched, gains, ref.dt, part[:, 0], part[:, 1], part[:, 2],
                              settle2, values=part_values, command_limits=limits, fine2=fine2)
            for name in names:
                out[name][start:start + len(part)] = result[name]
    return BatchResult(dtype=real, steps=ref.steps, t_final=float(ref.t[-1]),
                       settle_threshold=float(settle_threshold), **out)
