"""Simulated 5-DOF needle-insertion robot in soft tissue (pure-Python core + the robot_sim node).

Modules: :mod:`kinematics` (RCM forward kinematics), :mod:`tissue` (distributed LuGre friction,
tissue motion, puncture, cutting, relaxation), :mod:`robot` (joint servos, encoders, F/T sensor),
:mod:`profiles` (insertion profiles), :mod:`simulator` (configuration and the 1 kHz step),
:mod:`sim_node` (the ROS node, on ``needle_common.ros_support``'s rclpy helpers).
Import the modules themselves: the package import stays light.
"""
