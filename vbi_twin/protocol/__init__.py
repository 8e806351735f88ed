"""The coupling protocol of the twin's nodes as ROS-free state machines."""
