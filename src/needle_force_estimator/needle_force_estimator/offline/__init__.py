"""The estimator over recorded data (no rclpy): process_bag's workflow and its paths.

- `whole_bag`: the stages' configs (`STAGES`, `load_configs`) and the whole-recording path.
- `stream`, `zero_lag_stream`: the chunk-streaming path (causal, zero-lag windows, ``detected``).
- `process`: one bag in, one bag (and CSV) out, streamed or whole.
- `batch`: many bags in parallel on Dask (process_bag, identify).
- `estimate_cdr`: the estimate messages' CDR codec (offline writes, live nodes publish).
- `evaluation`: estimates scored against the simulator's truth (the demo's table).
"""
