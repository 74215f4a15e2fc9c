"""Which module names belong to ROS: rclpy, the rcl/rmw/rosidl layers, message packages.

Self-contained (no imports): test_without_ros.py runs this file's source in a child, ahead
of its import blocker.
"""

ROS_PREFIXES = ('rclpy', 'rcl_', 'rcl', 'rmw', 'rosidl', 'rpyutils', 'rcutils', 'rcpputils',
                'builtin_interfaces', 'ament_', 'launch', 'tracetools', 'ros_', 'ros2')
# Pure pip packages a ROS-free module may use, although their names start like ROS's.
NOT_ROS = ('rosbags',)


def is_ros(name: str) -> bool:
    """Whether the module `name` (dotted) is part of ROS."""
    top = name.split('.')[0]
    if top in NOT_ROS:
        return False
    return top.startswith(ROS_PREFIXES) or top.endswith(('_msgs', '_srvs', '_interfaces'))
