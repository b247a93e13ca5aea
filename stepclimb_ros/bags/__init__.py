"""Bags: recording rosbag2 bags with rosbags, recovering one whose recorder was killed, and the
paper's metrics from a bag. ROS-free: the recorder node (``nodes/recorder_node.py``) hands the
bytes rclpy received to :class:`~stepclimb_ros.bags.recording.BagWriter`."""
