"""ROS-free simulation: emulated motor drivers and sensors (and, later, the vehicle physics)."""
