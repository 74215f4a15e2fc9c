"""The core must not import rclpy or ROS messages: checked on the source and at run time."""

from __future__ import annotations

import ast
from pathlib import Path
import subprocess
import sys

CORE = Path(__file__).resolve().parents[1] / 'unicycle_tracking' / 'core'
FORBIDDEN = ('rclpy', 'rosidl', 'rosbags', 'mcap', 'builtin_interfaces', 'ament_index_python')


def imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
    return names


def test_no_ros_imports_in_core_sources() -> None:
    files = sorted(CORE.glob('*.py'))
    assert len(files) >= 8
    for path in files:
        for name in imported_modules(path):
            top = name.split('.')[0]
            assert not top.startswith(FORBIDDEN) and not top.endswith('_msgs'), \
                f'{path.name} imports {name}'


def test_importing_core_loads_no_ros_module() -> None:
    code = ('import sys, unicycle_tracking.core; '
            'bad = [m for m in sys.modules if m.split(".")[0] in ("rclpy", "rosidl_runtime_py") '
            'or m.split(".")[0].endswith("_msgs")]; print(bad); assert not bad')
    subprocess.run([sys.executable, '-c', code], check=True, cwd=CORE.parents[1])
