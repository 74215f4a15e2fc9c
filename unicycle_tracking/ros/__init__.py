"""The thin ROS 2 layer: message conversions, parameters and the node runner."""
