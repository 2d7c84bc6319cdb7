"""What the suite's packages share (the simulator and the estimator; neither imports the other).

- `params`: the parameter schema (`param`, `ParameterConfig`, `ConfigError`, checks).
- `param_files`: ROS 2 parameter files (merging, ``/**`` sections, misspelt names, presets).
- `ros_support`: rclpy plumbing: parameters from the schema, ``--help``, QoS, the spin loop.
- `input_monitor`, `diagnostics`: input accounting by stamps and ``/diagnostics``.
- `ros_types`: message classes and QoS profiles between the ROS graph and bag metadata.
- `ros2_graph`: the ``ros2 param``/``ros2 topic`` commands of the ``ros2`` fallback.
- `robot_geometry`: the robot's joint names and needle pose, as data both packages read.
- `arrays`: the numpy.typing array types (`FloatArray`, `BoolArray`, `IntArray`).
"""
