"""PyBullet Kuka IIWA block-world simulator: the library (no rclpy) and the kuka_sim node."""
