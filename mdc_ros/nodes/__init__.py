"""Thin rclpy nodes of the MDC runtime: module, physics, monitor, and the goal/echo CLIs."""
