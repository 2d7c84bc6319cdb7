"""The bag layer's streaming parts: MCAP chunk reader and writer, fixed-layout CDR columns.

`needle_force_estimator.bagio` keeps the rosbag2 API (reader, writer, repair, metadata); the
modules here serve the offline tools that stream whole recordings: `mcap_chunks` reads an
indexed MCAP file chunk by chunk and writes one over mcap's public record classes, `columns`
decodes the topics' numeric columns from a chunk's bytes with numpy.
"""
