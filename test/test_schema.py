"""The parameter schema is the one source: of the core's imports, of the nodes, of the docs."""

from __future__ import annotations

import ast
from dataclasses import fields
import difflib
from functools import cache
import importlib.util
from pathlib import Path
import re
from types import ModuleType

import pytest

from unicycle_tracking.core.law.registry import LAWS
from unicycle_tracking.core.params.config import RecorderConfig, node_parameters
from unicycle_tracking.core.params.schema import (
    ENVELOPE_PARAMETERS, GAIN_PARAMETERS, GROUPS, NODE_NAMES, PARAMETERS, PROFILE_PARAMETERS)

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / 'unicycle_tracking' / 'core'
NODES = ROOT / 'unicycle_tracking' / 'nodes'
# The one parameter a node declares that the schema leaves out: a file cannot set it.
NOT_IN_SCHEMA = {'recorder': {'bag_path'}}


def module_name(path: Path) -> str:
    """Return a core module's dotted name below core: `reference.terms`, `config`.

    A package's __init__ is the package itself (`reference`).
    """
    parts = list(path.relative_to(CORE).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def core_imports(path: Path, modules: set[str]) -> tuple[set[str], set[str]]:
    """Return the core modules a core module imports: (at the top, anywhere).

    `from .x import y`, `from ..x import y` inside a subpackage and
    `from unicycle_tracking.core.x import y` all count; `anywhere` includes imports inside
    functions, which hide a cycle from import time but not from a reader. `from .pkg import
    mod` names the module pkg.mod when there is one.
    """
    tree = ast.parse(path.read_text(encoding='utf-8'))
    package = module_name(path).split('.') if path.stem == '__init__' else \
        module_name(path).split('.')[:-1]
    package = [p for p in package if p]
    top_level = {id(node) for node in tree.body}
    top: set[str] = set()
    anywhere: set[str] = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level >= 1:
            if node.level - 1 > len(package):
                continue  # above core: ros/, bag/, ...
            base = package[:len(package) - (node.level - 1)]
            target = [*base, *(node.module.split('.') if node.module else [])]
        elif (node.module or '').startswith('unicycle_tracking.core.'):
            target = (node.module or '').removeprefix('unicycle_tracking.core.').split('.')
        else:
            continue
        found: set[str] = set()
        for alias in node.names:
            name = '.'.join([*target, alias.name])
            if name in modules:
                found.add(name)
            elif '.'.join(target) in modules:
                found.add('.'.join(target))
        anywhere |= found
        if id(node) in top_level:
            top |= found
    return top, anywhere


def core_graph() -> dict[str, tuple[set[str], set[str]]]:
    paths = [path for path in sorted(CORE.rglob('*.py')) if path != CORE / '__init__.py']
    modules = {module_name(path) for path in paths}
    return {module_name(path): core_imports(path, modules) for path in paths}


def test_core_imports_form_no_cycle() -> None:
    graph = {module: anywhere - {module} for module, (_, anywhere) in core_graph().items()}
    assert set().union(*graph.values()) <= set(graph)
    assert {'reference.terms', 'params.config', 'params.schema'} <= set(graph)  # walked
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
    config_top, config_any = graph['params.config']
    assert 'params.schema' in config_top and 'params.scenario' not in config_any
    assert config_any == config_top, 'core/params/config.py imports inside a function'
    scenario_top, scenario_any = graph['params.scenario']
    assert {'params.schema', 'params.config'} <= scenario_top and scenario_any == scenario_top
    schema_top, schema_any = graph['params.schema']
    assert schema_any == schema_top
    assert not schema_top & {'params.config', 'params.scenario', 'paramfile'}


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


def test_every_parameter_is_read_by_a_node_and_every_node_reads_the_schema() -> None:
    table = node_parameters()
    assert set(table) == set(NODE_NAMES)
    for node, names in table.items():
        assert len(set(names)) == len(names), node
        assert set(names) - set(PARAMETERS) == NOT_IN_SCHEMA.get(node, set()), node
    read = set().union(*map(set, table.values()))
    assert [name for name in PARAMETERS if name not in read] == []
    assert set(table['recorder']) == {item.name for item in fields(RecorderConfig)}


def _declared_by_hand(path: Path) -> list[str]:
    """Return the names a node module passes to declare_parameter itself, in order."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr == 'declare_parameter':
            first = node.args[0]
            assert isinstance(first, ast.Constant), f'{path.name}: declare_parameter({first})'
            names.append(first.value)
    return names


def test_nodes_declare_their_parameters_from_the_schema() -> None:
    """Each node's parameter set is its entry of node_parameters (built from the schema)."""
    pytest.importorskip('rclpy')
    from unicycle_tracking.nodes.diff_drive_base import DiffDriveBase
    from unicycle_tracking.nodes.kinematic_plant import KinematicPlant
    from unicycle_tracking.nodes.reference_generator import ReferenceGenerator
    from unicycle_tracking.nodes.tracking_controller import TrackingController

    table = node_parameters()
    for name, node in (('reference_generator', ReferenceGenerator),
                       ('kinematic_plant', KinematicPlant),
                       ('tracking_controller', TrackingController),
                       ('diff_drive_base', DiffDriveBase)):
        assert node.PARAMETERS == table[name], name
        text = (NODES / f'{name}.py').read_text(encoding='utf-8')
        assert f"PARAMETERS = node_parameters()['{name}']" in text, name
        assert f"super().__init__('{name}'" in text, name
        assert _declared_by_hand(NODES / f'{name}.py') == [], name
    # The recorder declares its own (bag_path is not in the schema), and exactly its entry.
    assert sorted(_declared_by_hand(NODES / 'recorder.py')) == sorted(table['recorder'])
    assert {path.stem for path in NODES.glob('*.py')} - {'__init__'} == set(NODE_NAMES)


@cache
def _param_tables() -> ModuleType:
    """Return tools/param_tables.py as a module (tools/ is not a package)."""
    path = ROOT / 'tools' / 'param_tables.py'
    spec = importlib.util.spec_from_file_location('param_tables', path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_tables_are_the_schema() -> None:
    tables = _param_tables()
    text = tables.README.read_text(encoding='utf-8')
    start, end = text.find(tables.BEGIN), text.find(tables.END)
    assert 0 <= start < end, 'config/README.md lost its generated-tables markers'
    found = text[start:end + len(tables.END)]
    wanted = tables.tables()
    if found != wanted:
        diff = '\n'.join(difflib.unified_diff(
            found.splitlines(), wanted.splitlines(), 'config/README.md', 'core/params/schema.py',
            lineterm='', n=0))
        pytest.fail("the parameter tables in config/README.md are not the schema's: "
                    f'regenerate them with `python tools/param_tables.py`\n{diff}')
    for name in PARAMETERS:  # every key has its row, under its own name
        assert re.search(rf'^\| `{re.escape(name)}` \|', found, re.MULTILINE), name


def test_the_generator_rewrites_only_the_tables() -> None:
    tables = _param_tables()
    stale = f'# prose\n\n{tables.BEGIN}\n| old |\n{tables.END}\n\nmore prose\n'
    assert tables.updated(stale) == f'# prose\n\n{tables.tables()}\n\nmore prose\n'
    with pytest.raises(ValueError, match='no .* block'):
        tables.updated('# no markers\n')
    assert tables.main(['--check']) == 0
