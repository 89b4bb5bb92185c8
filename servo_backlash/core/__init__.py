"""Physics and analyses of the servo; never imports rclpy (the core/glue split)."""
