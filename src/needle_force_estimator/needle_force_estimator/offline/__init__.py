"""The estimator over recorded data (no rclpy): process_bag's workflow and its paths.

- `workflow`: what ``process_bag`` runs: a `ProcessRequest` in, the path and velocity decided
  once (`ProcessPath`, `Velocity`), a `ProcessResult` out; batches on Dask.
- `whole_bag`: the stages' configs (`load_configs`; the stages' table is
  `..core.pipeline.STAGES`) and the whole-recording estimate.
- `whole_process`: the whole-recording path (any bag; the CSV).
- `process`: the chunk-streamed path (one MCAP file, bounded memory), over `stream` and
  `zero_lag_stream` (causal, zero-lag windows, ``detected`` entry).
- `batch`: many bags in parallel on Dask (process_bag, identify).
- `evaluation`: estimates scored against the simulator's truth (the demo's table).
"""
