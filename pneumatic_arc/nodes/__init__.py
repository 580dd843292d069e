"""The rclpy nodes: the only place that imports rclpy. Each translates messages to core calls."""
