"""ROS 2 nodes of bpo_ros: thin adapters between messages and the planning core."""
