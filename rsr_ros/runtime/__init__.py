"""The robot side without rclpy: belief filter, wire formats, mission runtime."""
