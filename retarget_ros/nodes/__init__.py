"""Thin rclpy nodes: each translates messages and parameters into calls of the algorithm modules."""
