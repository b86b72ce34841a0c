"""Command-line tools of bpo_ros (console entry points; no ROS needed)."""
