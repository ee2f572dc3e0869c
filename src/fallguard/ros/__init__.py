"""ROS 1 integration: the fallguard node (rospy), run from ``ros/launch/fallguard.launch``."""
