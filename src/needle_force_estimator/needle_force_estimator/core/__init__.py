"""The estimator's cores: pure numpy/scipy (no rclpy), one frozen config dataclass each.

- `observer`: fast/slow high-gain velocity observers (001), per sample and batch.
- `friction_config`, `friction`: the distributed LuGre friction Models I, II, III-A, III-B and
  Karnopp (002): the configuration, and the per-sample and batch estimators.
- `friction_kernels`: the friction equations as plain functions (compiled by `..compiled`).
- `cutting_config`, `cutting`: the cutting force ``F_c = force.z - m a - F_f``, phases and
  punctures (003): the configuration, and the per-sample and batch estimators.
- `cutting_kernel`: the cutting estimator's per-sample recurrence for the batch path.
- `estimate_buffer`: the velocity/friction estimates the cutting stage looks up by stamp.
- `pipeline`: the stages chained as the nodes and process_bag chain them.
"""
