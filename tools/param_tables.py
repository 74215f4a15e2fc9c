"""Write config/README.md's parameter tables from the parameter schema (core/params/schema.py).

    python tools/param_tables.py            # rewrite the tables in config/README.md
    python tools/param_tables.py --check    # exit 1 if they are not what the schema says

The tables sit between the BEGIN and END markers; the rest of the README is prose. One table
per group of the schema (core.params.schema.GROUPS), one row per parameter: its type, default, the
values it takes, whether a running node lets `ros2 param set` change it, the nodes that read
it (core.params.config.node_parameters) and its description. test/test_schema.py checks that the
README holds exactly these tables. Imports no ROS.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's package, not an installed one

from unicycle_tracking.core.params.config import node_parameters  # noqa: E402
from unicycle_tracking.core.params.schema import GROUPS, PARAMETERS, ParamSpec  # noqa: E402

__all__ = ['BEGIN', 'END', 'README', 'main', 'tables', 'updated']

README = ROOT / 'config' / 'README.md'
BEGIN = ('<!-- BEGIN parameter tables: generated from core/params/schema.py by '
         'tools/param_tables.py; do not edit by hand -->')
END = '<!-- END parameter tables -->'
# The nodes by the short names of the "read by" column.
SHORT = {'reference_generator': 'generator', 'kinematic_plant': 'plant',
         'tracking_controller': 'controller', 'diff_drive_base': 'base',
         'recorder': 'recorder'}
HEADER = ('| key | type | default | values | set at run time | read by | meaning |\n'
          '|---|---|---|---|---|---|---|')


def _cell(text: str) -> str:
    """Return text as a table cell: a | would end the cell."""
    return text.replace('|', '\\|')


def _number(value: float, integer: bool = False) -> str:
    """Return a range bound as it reads best: 1e6, not 1e+06; pi as π; integers whole."""
    if math.isinf(value):
        return 'inf' if value > 0 else '-inf'
    if integer:
        return str(int(value))
    if abs(value) == math.pi:
        return '-π' if value < 0 else 'π'
    text = f'{value:g}'
    if float(text) != value:
        text = repr(value)
    mantissa, e, exponent = text.partition('e')
    return f'{mantissa}e{int(exponent)}' if e else text


def _default(spec: ParamSpec) -> str:
    value: Any = spec.default
    if value is None:
        return 'unset'
    if isinstance(value, bool):
        text = 'true' if value else 'false'
    elif isinstance(value, float):
        text = 'inf' if math.isinf(value) else repr(value)
    elif isinstance(value, list):
        text = '[' + ', '.join(repr(item) for item in value) + ']'
    elif isinstance(value, str):
        text = value or "''"
    else:
        text = str(value)
    return f'`{text}`'


def _values(spec: ParamSpec) -> str:
    """Return the values a parameter takes: its range (per item, for arrays) or choices."""
    if spec.choices:
        return ', '.join(f'`{choice}`' for choice in spec.choices)
    if spec.file_name:
        return 'a plain file name'
    if spec.type not in ('double', 'integer', 'double_array'):
        return ''
    low, high = spec.low, spec.high
    whole = spec.type == 'integer'
    if math.isfinite(low) and math.isfinite(high):
        text = f'[{_number(low, whole)}, {_number(high, whole)}]'
    elif math.isfinite(low):
        text = f'[{_number(low)}, inf]' if spec.unlimited else f'≥ {_number(low, whole)}'
    elif math.isfinite(high):
        text = f'≤ {_number(high, whole)}'
    else:
        text = 'finite' if spec.type != 'integer' else ''
    if spec.type == 'double_array':
        return f'non-empty, each {text}'
    return text


def _row(spec: ParamSpec, readers: dict[str, tuple[str, ...]]) -> str:
    nodes = ', '.join(SHORT[node] for node, names in readers.items() if spec.name in names)
    cells = (f'`{spec.name}`', spec.type, _default(spec), _values(spec),
             '' if spec.read_only else 'yes', nodes, spec.description)
    return '| ' + ' | '.join(_cell(cell) for cell in cells) + ' |'


def tables() -> str:
    """Return the parameter tables, markers included, as the README holds them."""
    readers = node_parameters()
    parts = [BEGIN, '']
    for title, names in GROUPS.items():
        parts += [f'### {title}', '', HEADER]
        parts += [_row(PARAMETERS[name], readers) for name in names]
        parts.append('')
    parts.append(END)
    return '\n'.join(parts)


def updated(text: str) -> str:
    """Return the README text with its tables (between the markers) replaced by tables()."""
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f'{README.relative_to(ROOT)}: no {BEGIN!r} ... {END!r} block')
    return text[:start] + tables() + text[end + len(END):]


def main(argv: list[str] | None = None) -> int:
    """Rewrite the README's tables, or with --check report whether they are up to date."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='change nothing; exit 1 if the tables differ from the schema')
    args = parser.parse_args(argv)
    text = README.read_text(encoding='utf-8')
    new = updated(text)
    name = README.relative_to(ROOT)
    if args.check:
        if new != text:
            print(f'{name}: the parameter tables differ from core/params/schema.py; run '
                  'python tools/param_tables.py', file=sys.stderr)
            return 1
        return 0
    if new != text:
        README.write_text(new, encoding='utf-8')
        print(f'{name}: parameter tables rewritten')
    return 0


if __name__ == '__main__':
    sys.exit(main())
