"""balance_ros: push-aware standing balance for humanoid robots (ROS 2 Jazzy)."""
