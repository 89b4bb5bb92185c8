"""Starting the package's nodes as child processes, each run in a ROS_DOMAIN_ID of its own."""
