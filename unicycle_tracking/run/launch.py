"""Finding and starting the package's executables the way `ros2 run` does.

`ros2 run PKG EXE` looks up PKG's prefix in the ament index (the first prefix on
AMENT_PREFIX_PATH holding share/ament_index/resource_index/packages/PKG) and runs
PREFIX/lib/PKG/EXE. `node_command` gives that command, or `ros2 run ...` when the ros2 CLI
is on PATH, so that a user can rerun any node by hand.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil

__all__ = ['PACKAGE', 'LauncherError', 'find_executable', 'node_command', 'package_prefix']

PACKAGE = 'unicycle_tracking'


class LauncherError(RuntimeError):
    """The package or one of its executables cannot be found."""


def package_prefix(package: str = PACKAGE) -> Path:
    """Return the install prefix of `package` from the ament index on AMENT_PREFIX_PATH."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        return Path(get_package_prefix(package))
    except (PackageNotFoundError, LookupError):
        raise LauncherError(
            f'package {package!r} is not in the ament index (AMENT_PREFIX_PATH); build it '
            'with colcon and source install/setup.sh (make run does both)') from None


def find_executable(name: str, package: str = PACKAGE) -> Path:
    """Return PREFIX/lib/PACKAGE/NAME, as `ros2 run` resolves it."""
    path = package_prefix(package) / 'lib' / package / name
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise LauncherError(f'{package} has no executable {name!r} (looked for {path})')
    return path


def node_command(name: str, ros_args: list[str], *, use_ros2_cli: bool | None = None
                 ) -> tuple[str, list[str]]:
    """Return (launcher, argv) to start executable `name` with `--ros-args` ros_args."""
    ros2 = shutil.which('ros2') if use_ros2_cli is not False else None
    if ros2:
        return 'ros2 run', [ros2, 'run', PACKAGE, name, '--ros-args', *ros_args]
    return 'ament index', [str(find_executable(name)), '--ros-args', *ros_args]
