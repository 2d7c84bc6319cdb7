"""process_bag's streaming path: one indexed MCAP file, chunk by chunk, in bounded memory.

Each input chunk is copied to the output as it is stored (no decompression or recompression
of the topics that pass through); the chunks that hold joint states or wrenches are also
decompressed and their columns decoded with numpy (`bag.columns`: the insertion joint, with a
spinning needle's friction, ``needle_radius`` > 0, the rotation joint of the same messages too),
fed to the streaming
estimator (`.stream`), and the estimates written as chunks of their own (fixed-layout
CDR rows, `..codec.estimate_cdr`) next to the input chunks of the same time. Memory holds one chunk
and the estimator's window, whatever the recording's length.

Where the input does not allow it (several files, no chunk index, chunks out of time order, a
topic on several channels, an input topic the run replaces, stamps that go back, any message
the fast parsers refuse, the torque channel as evidence: ``torque_memory`` > 0),
`.stream.NotStreamableError` (the streamed path's one error) is
raised before anything is left behind and process_bag takes its whole-recording path
(`.whole_process`, as for ``--csv``), whose values these equal.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..bag import (
    DEFAULT_CHUNK_SIZE,
    BagError,
    BagMetadata,
    FileInfo,
    TopicMetadata,
    message_definition,
    normalize_qos,
    qos_to_yaml,
    type_hash,
)
from ..bag.columns import JointColumns, WrenchColumns, frame_id, locate
from ..bag.mcap_chunks import ChunkError, McapChunks, McapWriter
from ..codec.estimate_cdr import encode_array
from ..core.friction_config import ROTATION_JOINT
from .stream import NotStreamableError, StreamingEstimator
from .tissue_stream import ChoosingStream, RecordingGather
from .whole_bag import (
    TISSUE_CHOICE_KEY,
    Configs,
    causal_line,
    search_tissue,
)

_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
ESTIMATE_QOS = {'reliability': 'reliable', 'depth': 100}
#: zstd level of the chunks process_bag writes (the estimates; input chunks are copied as they
#: are): on velocity/friction rows -3 compresses at 430 MB/s to 1/2.69 and decompresses at
#: 800 MB/s, against 246 MB/s, 1/2.87 and 360 MB/s at level 1 (one run, loaded machine).
ESTIMATE_LEVEL = -3
VELOCITY = 'needle_msgs/msg/VelocityEstimate'
FRICTION = 'needle_msgs/msg/FrictionEstimate'
CUTTING = 'needle_msgs/msg/CuttingForce'


def _information(path: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of a bag directory's metadata.yaml.

    Raises:
        NotStreamableError: No readable metadata.yaml.

    """
    try:
        with open(path / 'metadata.yaml') as handle:
            info = yaml.load(handle, Loader=_LOADER)['rosbag2_bagfile_information']
        if not isinstance(info, dict):
            raise TypeError('not a mapping')
        return info
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise NotStreamableError(f'metadata: {exc}') from None


def mcap_file(path: Path) -> Path:
    """The one MCAP file of a bag directory (or the file itself).

    Raises:
        NotStreamableError: Not a single-file MCAP bag.

    """
    if path.is_file():
        if path.suffix != '.mcap':
            raise NotStreamableError('not an MCAP file')
        return path
    info = _information(path)
    files = list(info.get('relative_file_paths') or [])
    if info.get('storage_identifier') != 'mcap' or len(files) != 1 \
            or info.get('compression_mode'):
        raise NotStreamableError('not one uncompressed-per-message MCAP file')
    return path / files[0]


def listed_topics(path: Path) -> tuple[int, dict[str, str]] | None:
    """(message count, topic -> type) as a bag directory's metadata.yaml lists them, or None.

    A cheap look before the run (the bag reader's open parses far more).
    """
    try:
        info = _information(path) if path.is_dir() else None
        if info is None:
            return None
        topics = {t['topic_metadata']['name']: t['topic_metadata']['type']
                  for t in info.get('topics_with_message_count') or []}
        return int(info['message_count']), topics
    except (NotStreamableError, KeyError, TypeError, ValueError):
        return None


@dataclass
class Totals:
    """What a streaming run did (for process_bag's summary line)."""

    joint_samples: int = 0
    wrench_samples: int = 0
    first_stamp: int | None = None
    last_stamp: int | None = None
    dropped: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=lambda: {
        'read': 0.0, 'estimate': 0.0, 'write': 0.0})


class _Clock:
    def __init__(self, totals: Totals) -> None:
        self._seconds = totals.seconds
        self._t = time.monotonic()

    def lap(self, stage: str) -> None:
        now = time.monotonic()
        self._seconds[stage] += now - self._t
        self._t = now


def _qos(text: str) -> list[dict[str, Any]]:
    try:
        profiles = yaml.load(text, Loader=_LOADER) if text else []
    except yaml.YAMLError:
        return []
    return [normalize_qos(p) for p in profiles or [] if isinstance(p, dict)]


def process(source: Path, output: Path, configs: Configs, *, joint_topic: str,
            wrench_topic: str, namespace: str, progress: Callable[[int, int], None],
            custom_data: dict[str, str] | None = None, zero_lag: bool = False,
            search_progress: Callable[[int, int], None] | None = None) -> Totals:
    """Stream ``source`` into the bag directory ``output`` (which must not exist).

    ``zero_lag``: the zero-lag velocity (:func:`observer.zero_lag`) instead of the causal one.
    ``search_progress(done, total)``: after each candidate of the zero-lag tissue choice.

    Raises:
        NotStreamableError: The input needs the whole-recording path; nothing was written.

    """
    custom_data = {} if custom_data is None else custom_data  # the choice is recorded in it
    if configs.friction.uses_torque:
        # (its scale fit, offline.torque_evidence, runs over the whole recording's friction)
        raise NotStreamableError('the torque channel (torque_memory > 0) takes the whole path')
    searching = configs.friction.chooses_tissue and zero_lag
    try:
        estimator: StreamingEstimator | ChoosingStream | RecordingGather = (
            RecordingGather() if searching
            else ChoosingStream(configs) if configs.friction.chooses_tissue
            else StreamingEstimator(configs, zero_lag=zero_lag))
        chunks = McapChunks(mcap_file(source))
    except (NotStreamableError, ChunkError, OSError) as exc:
        raise NotStreamableError(str(exc)) from None
    partial = output.parent / f'.{output.name}.partial-{os.getpid()}'
    try:
        with chunks:
            if isinstance(estimator, RecordingGather):
                # the tissue choice for the whole recording: a first pass gathers the needle
                # joint and the wrench (nothing written), the search runs its candidates
                # over them, the second pass streams the model it chose
                first = _run(chunks, estimator, partial, output, configs, joint_topic,
                             wrench_topic, namespace, progress, custom_data, dry=True)
                begun = time.monotonic()
                *inputs, rotation = estimator.arrays()
                chosen, line, _ = search_tissue(configs, *inputs, keep=False,
                                                progress=search_progress, rotation=rotation)
                first.seconds['estimate'] += time.monotonic() - begun
                custom_data[TISSUE_CHOICE_KEY] = line
                totals = _run(chunks, StreamingEstimator(chosen, zero_lag=True), partial,
                              output, configs, joint_topic, wrench_topic, namespace, progress,
                              custom_data)
                for stage, seconds in first.seconds.items():
                    totals.seconds[stage] += seconds
                return totals
            return _run(chunks, estimator, partial, output, configs, joint_topic,
                        wrench_topic, namespace, progress, custom_data)
    except (NotStreamableError, ChunkError, BagError) as exc:
        shutil.rmtree(partial, ignore_errors=True)
        raise NotStreamableError(str(exc)) from None
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise


def _run(chunks: McapChunks, estimator: StreamingEstimator | ChoosingStream | RecordingGather,
         partial: Path,
         output: Path, configs: Configs, joint_topic: str, wrench_topic: str, namespace: str,
         progress: Callable[[int, int], None], custom_data: dict[str, str], *,
         dry: bool = False) -> Totals:
    """Stream the chunks through the estimator into ``output`` (``dry``: estimate only)."""
    channels = chunks.channels
    by_topic: dict[str, int] = {}
    for cid, channel in channels.items():
        if channel.topic in by_topic or channel.schema_id not in chunks.schemas:
            raise NotStreamableError(
                f'topic {channel.topic} on several channels or without schema')
        by_topic[channel.topic] = cid
    ns = namespace.rstrip('/')
    outputs = {f'{ns}/velocity': VELOCITY, f'{ns}/friction': FRICTION,
               f'{ns}/cutting_force': CUTTING}
    if set(outputs) & set(by_topic):
        raise NotStreamableError('the input has estimate topics this run replaces')
    if joint_topic not in by_topic or wrench_topic not in by_topic:
        raise NotStreamableError('topics missing')
    typename = {cid: chunks.schemas[c.schema_id].name for cid, c in channels.items()}
    if typename[by_topic[joint_topic]] != 'sensor_msgs/msg/JointState' \
            or typename[by_topic[wrench_topic]] != 'geometry_msgs/msg/WrenchStamped':
        raise NotStreamableError('joint or wrench topic of another type')
    if not chunks.time_ordered():
        raise NotStreamableError('chunks are not in log-time order')
    totals = Totals()
    clock = _Clock(totals)
    name = f'{output.name}_0.mcap'
    writer: McapWriter | _NoWriter
    if dry:
        writer = _NoWriter()
    else:
        partial.mkdir(parents=True)
        writer = McapWriter(partial / name, chunk_size=DEFAULT_CHUNK_SIZE,
                            library='needle_force_estimator.bag (process_bag, streamed)',
                            level=ESTIMATE_LEVEL)
    for schema in chunks.schemas.values():
        writer.add_schema(schema)
    for channel in channels.values():
        writer.add_channel(channel)
    from mcap.records import Channel, Schema

    new_ids: dict[str, int] = {}
    schema_of: dict[str, int] = {s.name: s.id for s in chunks.schemas.values()}
    next_schema = max(chunks.schemas, default=0) + 1
    next_channel = max(channels, default=0) + 1
    qos = qos_to_yaml([normalize_qos(ESTIMATE_QOS)])
    hashes: dict[str, str] = {}
    for topic, kind in outputs.items():
        if kind not in schema_of:
            writer.add_schema(Schema(id=next_schema, name=kind, encoding='ros2msg',
                                     data=message_definition(kind).encode()))
            schema_of[kind] = next_schema
            next_schema += 1
        hashes[kind] = type_hash(kind)
        writer.add_channel(Channel(id=next_channel, topic=topic, message_encoding='cdr',
                                   schema_id=schema_of[kind],
                                   metadata={'offered_qos_profiles': qos,
                                             'topic_type_hash': hashes[kind]}))
        new_ids[topic] = next_channel
        next_channel += 1
    try:
        state = _State(estimator, configs, writer, new_ids, outputs, totals)
        # the rotation joint only where the friction takes it (a spinning needle)
        joints = JointColumns(configs.observer.joint, other=ROTATION_JOINT
                              if configs.friction.needle_radius > 0.0 else None)
        wrenches = WrenchColumns()
        jid, wid = by_topic[joint_topic], by_topic[wrench_topic]
        total = len(chunks.chunk_indexes)
        clock.lap('read')
        for done, chunk in enumerate(chunks.chunks(), start=1):
            writer.copy_chunk(chunk)
            clock.lap('write')
            if jid in chunk.entries or wid in chunk.entries:
                raw = chunk.records()
                records = np.frombuffer(raw, dtype=np.uint8)
                if jid in chunk.entries:
                    where = locate(records, chunk.entries[jid])
                    got = joints.decode(raw, records, where)
                    if state.frames[0] is None and got.kept.any():
                        i = int(np.argmax(got.kept))
                        start = int(where.starts[i])
                        state.frames[0] = frame_id(raw[start:start + int(where.sizes[i])])
                    clock.lap('read')
                    state.joints(got.stamps, got.positions, where.log_ns[got.kept], clock,
                                 rotations=got.other)
                if wid in chunk.entries:
                    where = locate(records, chunk.entries[wid])
                    stamps, force = wrenches.decode(raw, records, where)
                    if state.frames[1] is None and stamps.size:
                        start = int(where.starts[0])
                        state.frames[1] = frame_id(raw[start:start + int(where.sizes[0])])
                    clock.lap('read')
                    state.wrenches(stamps, force, where.log_ns)
                state.cutting(clock)  # the wrench samples this chunk's estimates made ready
            progress(done, total)
        nothing = np.empty(0, dtype=np.int64)
        state.joints(nothing, np.empty(0), nothing, clock, final=True)  # the last velocities
        state.cutting(clock, final=True)
        state.joints(nothing, np.empty(0), nothing, clock, final=True)  # those held for a puncture
        if not totals.joint_samples:
            raise BagError(f'{joint_topic} has no joint {configs.observer.joint!r}')
        if isinstance(estimator, ChoosingStream) and not dry:
            custom_data[TISSUE_CHOICE_KEY] = causal_line(estimator.bank)
        if isinstance(writer, McapWriter):
            _finish(writer, chunks, partial, name, output, outputs, new_ids, hashes, typename,
                    custom_data)
        clock.lap('write')
    except BaseException:
        writer.close()
        raise
    return totals


class _NoWriter:
    """The writer of a pass that only reads (the tissue search gathers its inputs)."""

    def add_schema(self, schema: Any) -> None:
        """Nothing."""

    def add_channel(self, channel: Any) -> None:
        """Nothing."""

    def copy_chunk(self, chunk: Any) -> None:
        """Nothing."""

    def add_block(self, channel_id: int, log_ns: np.ndarray, rows: np.ndarray) -> None:
        """Nothing."""

    def close(self) -> None:
        """Nothing."""


class _State:
    """The estimator, the pending wrench samples and the writer of the estimate topics."""

    def __init__(self, estimator: StreamingEstimator | ChoosingStream | RecordingGather,
                 configs: Configs,
                 writer: McapWriter | _NoWriter, ids: dict[str, int], outputs: dict[str, str],
                 totals: Totals) -> None:
        self.estimator = estimator
        self.configs = configs
        self.writer = writer
        self.topic = {kind: topic for topic, kind in outputs.items()}
        self.ids = ids
        self.totals = totals
        self.frames: list[str | None] = [None, None]
        self.pending = (np.empty(0, dtype=np.int64), np.empty(0), np.empty(0, dtype=np.int64))
        # joint samples the estimator has not given out yet: stamps [ns], log times [ns]
        self.pending_joints = (np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64))

    def _block(self, kind: str, log_ns: np.ndarray, rows: np.ndarray) -> None:
        topic = self.topic[kind]
        self.writer.add_block(self.ids[topic], log_ns, rows)
        self.totals.counts[topic] = self.totals.counts.get(topic, 0) + rows.shape[0]

    def joints(self, stamps_ns: np.ndarray, positions: np.ndarray, log_ns: np.ndarray,
               clock: _Clock, *, final: bool = False, rotations: np.ndarray | None = None
               ) -> None:
        totals = self.totals
        if stamps_ns.size:
            totals.joint_samples += stamps_ns.size
            if totals.first_stamp is None:
                totals.first_stamp = int(stamps_ns[0])
            totals.last_stamp = int(stamps_ns[-1])
        piece = (self.estimator.finish_joints() if final
                 else self.estimator.add_joints(stamps_ns * 1e-9, positions, rotations))
        clock.lap('estimate')
        if piece is None:
            return
        if piece.count != stamps_ns.size or self.pending_joints[0].size:
            queued = tuple(np.concatenate([a, b]) for a, b in
                           zip(self.pending_joints, (stamps_ns, log_ns), strict=True))
            stamps_ns, log_ns = (a[:piece.count] for a in queued)
            self.pending_joints = tuple(a[piece.count:] for a in queued)  # type: ignore
        totals.dropped += int((~piece.joint_valid).sum())
        ok = piece.joint_valid
        stamps, logs = stamps_ns[ok], log_ns[ok]
        vel, fr, f_ok = piece.velocity, piece.friction, piece.friction_valid
        frame = self.frames[0] or ''
        self._block(VELOCITY, logs, encode_array(VELOCITY, {
            'position': vel.position, 'velocity_fast': vel.velocity_fast,
            'velocity_slow': vel.velocity_slow, 'acceleration': vel.acceleration,
            'reset': vel.reset}, stamps,
            {'frame_id': frame, 'joint': self.configs.observer.joint}))
        self._block(FRICTION, logs[f_ok], encode_array(FRICTION, {
            'force': fr.force[f_ok], 'bristle_state': fr.bristle_state[f_ok],
            'contact_length': fr.contact_length[f_ok], 'normal_load': fr.normal_load[f_ok],
            'relative_velocity': fr.relative_velocity[f_ok], 'force_std': fr.force_std[f_ok],
            'friction_torque': fr.friction_torque[f_ok],
            'spin_velocity': fr.spin_velocity[f_ok]},
            stamps[f_ok],
            {'frame_id': frame, 'model': self.configs.friction.model}))
        clock.lap('write')

    def wrenches(self, stamps_ns: np.ndarray, force: np.ndarray, log_ns: np.ndarray) -> None:
        self.totals.wrench_samples += stamps_ns.size
        self.estimator.add_wrenches(stamps_ns * 1e-9, force)
        self.pending = tuple(np.concatenate([a, b]) for a, b in  # type: ignore[assignment]
                             zip(self.pending, (stamps_ns, force, log_ns), strict=True))

    def cutting(self, clock: _Clock, *, final: bool = False) -> None:
        piece = self.estimator.cutting_ready(final=final)
        clock.lap('estimate')
        if piece is None:
            return
        n = piece.count
        stamps, _, logs = (a[:n] for a in self.pending)
        self.pending = tuple(a[n:] for a in self.pending)  # type: ignore[assignment]
        cut = piece.cutting
        ok = cut.valid
        self.totals.dropped += int((~ok).sum())
        self._block(CUTTING, logs[ok], encode_array(CUTTING, {
            'cutting_force': cut.cutting_force[ok], 'interaction_force':
            cut.interaction_force[ok], 'inertial_force': cut.inertial_force[ok],
            'friction_force': cut.friction_force[ok], 'phase': cut.phase[ok],
            'tip_depth': cut.tip_depth[ok], 'max_depth': cut.max_depth[ok],
            'puncture_detected': cut.puncture_detected[ok],
            'puncture_count': cut.puncture_count[ok], 'entry_position': piece.entry_position,
            'estimate_age': cut.estimate_age[ok], 'estimate_stale': cut.estimate_stale[ok],
            'friction_force_std': cut.friction_force_std[ok],
            'cutting_force_std': cut.cutting_force_std[ok]},
            stamps[ok], {'frame_id': self.frames[1] or ''}))
        clock.lap('write')


def _finish(writer: McapWriter, chunks: McapChunks, partial: Path, name: str, output: Path,
            outputs: dict[str, str], ids: dict[str, int], hashes: dict[str, str],
            typename: dict[int, str], custom_data: dict[str, str]) -> None:
    """Summary, metadata (file record and metadata.yaml), then the directory into place."""
    counts = dict(chunks.statistics.channel_message_counts)
    topics = [TopicMetadata(name=c.topic, typename=typename[cid],
                            message_count=int(counts.get(cid, 0)),
                            offered_qos_profiles=tuple(_qos(
                                  c.metadata.get('offered_qos_profiles', ''))),
                            type_description_hash=c.metadata.get('topic_type_hash', ''))
              for cid, c in chunks.channels.items()]
    written = writer.message_count
    qos = (normalize_qos(ESTIMATE_QOS),)
    topics += [TopicMetadata(name=topic, typename=kind,
                             message_count=writer.channel_count(ids[topic]),
                             offered_qos_profiles=qos, type_description_hash=hashes[kind])
               for topic, kind in outputs.items()]
    start, end = writer.times
    info = FileInfo(path=name, starting_time_ns=start if written else 2**63 - 1,
                    duration_ns=end - start if written else 0, message_count=written)
    meta = BagMetadata(files=(info,), topics=tuple(topics), custom_data=custom_data)
    _finish_bag(writer, meta, partial, output)


def _finish_bag(writer: McapWriter, meta: Any, partial: Path, output: Path) -> None:
    """rosbag2's metadata record, the MCAP summary, metadata.yaml, then the bag into place."""
    inner = meta.to_yaml().split('\n', 1)[1].replace('\n  ', '\n')[2:]
    writer.add_metadata('rosbag2', {'serialized_metadata': inner.rstrip()})
    writer.finish()
    meta.write(partial)
    if output.exists():
        shutil.rmtree(output)
    os.replace(partial, output)


def read_only(source: Path, *, joint_topic: str, wrench_topic: str, joint: str
              ) -> tuple[int, int, float]:
    """What `process` reads, and nothing else: the bare read of the same bag by the same reader.

    Every chunk is read; those with joint states or wrenches are decompressed and their
    columns decoded. Returns (joint samples kept, wrench samples, span of the kept joint
    stamps [s]).

    Raises:
        NotStreamableError: The input is not a bag `process` streams.

    """
    try:
        chunks = McapChunks(mcap_file(source))
    except (ChunkError, OSError) as exc:
        raise NotStreamableError(str(exc)) from None
    with chunks:
        ids = {c.topic: cid for cid, c in chunks.channels.items()}
        if joint_topic not in ids or wrench_topic not in ids:
            raise NotStreamableError('topics missing')
        jid, wid = ids[joint_topic], ids[wrench_topic]
        joints, wrenches = JointColumns(joint), WrenchColumns()
        n_joint = n_wrench = 0
        first = last = None
        for chunk in chunks.chunks():
            if jid in chunk.entries or wid in chunk.entries:
                raw = chunk.records()
                records = np.frombuffer(raw, dtype=np.uint8)
                if jid in chunk.entries:
                    stamps = joints.decode(raw, records,
                                           locate(records, chunk.entries[jid])).stamps
                    if stamps.size:
                        first = int(stamps[0]) if first is None else first
                        last = int(stamps[-1])
                        n_joint += stamps.size
                if wid in chunk.entries:
                    stamps, _ = wrenches.decode(raw, records, locate(records,
                                                                     chunk.entries[wid]))
                    n_wrench += stamps.size
    return n_joint, n_wrench, ((last or 0) - (first or 0)) * 1e-9


def write_bag(output: Path, topics: list[tuple[str, str, list[dict[str, Any]], str, str]],
              names: list[str], index: np.ndarray, times: np.ndarray, datas: list[bytes],
              custom_data: dict[str, str] | None = None) -> None:
    """Write messages in their order into the bag directory ``output`` (replaced if it exists).

    The whole-recording path's writer: ``topics`` are (name, type, offered QoS profiles,
    ros2msg definition, type hash); message i is on topic ``names[index[i]]``.
    """
    partial = output.parent / f'.{output.name}.partial-{os.getpid()}'
    partial.mkdir(parents=True)
    name = f'{output.name}_0.mcap'
    try:
        writer = McapWriter(partial / name, chunk_size=DEFAULT_CHUNK_SIZE,
                            library='needle_force_estimator.bag (process_bag, whole)',
                            level=ESTIMATE_LEVEL)
        from mcap.records import Channel, Schema

        schema_of: dict[str, int] = {}
        channel_of: dict[str, int] = {}
        for topic, typename, qos, msgdef, topic_hash in topics:
            if typename not in schema_of:
                schema_of[typename] = len(schema_of) + 1
                writer.add_schema(Schema(id=schema_of[typename], name=typename,
                                         encoding='ros2msg', data=msgdef.encode()))
            channel_of[topic] = len(channel_of) + 1
            writer.add_channel(Channel(id=channel_of[topic], topic=topic,
                                       message_encoding='cdr', schema_id=schema_of[typename],
                                       metadata={'offered_qos_profiles': qos_to_yaml(qos),
                                                 'topic_type_hash': topic_hash}))
        ids = np.array([channel_of[n] for n in names], dtype=np.int64)
        writer.add_messages(ids[index] if len(datas) else ids[:0], times, datas)
        start, end = writer.times
        written = writer.message_count
        meta = BagMetadata(
            files=(FileInfo(path=name, starting_time_ns=start if written else 2**63 - 1,
                            duration_ns=end - start if written else 0,
                            message_count=written),),
            topics=tuple(TopicMetadata(name=t, typename=k,
                                       message_count=writer.channel_count(channel_of[t]),
                                       offered_qos_profiles=tuple(q),
                                       type_description_hash=h)
                         for t, k, q, _, h in topics),
            custom_data=dict(custom_data or {}))
        _finish_bag(writer, meta, partial, output)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
