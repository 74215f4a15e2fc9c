"""The core, the bag tools and the analysis import no ROS: checked on the source and at run time.

`core/` imports neither ROS nor the bag libraries; `bag/` and `analysis/` may use rosbags and
mcap (pure pip packages) but no rclpy, no message package and none of our ROS layer (`ros/`,
`nodes/`, `run/`), so a laptop without ROS inspects a bag. The exceptions are
`analysis/reproduce/stack.py` and `analysis/compare.py` (`--stack`), which run the node stack
through `run/` (lazily, when asked to).
test_without_ros.py runs the commands with every ROS module import-blocked.
"""

from __future__ import annotations

import ast
from pathlib import Path
import re
import subprocess
import sys

from helpers.rosnames import is_ros

PACKAGE = Path(__file__).resolve().parents[1] / 'unicycle_tracking'
BAG_LIBRARIES = ('rosbags', 'mcap')
# Subpackages a ROS-free module may import (relative imports), per subpackage.
ROS_FREE = {'core': {'core'}, 'bag': {'bag'}, 'analysis': {'core', 'bag', 'analysis'}}
# (module, subpackage): the imports that need ROS on purpose.
NEEDS_ROS = {('analysis/reproduce/stack.py', 'run'), ('analysis/compare.py', 'run')}
# The third-party packages these modules may import: import name -> distribution name. They
# are setup.py's RUNTIME_REQUIREMENTS, pinned in requirements.txt.
THIRD_PARTY = {'numpy': 'numpy', 'scipy': 'scipy', 'yaml': 'pyyaml', 'rosbags': 'rosbags',
               'mcap': 'mcap', 'matplotlib': 'matplotlib', 'tqdm': 'tqdm'}
# Optional extras (setup.py's extras_require): import name -> (extra, the one module that
# may import it, lazily). test_backend.py checks that a default run never does.
OPTIONAL = {'distributed': ('distributed', 'analysis/backend.py')}


def imports(source: str, module: str) -> tuple[set[str], set[str]]:
    """Return (absolute module names, our subpackages reached by relative imports).

    Every import counts, also one inside a function; module is the dotted name of the
    source's module (`unicycle_tracking.analysis.reader`).
    """
    absolute: set[str] = set()
    ours: set[str] = set()
    module_parts = module.split('.')
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            absolute.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            absolute.add(node.module)
        elif isinstance(node, ast.ImportFrom):
            base = list(module_parts[:len(module_parts) - node.level])
            target = base + (node.module.split('.') if node.module else [])
            if len(target) >= 2:
                ours.add(target[1])
            else:  # `from .. import x`: x are subpackages
                ours.update(alias.name for alias in node.names)
    return absolute, ours


def test_no_ros_imports_in_core_bag_and_analysis_sources() -> None:
    checked = 0
    for sub, allowed in ROS_FREE.items():
        for path in sorted((PACKAGE / sub).rglob('*.py')):
            checked += 1
            rel = path.relative_to(PACKAGE).as_posix()
            module = '.'.join(path.relative_to(PACKAGE.parent).with_suffix('').parts)
            absolute, ours = imports(path.read_text(), module)
            for name in absolute:
                assert not is_ros(name), f'{rel} imports {name}'
                if sub == 'core':
                    assert not name.startswith(BAG_LIBRARIES), f'{rel} imports {name}'
                top = name.split('.')[0]
                if top in OPTIONAL:
                    assert OPTIONAL[top][1] == rel, f'{rel} imports the optional {name}'
                    continue
                assert top in sys.stdlib_module_names or top in THIRD_PARTY \
                    or top == 'unicycle_tracking', \
                    f'{rel} imports {name}, which setup.py does not require'
            for target in ours - allowed:
                assert (rel, target) in NEEDS_ROS, f'{rel} imports our {target}/'
    assert checked >= 20


def test_the_static_check_sees_lazy_and_relative_imports() -> None:
    # A function-level import of ros.conversions counts as much as one at the top.
    source = ('import numpy\nfrom . import reader\nfrom .. import bag\n\n\ndef f():\n'
              '    from ..ros.conversions import STATE_FIELDS\n    import rclpy\n')
    absolute, ours = imports(source, 'unicycle_tracking.analysis.reader')
    assert absolute == {'numpy', 'rclpy'}
    assert ours == {'analysis', 'bag', 'ros'}
    assert is_ros('rclpy.node') and is_ros('nav_msgs.msg') and is_ros('lifecycle_msgs.srv')
    assert not is_ros('rosbags.highlevel') and not is_ros('mcap.reader')


def test_importing_core_bag_and_analysis_loads_no_ros_module() -> None:
    code = ('import sys; import unicycle_tracking.core, unicycle_tracking.bag, '
            'unicycle_tracking.analysis.inspection, unicycle_tracking.analysis.plots, '
            'unicycle_tracking.analysis.report, unicycle_tracking.analysis.reproduce, '
            'unicycle_tracking.cli; '
            'bad = [m for m in sys.modules if m.split(".")[0] in ("rclpy", "rosidl_runtime_py") '
            'or m.split(".")[0].endswith("_msgs")]; print(bad); assert not bad')
    subprocess.run([sys.executable, '-c', code], check=True, cwd=PACKAGE.parent)


def test_pip_install_brings_what_the_ros_free_modules_import() -> None:
    tree = ast.parse((PACKAGE.parent / 'setup.py').read_text())
    (required,) = [ast.literal_eval(node.value) for node in ast.walk(tree)
                   if isinstance(node, ast.Assign)
                   and getattr(node.targets[0], 'id', '') == 'RUNTIME_REQUIREMENTS']
    names = {re.split('[<>=]', r)[0].lower() for r in required}
    assert names == set(THIRD_PARTY.values())
    pinned = {re.split('[<>=]', line)[0].strip().lower() for line in
              (PACKAGE.parent / 'requirements.txt').read_text().splitlines()
              if line.strip() and not line.startswith('#')}
    assert names <= pinned
    (extras,) = [ast.literal_eval(kw.value) for node in ast.walk(tree)
                 if isinstance(node, ast.Call) for kw in node.keywords
                 if kw.arg == 'extras_require']
    test_pins = (PACKAGE.parent / 'requirements-test.txt').read_text().splitlines()
    for name, (extra, _) in OPTIONAL.items():
        pins = [r for r in extras[extra] if re.split('[<>=]', r)[0].lower() == name]
        assert pins and all(pin in test_pins for pin in extras[extra])  # the suite tests them
