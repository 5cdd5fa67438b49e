"""The closed loop: in-process engine, round analysis, multi-process launcher (no rclpy)."""
