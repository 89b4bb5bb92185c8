"""MCAP recording and reading of ROS 2 messages (profile ros2, CDR)."""
