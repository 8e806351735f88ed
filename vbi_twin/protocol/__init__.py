"""The twin's protocol state machines, ROS-free: fed decoded messages, they say what to send."""
