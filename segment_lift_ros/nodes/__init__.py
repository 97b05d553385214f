"""One module per executable; each is a thin rclpy adapter around ``core``."""
