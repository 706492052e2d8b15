"""Discriminator-Actor-Critic for ROS 2: the core (no rclpy), bag tools and nodes."""
