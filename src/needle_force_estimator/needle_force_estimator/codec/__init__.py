"""The estimate messages as bytes: no rclpy, over the bag layer's CDR layouts.

- `estimate_cdr`: the fixed-layout CDR codec of ``VelocityEstimate``, ``FrictionEstimate`` and
  ``CuttingForce``: column-wise for the offline writers, one message at a time for the live
  nodes.

It sits below the cores, the nodes and the offline tools so both the live nodes (``..ros``) and
``process_bag`` (``..offline``) encode through it without one importing the other.
"""
