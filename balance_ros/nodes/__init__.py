"""Thin ROS 2 nodes (rclpy) that wire balance_ros.core to topics, services and parameters."""
