"""ROS names of a robot's stack: namespaces, node names resolved in them, status names.

One robot's nodes live in one namespace (`/` for a single robot, `/r1` in a fleet). Topic
and node names given relative (`tracking_controller`, `odom`) resolve in it, as rcl resolves
them; absolute ones (`/clock`, `/diagnostics`) are shared by every robot on the domain.

A diagnostic status names the node that reports it: `tracking_controller: bound monitor` in
the root namespace (diagnostic_updater's `<node>: <task>`), and with the fully qualified node
name in any other, `/r1/tracking_controller: bound monitor`, so that the statuses of several
robots on the one /diagnostics topic can be told apart. `status_owner` reads both back.
"""

from __future__ import annotations

import re

from .errors import ConfigError

__all__ = ['ROOT', 'check_namespace', 'qualified_name', 'resolve_name', 'status_name',
           'status_owner', 'strip_namespace']

ROOT = '/'
# A namespace's tokens: alphanumerics and underscores, not starting with a digit (rcl's rule).
_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def check_namespace(namespace: str, what: str = 'namespace') -> str:
    """Return `namespace` in its absolute form (`r1` -> `/r1`); ConfigError if it is invalid."""
    text = namespace.strip()
    if text in ('', ROOT):
        return ROOT
    tokens = text.strip('/').split('/')
    if text.endswith('/') or '//' in text or not all(_TOKEN.fullmatch(t) for t in tokens):
        raise ConfigError(
            f'{what} {namespace!r} is not a ROS namespace: use /name or /name/name, each name '
            'letters, digits and underscores, not starting with a digit')
    return '/' + '/'.join(tokens)


def resolve_name(namespace: str, name: str) -> str:
    """Return `name` resolved in `namespace`: absolute names stay, relative ones go under it."""
    if name.startswith('/'):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def qualified_name(namespace: str, node: str) -> str:
    """Return the fully qualified node name: `/node`, or `/ns/node`."""
    return resolve_name(namespace, node)


def status_name(namespace: str, node: str, task: str) -> str:
    """Return the diagnostic status name of a node's task (see the module's docstring)."""
    owner = node if namespace == ROOT else qualified_name(namespace, node)
    return f'{owner}: {task}'


def status_owner(name: str) -> tuple[str, str, str]:
    """Return (namespace, node, task) of a status name; ('/', '', name) for a foreign one."""
    owner, sep, task = name.partition(': ')
    if not sep or not owner:
        return ROOT, '', name
    if not owner.startswith('/'):
        return ROOT, owner, task
    namespace, _, node = owner.rpartition('/')
    return namespace or ROOT, node, task


def strip_namespace(name: str, namespace: str) -> str | None:
    """Return a status name without its namespace if it belongs to `namespace`, else None.

    `/r1/tracking_controller: bound monitor` in `/r1` is `tracking_controller: bound monitor`,
    as the same status reads in the root namespace; a foreign status (no `node: ` owner)
    belongs to the root namespace.
    """
    owner_ns, node, task = status_owner(name)
    if owner_ns != namespace:
        return None
    return f'{node}: {task}' if node else name
