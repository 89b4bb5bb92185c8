"""rclpy nodes: thin glue between ROS 2 and the core."""
