"""The bag layer: rosbag2 bags (MCAP, sqlite3) without rclpy, one module per job.

- `errors`: the layer's `BagError`.
- `definitions`: the Jazzy + needle_msgs typestore, ros2msg definitions, RIHS01 type hashes.
- `messages`: building and serializing messages offline.
- `qos`: QoS profiles as rosbag2 stores them.
- `metadata`: ``metadata.yaml`` (layout version 9).
- `writer`: `BagWriter` (MCAP storage, as ``ros2 bag record``).
- `repair`: a bag whose recorder was killed.
- `reader`: `BagReader` (MCAP or sqlite3, metadata v4-v9).
- `parsers`: fast CDR parsers (one joint of a JointState, a WrenchStamped).
- `mcap_chunks`: an indexed MCAP file chunk by chunk, and a writer over mcap's public records.
- `columns`: JointState / WrenchStamped columns decoded from a chunk with numpy.

`needle_force_estimator.bagio` re-exports the public API, so ``from needle_force_estimator
import bagio`` keeps working.
"""
