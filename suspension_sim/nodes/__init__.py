"""ROS 2 node adapters (the only modules of this package that import rclpy)."""
