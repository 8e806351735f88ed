"""The coupling protocol of the live twin as plain state machines, without ROS."""
