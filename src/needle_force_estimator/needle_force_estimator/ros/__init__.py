"""The estimator's ROS 2 layer (rclpy): thin nodes over the cores.

- `conversions`: the only place that touches message fields.
- `live_node`: the estimator node base (input accounting, drops, ``/diagnostics``, summary).
- `observer_node`, `friction_node`, `cutting_node`, `pipeline_node`: the executables' nodes.
- `insertion_controller_node`: the Insert action server over the estimates (`..control`).
"""
