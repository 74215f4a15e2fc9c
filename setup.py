"""Build script for the unicycle_tracking ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'unicycle_tracking'
RUNTIME_REQUIREMENTS = ['numpy>=1.26', 'scipy>=1.11', 'pyyaml>=6.0', 'rosbags>=0.11.9',
                        'mcap>=1.6', 'matplotlib>=3.8', 'tqdm>=4.66']

# Each ROS executable is installed to lib/<package> (see setup.cfg), where `ros2 run` looks.
NODES = {
    'reference_generator': 'unicycle_tracking.nodes.reference_generator:main',
    'kinematic_plant': 'unicycle_tracking.nodes.kinematic_plant:main',
    'tracking_controller': 'unicycle_tracking.nodes.tracking_controller:main',
    'recorder': 'unicycle_tracking.nodes.recorder:main',
    'diff_drive_base': 'unicycle_tracking.nodes.diff_drive_base:main',
}

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config',
         glob('config/*.yaml') + glob('config/*.csv') + glob('config/*.xml')),
    ],
    # What the ROS-free commands (simulate, bounds, inspect, bag repair, plots) need, so that
    # `pip install .` without ROS gives working tools; the pins are in requirements.txt. ROS
    # itself (rclpy, the message packages) comes from the ROS install or requirements-ros.txt.
    install_requires=['setuptools', *RUNTIME_REQUIREMENTS],
    # `--scheduler` of roa, compare and tune runs their chunks on Dask (docs/scaling.md).
    extras_require={'distributed': ['dask==2026.8.0', 'distributed==2026.8.0']},
    zip_safe=True,
    maintainer='unicycle_tracking maintainers',
    maintainer_email='maintainers@unicycle-tracking.invalid',
    description='Exponential trajectory tracking (Petrov & Kralov 2025) for ROS 2 Jazzy.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'unicycle-tracking = unicycle_tracking.cli:main',
            *(f'{name} = {target}' for name, target in NODES.items()),
        ],
    },
)
