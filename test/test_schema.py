"""The parameter schema is the one source of parameter knowledge, below the rest of the core."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from unicycle_tracking.core.laws import LAWS
from unicycle_tracking.core.schema import (
    ENVELOPE_PARAMETERS, GAIN_PARAMETERS, GROUPS, PARAMETERS, PROFILE_PARAMETERS)

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / 'unicycle_tracking' / 'core'


def core_imports(path: Path) -> tuple[set[str], set[str]]:
    """Return the core modules a core module imports: (at the top, anywhere).

    `from .x import y` and `from unicycle_tracking.core.x import y` both count; `anywhere`
    includes imports inside functions, which hide a cycle from import time but not from a
    reader.
    """
    tree = ast.parse(path.read_text(encoding='utf-8'))
    top_level = {id(node) for node in tree.body}
    top: set[str] = set()
    anywhere: set[str] = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level == 1:
            names = [node.module] if node.module else [alias.name for alias in node.names]
        elif node.level == 0 and (node.module or '').startswith('unicycle_tracking.core.'):
            names = [(node.module or '').removeprefix('unicycle_tracking.core.')]
        else:
            continue
        modules = {name.split('.')[0] for name in names}
        anywhere |= modules
        if id(node) in top_level:
            top |= modules
    return top, anywhere


def core_graph() -> dict[str, tuple[set[str], set[str]]]:
    return {path.stem: core_imports(path) for path in sorted(CORE.glob('*.py'))
            if path.stem != '__init__'}


def test_core_imports_form_no_cycle() -> None:
    graph = {module: anywhere for module, (_, anywhere) in core_graph().items()}
    assert set().union(*graph.values()) <= set(graph)
    done: set[str] = set()

    def visit(module: str, path: list[str]) -> None:
        if module in path:
            cycle = path[path.index(module):] + [module]
            pytest.fail('core imports in a circle: ' + ' -> '.join(cycle))
        if module in done:
            return
        for imported in sorted(graph[module]):
            visit(imported, [*path, module])
        done.add(module)

    for module in graph:
        visit(module, [])


def test_config_builds_on_the_schema_and_scenario_on_both() -> None:
    graph = core_graph()
    config_top, config_any = graph['config']
    assert 'schema' in config_top and 'scenario' not in config_any
    assert config_any == config_top, 'core/config.py imports inside a function'
    scenario_top, scenario_any = graph['scenario']
    assert {'schema', 'config'} <= scenario_top and scenario_any == scenario_top
    schema_top, schema_any = graph['schema']
    assert schema_any == schema_top and not schema_top & {'config', 'scenario', 'paramfile'}


def test_groups_hold_every_parameter_once_in_schema_order() -> None:
    names = [name for group in GROUPS.values() for name in group]
    assert names == list(PARAMETERS) and all(GROUPS.values())
    assert all(name == spec.name for name, spec in PARAMETERS.items())
    assert GAIN_PARAMETERS == tuple(name for name in PARAMETERS if name.startswith('gains.'))
    assert GAIN_PARAMETERS == tuple(f'gains.{gain}' for spec in LAWS.values()
                                    for gain in spec.gain_names)
    assert ENVELOPE_PARAMETERS == tuple(n for n in PARAMETERS if n.startswith('envelope.'))
    assert PROFILE_PARAMETERS == ('scenario', 'dt', 'duration', *(
        name for name in PARAMETERS if name.startswith('profile.')))
