"""Run-time parameter updates of the nodes: validated here, applied by the node after.

A node validates an update in its set-parameters callback, before rclpy stores the values
(a refusal is the reason; None accepts the whole update), and applies it in its post-set
callback, once they are stored: the split of ros2/demos' parameter callbacks. An update is
a sequence of parameters (anything with a name and a value: rclpy's Parameter, or Setting),
in the order the set call lists them; a value's Python type is its ROS parameter type (a
double is a float, a bool a bool).

tracking_controller: the running law's `gains.*` (doubles; the gains must be valid and, for
the cascade law, their sampled loop stable at the control period; core.law.sampling) and
`odom_timeout` (a double > 0). diff_drive_base: the switches `base.publish_odom` and
`base.publish_ground_truth` (bools).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol, cast

from ..errors import CoreError
from ..law.cascade import Gains
from ..law.registry import LawGains, make_gains
from ..law.sampling import check_sampled_stability
from .schema import GAIN_PARAMETERS

__all__ = ['BASE_SWITCHES', 'ControllerUpdate', 'NamedValue', 'Setting',
           'Update', 'base_switches', 'base_update_refusal', 'controller_update',
           'controller_update_refusal']


class NamedValue(Protocol):
    """A parameter as the set callbacks get it (rclpy.parameter.Parameter is one)."""

    @property
    def name(self) -> str: ...

    @property
    def value(self) -> object: ...


class Setting(NamedTuple):
    """One parameter of an update: its name and its new value."""

    name: str
    value: object


Update = Sequence[NamedValue]

# diff_drive_base's run-time switches: parameter name -> the output it switches.
BASE_SWITCHES: Mapping[str, str] = {'base.publish_odom': 'publish_odom',
                                    'base.publish_ground_truth': 'publish_ground_truth'}


@dataclass(frozen=True)
class ControllerUpdate:
    """What a valid update changes in the controller (None: unchanged)."""

    gains: LawGains | None = None  # the new gains, when they differ from the running ones
    odom_timeout: float | None = None


def controller_update(law: str, current: LawGains, update: Update) -> ControllerUpdate:
    """Return what `update` changes for a controller running `current` gains of `law`.

    Raises CoreError when the merged gains are invalid; the types are not checked here
    (controller_update_refusal does).
    """
    values = {f'gains.{n}': v for n, v in zip(type(current).names, current.values())}
    odom_timeout: float | None = None
    for param in update:
        name, value = param.name, param.value
        if name in values:
            values[name] = cast(float, value)
        elif name == 'odom_timeout':
            odom_timeout = float(cast(float, value))
    gains = make_gains(law, {k.removeprefix('gains.'): v for k, v in values.items()})
    return ControllerUpdate(gains if gains != current else None, odom_timeout)


def controller_update_refusal(law: str, current: LawGains, update: Update, *,
                              period: float) -> str | None:
    """Return why the controller refuses `update`, or None to accept it.

    period: the control period (s) the sampled loop's stability is judged at.
    """
    own = {f'gains.{n}' for n in type(current).names}
    for param in update:
        name, value = param.name, param.value
        if name in own:
            if not isinstance(value, float):
                return f'{name} must be a double'
        elif name in GAIN_PARAMETERS:
            return f'{name} is not a gain of the running law {law}'
        elif name == 'odom_timeout':
            if not (isinstance(value, float) and value > 0):
                return 'odom_timeout must be a double > 0'
    try:
        gains = controller_update(law, current, update).gains
        if isinstance(gains, Gains):
            check_sampled_stability(gains.k_e, gains.k_mu, period)
    except CoreError as exc:
        return str(exc)
    return None


def base_update_refusal(update: Update) -> str | None:
    """Return why diff_drive_base refuses `update`, or None to accept it."""
    for param in update:
        name, value = param.name, param.value
        if name in BASE_SWITCHES and not isinstance(value, bool):
            return f'{name} must be a bool'
    return None


def base_switches(update: Update) -> list[tuple[str, str, bool]]:
    """Return the switches `update` sets: (parameter, output, on), in its order."""
    return [(p.name, BASE_SWITCHES[p.name], bool(p.value)) for p in update
            if p.name in BASE_SWITCHES]
