"""ROS-free core: vehicle description, kinematics, references, PID, CAN codec, metrics.

Nothing under this package imports rclpy; ``test/core/test_ros_free.py`` keeps it that way.
"""
