"""ROS 2 nodes: one module each, each with main(args=None)."""
