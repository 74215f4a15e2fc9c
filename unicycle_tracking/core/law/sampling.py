"""The sampled loop's stability limit on k_e·dt and k_mu·dt.

The controller holds (v, omega) over each period dt. Under that zero-order hold the cascade's
mu obeys, to first order in the tracking error, mu[k+1] = (1 − k_mu dt) mu[k], and the position
error e[k+1] = (1 − k_e dt) e[k]. So the sampled loop is stable only while k·dt < 2 for both
gains, exactly so for mu. Past 1 the error changes sign each step: the loop still converges,
but it rings, and the continuous-time bounds of the paper no longer describe it.

Which dt: the scenario's dt is the period of the sampled simulation (simulate, compare, roa)
and of the lockstep loop; in realtime the controller computes on each odometry message (the
kinematic plant publishes at plant_rate) or on a timer at control_rate. `loop_periods` lists
those a scenario implies, and a scenario is judged by the longest.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError

__all__ = ['CAUTION_LIMIT', 'STABILITY_LIMIT', 'SampledStability', 'check_sampled_stability',
           'loop_periods', 'sampled_stability']

STABILITY_LIMIT = 2.0
CAUTION_LIMIT = 1.0


@dataclass(frozen=True)
class SampledStability:
    """The gain-period products k_e·dt and k_mu·dt of one configuration."""

    k_e_dt: float
    k_mu_dt: float

    @property
    def worst(self) -> float:
        """The larger product: the one that decides stability."""
        return max(self.k_e_dt, self.k_mu_dt)

    @property
    def stable(self) -> bool:
        """Whether both products are below the limit 2."""
        return self.worst < STABILITY_LIMIT

    @property
    def caution(self) -> bool:
        """Whether a product is past 1 (stable, but the sampled error rings)."""
        return self.worst > CAUTION_LIMIT

    def describe(self) -> str:
        """One line with both products and the limit they are judged against."""
        return (f'k_e·dt = {self.k_e_dt:.3g} and k_mu·dt = {self.k_mu_dt:.3g} '
                f'(the sampled loop is stable below {STABILITY_LIMIT:g}, '
                f'and rings above {CAUTION_LIMIT:g})')


def sampled_stability(k_e: float, k_mu: float, dt: float) -> SampledStability:
    """Return the products k_e·dt and k_mu·dt of the gains with the control period dt."""
    return SampledStability(k_e * dt, k_mu * dt)


def check_sampled_stability(k_e: float, k_mu: float, dt: float) -> SampledStability:
    """Return the products; raise ConfigError when the sampled loop would be unstable."""
    result = sampled_stability(k_e, k_mu, dt)
    if not result.stable:
        raise ConfigError(
            f'the sampled loop is unstable with these gains at dt = {dt:g} s: '
            f'{result.describe()}; lower the gains or the period')
    return result


def loop_periods(*, dt: float, mode: str, control_trigger: str, control_rate: float,
                 plant_rate: float) -> list[tuple[str, float]]:
    """Return the control periods (what, seconds) at which a scenario's loop runs."""
    periods = [('dt', dt)]
    if mode == 'realtime':
        if control_trigger == 'timer':
            periods.append(('1 / control_rate', 1.0 / control_rate))
        else:
            periods.append(('1 / plant_rate (the odometry rate)', 1.0 / plant_rate))
    return periods
