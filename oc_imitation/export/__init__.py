"""What leaves oc-imitation for a robot's own software.

The dispatched trajectory as ROS 2 messages (:mod:`.ros2`).
"""

from .ros2 import JointTrajectory, goal_yaml, write_ros2_bag

__all__ = ["JointTrajectory", "goal_yaml", "write_ros2_bag"]
