"""ROS-free core: nothing under this package imports rclpy or message types."""
