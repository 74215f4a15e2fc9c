"""ROS 2 parameter-file YAML, read as rcl_yaml_param_parser reads it.

A scenario file is handed to every node with `--params-file`, where rcl (not PyYAML) types
its values. So the loader types each scalar with rcl's rules (rcl_yaml_param_parser,
`get_value` in src/parse.c), or a file could mean one thing to `simulate` and another to the
nodes (PyYAML 1.1 reads `1e9` as a string and `010` as 10):

- quoted scalars ('...', "...") are strings;
- `y Y yes Yes YES true True TRUE on On ON` are true, the same with n/no/false/off false;
- an integer is what C's `strtol(text, 0)` reads whole and in range: `12`, `+5`, `0x1F`,
  and `010` (octal, 8); `08` is not, and becomes the double 8.0 below;
- a double is `.nan .NaN .NAN`, `[+-].inf .Inf .INF`, or what C's `strtod` reads whole without
  a range error: `1e9`, `1.0e9`, `.5`, `5.`, `inf`, `nan`, `0x1.8p1`; `1e999` and subnormals
  such as `1e-310` are range errors, and so strings;
- anything else is a string (`null` and `~` too).

Unlike rcl, a key given twice (also through nesting: `a: {b: 1}` beside `a.b: 2`) is an
error naming the key and both lines, not last-one-wins.
"""

from __future__ import annotations

import math
import re
import sys
from typing import Any

import yaml

from .errors import ScenarioError

__all__ = ['Located', 'parse_parameter_yaml', 'ros_scalar']

_TRUE = frozenset('Y y yes Yes YES true True TRUE on On ON'.split())
_FALSE = frozenset('N n no No NO false False FALSE off Off OFF'.split())
_YAML_NAN = frozenset(('.nan', '.NaN', '.NAN'))
_YAML_INF = frozenset(sign + body for sign in ('', '+', '-') for body in ('.inf', '.Inf', '.INF'))
_SPACE = '[ \t\n\v\f\r]*'  # what C's isspace() skips before a number
_INT = re.compile(_SPACE + r'([+-]?)(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)')
_DECIMAL = re.compile(_SPACE + r'[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?')
_HEX = re.compile(_SPACE + r'([+-]?0[xX]([0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)'
                  r'([pP][+-]?[0-9]+)?)')
_INFINITY = re.compile(_SPACE + r'([+-]?)(inf|infinity)', re.IGNORECASE)
_NAN = re.compile(_SPACE + r'[+-]?nan(\([0-9A-Za-z_]*\))?', re.IGNORECASE)
_INT64 = (-(2 ** 63), 2 ** 63 - 1)
_QUOTED = ("'", '"')
# Bounds on a parameter file's shape (see _check_shape): far above any real file.
MAX_DEPTH = 32
MAX_NODES = 50_000


class Located(dict[str, Any]):
    """A mapping read from YAML that remembers the line (1-based) of each key."""

    def __init__(self) -> None:
        super().__init__()
        self.lines: dict[str, int] = {}


def ros_scalar(text: str, style: str | None = None) -> Any:
    """Return a YAML scalar typed as rcl types it: bool, int, float or str.

    style is the scalar's YAML style (PyYAML's ScalarNode.style): quoted scalars are strings.
    """
    if style in _QUOTED:
        return text
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    found = _INT.fullmatch(text)
    if found:
        sign, digits = found.groups()
        if digits[:2] in ('0x', '0X'):
            value = int(digits[2:], 16)
        elif digits.startswith('0'):
            value = int(digits, 8)
        else:
            value = int(digits)
        value = -value if sign == '-' else value
        if _INT64[0] <= value <= _INT64[1]:
            return value  # else strtol's range error: rcl tries a double
    if text in _YAML_NAN:
        return math.nan
    if text in _YAML_INF:
        return -math.inf if text.startswith('-') else math.inf
    number = _strtod(text)
    return text if number is None else number


def _strtod(text: str) -> float | None:
    """Return what C's strtod reads from the whole text, or None (no number, range error)."""
    if _NAN.fullmatch(text):
        return math.nan
    found = _INFINITY.fullmatch(text)
    if found:
        return -math.inf if found.group(1) == '-' else math.inf
    found = _DECIMAL.fullmatch(text)
    if found:
        value = float(text)
        nonzero = any(c in '123456789' for c in found.group(1))
    else:
        found = _HEX.fullmatch(text)
        if not found:
            return None
        try:
            value = float.fromhex(found.group(1))
        except OverflowError:
            return None
        nonzero = any(c not in '0.' for c in found.group(2))
    if math.isinf(value):
        return None  # overflow: ERANGE
    if nonzero and abs(value) < sys.float_info.min:
        return None  # underflow to zero or to a subnormal: ERANGE
    return value


def parse_parameter_yaml(text: str, where: str) -> Any:
    """Parse a parameter file's text into dicts (Located), lists and typed scalars.

    Raises ScenarioError, prefixed with where, for YAML syntax errors, duplicate keys,
    non-scalar keys, keys without a value and lists that hold anything but scalars.
    """
    try:
        _check_shape(text, where)
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        at = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(exc, 'problem', None) or str(exc).replace('\n', ' ')
        raise ScenarioError(f'{where}: not valid YAML{at}: {problem}') from None
    if root is None:
        return None
    return _convert(root, where, '', set(), [0])


def _check_shape(text: str, where: str) -> None:
    """Refuse YAML nested deeper than MAX_DEPTH or with more than MAX_NODES nodes.

    PyYAML's composer recurses once per level (a few hundred levels exhaust Python's stack)
    and builds every node; this pass reads the events only, with libyaml when it is there,
    so a hostile file is refused in a fraction of a second. Raises yaml.YAMLError for bad
    syntax (the caller reports it).
    """
    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
    depth = nodes = 0
    for event in yaml.parse(text, Loader=loader):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                line = event.start_mark.line + 1 if event.start_mark else 0
                raise ScenarioError(f'{where}: line {line}: nested more than {MAX_DEPTH} '
                                    'levels deep; a parameter file is a few levels deep')
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
        if isinstance(event, yaml.NodeEvent):
            nodes += 1
            if nodes > MAX_NODES:
                raise ScenarioError(f'{where}: more than {MAX_NODES} YAML nodes (keys and '
                                    'values); a parameter file holds a few hundred')


def _line(node: Any) -> int:
    return int(node.start_mark.line) + 1


def _shown(key: str) -> str:
    """Return a key path as the user knows it: the parameter name inside ros__parameters."""
    head, marker, name = key.partition('ros__parameters.')
    return name if marker else key


def _convert(node: Any, where: str, key: str, seen: set[int], count: list[int]) -> Any:
    count[0] += 1  # nodes built, aliases expanded: a few aliases can stand for billions
    if count[0] > MAX_NODES:
        raise ScenarioError(f'{where}: more than {MAX_NODES} values once its aliases are '
                            'expanded; a parameter file holds a few hundred')
    if isinstance(node, yaml.ScalarNode):
        if node.style is None and node.value == '':
            what = _shown(key) or 'the file'
            raise ScenarioError(f'{where}: line {_line(node)}: {what} has no value')
        return ros_scalar(node.value, node.style)
    if id(node) in seen:
        raise ScenarioError(
            f'{where}: line {_line(node)}: {_shown(key)} refers to itself (alias)')
    seen = seen | {id(node)}
    if isinstance(node, yaml.SequenceNode):
        items = []
        for item in node.value:
            if not isinstance(item, yaml.ScalarNode):
                raise ScenarioError(
                    f'{where}: line {_line(item)}: {_shown(key)} must be a list of plain values '
                    '(ROS parameters hold no nested lists or mappings in lists)')
            items.append(_convert(item, where, key, seen, count))
        return items
    mapping = Located()
    for key_node, value_node in node.value:
        if not isinstance(key_node, yaml.ScalarNode):
            raise ScenarioError(f'{where}: line {_line(key_node)}: a key must be a plain name')
        name = str(key_node.value)
        line = _line(key_node)
        if name in mapping:
            full = _shown(f'{key}.{name}' if key else name)
            raise ScenarioError(
                f'{where}: duplicate key {full!r} at line {line} (first at line '
                f'{mapping.lines[name]}); give each key once')
        mapping[name] = _convert(value_node, where, f'{key}.{name}' if key else name, seen,
                                 count)
        mapping.lines[name] = line
    return mapping
