"""Message conventions and conversions, MCAP recording, replay and reading (no rclpy at import)."""
