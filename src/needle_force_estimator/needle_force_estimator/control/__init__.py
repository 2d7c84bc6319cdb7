"""Closed-loop control over the estimates: pure (no rclpy), the ROS node lives in `..ros`.

- `insertion`: the Insert action's core -- one goal's stop conditions, its command and when the
  needle came to rest (served by `..ros.insertion_controller_node`).
"""
