"""The layout of `tracking/state` rows: which value sits at which index, without ROS."""

from __future__ import annotations

__all__ = ['STATE_FIELDS', 'state_fields']

# tracking/state (std_msgs/Float64MultiArray): data[i] is STATE_FIELDS[i]; the layout's one
# dimension carries these names, comma-separated, as its label.
STATE_FIELDS = (
    't', 'e_x', 'e_y', 'e_theta', 'mu', 'alpha', 'D', 'N', 'v', 'omega', 'alpha_dot',
    'e_norm', 's_margin', 'mu_margin', 'level', 'saturated', 'dropped')


def state_fields(label: str) -> tuple[str, ...]:
    """Return the field names a row's layout label lists, or STATE_FIELDS without a list.

    A recorded row names its own fields (the label of its one dimension), so a bag written
    by an older or newer controller is read by name; a row without a comma-separated label
    is taken to be in today's STATE_FIELDS order.
    """
    return tuple(label.split(',')) if ',' in label else STATE_FIELDS
