"""The streaming bag layer: chunk reader and writer, numpy column decoders, streaming estimator."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Schema
from mcap_ros2.decoder import DecoderFactory

PKG_DIR = Path(__file__).resolve().parent.parent
try:
    import needle_force_estimator  # noqa: F401  (installed by colcon, or on PYTHONPATH)
except ImportError:  # run straight from the source tree
    sys.path.insert(0, str(PKG_DIR))

from needle_force_estimator.bag import (  # noqa: E402
    BagReader,
    BagWriter,
    make_header,
    make_message,
    message_definition,
    parse_joint_state,
    parse_wrench,
    read_joint_states,
    read_wrench,
    serialize,
)
from needle_force_estimator.bag.columns import JointColumns, WrenchColumns, locate  # noqa: E402
from needle_force_estimator.bag.mcap_chunks import McapChunks, McapWriter  # noqa: E402
from needle_force_estimator.codec.estimate_cdr import encode_array  # noqa: E402
from needle_force_estimator.core.friction_config import FrictionConfig  # noqa: E402
from needle_force_estimator.offline import whole_bag as offline  # noqa: E402
from needle_force_estimator.offline.stream import (  # noqa: E402
    NotStreamableError,
    StreamingEstimator,
)

BAG = PKG_DIR.parents[1] / 'bags' / 'velocity_modulated'
MCAP = BAG / 'velocity_modulated_0.mcap'
JOINTS = ['rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation', 'stylet_insertion']
VELOCITY = 'needle_msgs/msg/VelocityEstimate'


def _copy_with_block(path: Path, n: int = 500) -> tuple[int, int]:
    """Copy the reference bag's chunks and add n velocity messages; (copied, added) counts."""
    with McapChunks(MCAP) as chunks:
        writer = McapWriter(path, chunk_size=4096)
        for schema in chunks.schemas.values():
            writer.add_schema(schema)
        for channel in chunks.channels.values():
            writer.add_channel(channel)
        sid, cid = max(chunks.schemas) + 1, max(chunks.channels) + 1
        writer.add_schema(Schema(id=sid, name=VELOCITY, encoding='ros2msg',
                                 data=message_definition(VELOCITY).encode()))
        writer.add_channel(Channel(id=cid, topic='/needle/velocity', message_encoding='cdr',
                                   schema_id=sid, metadata={}))
        for chunk in chunks.chunks():
            writer.copy_chunk(chunk)
        copied = chunks.statistics.message_count
    stamps = np.arange(n, dtype=np.int64) * 1_000_000 + 7
    rows = encode_array(VELOCITY, {'position': np.arange(n) * 1e-3, 'velocity_fast': np.ones(n),
                                   'velocity_slow': np.zeros(n), 'acceleration': np.ones(n),
                                   'reset': np.zeros(n, dtype=bool)},
                        stamps, {'frame_id': 'f', 'joint': 'needle_insertion'})
    writer.add_block(cid, stamps[:n // 2], rows[:n // 2])
    writer.add_block(cid, stamps[n // 2:], rows[n // 2:])
    writer.add_metadata('rosbag2', {'serialized_metadata': ''})
    writer.finish()
    return copied, n


def test_written_file_opens_in_mcap_and_rosbags(tmp_path):
    path = tmp_path / 'copy.mcap'
    copied, added = _copy_with_block(path)
    with open(path, 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == copied + added
        velocity = [(m.log_time, d.position) for _, _, m, d in
                    reader.iter_decoded_messages(topics=['/needle/velocity'])]
        assert [t for t, _ in velocity] == (np.arange(added) * 1_000_000 + 7).tolist()
        assert [p for _, p in velocity] == (np.arange(added) * 1e-3).tolist()
        handle.seek(0)
        assert sum(1 for _ in make_reader(handle).iter_messages()) == copied + added
    with BagReader(path) as reader:
        assert reader.topics['/needle/velocity'].count == added
        assert reader.message_count == copied + added
        first = next(reader.messages(['/needle/velocity']))
        assert reader.decode(first).joint == 'needle_insertion'
        with BagReader(BAG) as original:
            assert [m for m in reader.messages(['/needle/wrench'])] == \
                list(original.messages(['/needle/wrench']))


def _joint(stamp_ns, positions, names=JOINTS, frame='', little_endian=True):
    msg = make_message('sensor_msgs/msg/JointState',
                             header=make_header(stamp_ns, frame), name=list(names),
                       position=list(positions))
    return serialize(msg, 'sensor_msgs/msg/JointState', little_endian=little_endian)


@pytest.mark.parametrize('other', ['needle_rotation', 'no_such_joint'])
def test_column_decoders_equal_the_per_message_parsers(tmp_path, other):
    """Regular runs, other frames, other names, a missing joint, big endian: same values.

    The second joint (``other``: the rotation joint, or one no message has) of the kept
    messages too: the per-message parser's value, NaN where the message lacks it.
    """
    rng = np.random.default_rng(5)
    datas, wrenches = [], []
    for i in range(600):
        q = rng.normal(size=5)
        kind = i % 7
        if kind == 3:
            datas.append(_joint(i * 1000, q, frame='base'))
        elif kind == 4:
            datas.append(_joint(i * 1000, q[:3], names=JOINTS[1:4]))
        elif kind == 5 and i % 2:
            datas.append(_joint(i * 1000, q[:2], names=['a', 'b']))
        elif kind == 5:  # the insertion joint without the rotation joint
            datas.append(_joint(i * 1000, q[:3], names=JOINTS[:3]))
        elif kind == 6:
            datas.append(_joint(i * 1000, q, little_endian=False))
        else:
            datas.append(_joint(i * 1000, q))
        six = rng.normal(size=6)
        msg = make_message('geometry_msgs/msg/WrenchStamped',
                                 header=make_header(i * 1000, 'ft' * (i % 3)),
                           wrench={'force': dict(zip('xyz', six[:3], strict=True)),
                                         'torque': dict(zip('xyz', six[3:], strict=True))})
        wrenches.append(serialize(msg, 'geometry_msgs/msg/WrenchStamped',
                                  little_endian=bool(i % 5)))
    path = tmp_path / 'mixed'
    with BagWriter(path, chunk_size=8192) as bag:
        js = bag.add_topic('/j', 'sensor_msgs/msg/JointState')
        wr = bag.add_topic('/w', 'geometry_msgs/msg/WrenchStamped')
        for i, (j, w) in enumerate(zip(datas, wrenches, strict=True)):
            bag.write(js, i, j)
            bag.write(wr, i, w)
    joints, forces = JointColumns('needle_insertion', other=other), WrenchColumns()
    got_j, got_other, got_w = [], [], []
    with McapChunks(path / 'mixed_0.mcap') as chunks:
        ids = {c.topic: cid for cid, c in chunks.channels.items()}
        assert len(chunks.chunk_indexes) > 5
        for chunk in chunks.chunks():
            raw = chunk.records()
            records = np.frombuffer(raw, dtype=np.uint8)
            got = joints.decode(raw, records, locate(records, chunk.entries[ids['/j']]))
            got_j += list(zip(got.stamps.tolist(), got.positions.tolist(), strict=True))
            got_other += got.other.tolist()
            stamps, fz = forces.decode(raw, records, locate(records, chunk.entries[ids['/w']]))
            got_w += list(zip(stamps.tolist(), fz.tolist(), strict=True))
    expected_j = [r for r in (parse_joint_state(d, 'needle_insertion') for d in datas)
                  if r is not None]
    assert got_j == expected_j and len(expected_j) < len(datas)
    expected_other = [np.nan if r is None else r[1]
                      for d in datas if parse_joint_state(d, 'needle_insertion') is not None
                      for r in [parse_joint_state(d, other)]]
    assert np.array_equal(got_other, expected_other, equal_nan=True)
    if other == 'needle_rotation':  # values in most, NaN in the messages without it
        assert 0 < np.isnan(got_other).sum() < len(got_other) / 4
    else:
        assert np.isnan(got_other).all()
    assert got_w == [(s, six[2]) for s, six in map(parse_wrench, wrenches)]


def _inputs():
    with BagReader(BAG) as reader:
        t_j, q = read_joint_states(reader, '/needle/joint_states', 'needle_insertion')
        t_w, force, _ = read_wrench(reader, '/needle/wrench')
    return t_j, q, t_w, force[:, 2]


@pytest.mark.parametrize(('piece', 'mode'), [(1, 'fixed'), (97, 'tracked'), (1000, 'fixed'),
                                             (100_000, 'tracked')])
def test_streaming_estimator_equals_offline_estimate(piece, mode):
    t_j, q, t_w, fz = _inputs()
    # (one friction model: the tissue choice streams through tissue_stream, tested there)
    configs = offline.Configs(offline.ObserverConfig(), FrictionConfig(
        contact_mode=mode, contact_length=0.02, tissue_search='none'), offline.CuttingConfig())
    whole = offline.estimate(configs, t_j, q, t_w, fz, zero_lag=False)  # it streams causal
    stream = StreamingEstimator(configs)
    vel, cut, entry, done = [], [], [], 0
    for k in range(0, t_j.size, piece):
        part = stream.add_joints(t_j[k:k + piece], q[k:k + piece])
        vel.append(part.velocity.velocity_slow)
        hi = min(t_w.size, (k + piece) // 5)
        stream.add_wrenches(t_w[done:hi], fz[done:hi])
        done = max(done, hi)
        if (got := stream.cutting_ready()) is not None:
            cut.append(got.cutting)
            entry.append(got.entry_position)
    stream.add_wrenches(t_w[done:], fz[done:])
    if (got := stream.cutting_ready(final=True)) is not None:
        cut.append(got.cutting)
        entry.append(got.entry_position)
    assert np.array_equal(np.concatenate(vel), whole.velocity.velocity_slow)
    for name in ('cutting_force', 'interaction_force', 'tip_depth', 'puncture_count', 'valid'):
        assert np.array_equal(np.concatenate([getattr(c, name) for c in cut]),
                              getattr(whole.cutting, name), equal_nan=name != 'valid'), name


def test_streaming_refuses_what_it_cannot_do():
    t_j, q, t_w, fz = _inputs()
    configs = offline.Configs(offline.ObserverConfig(), FrictionConfig(), offline.CuttingConfig())
    stream = StreamingEstimator(configs)
    stream.add_joints(t_j[:100], q[:100])
    with pytest.raises(NotStreamableError):
        stream.add_joints(t_j[50:60], q[50:60])  # stamps go back (the observer resets)
    stream = StreamingEstimator(configs)
    stream.add_wrenches(t_w[10:20], fz[10:20])
    with pytest.raises(NotStreamableError):
        stream.add_wrenches(t_w[:5], fz[:5])


def test_add_messages_chunks_open_in_mcap(tmp_path):
    """Messages of several channels and sizes, chunked by size: mcap reads them back in order."""
    with BagReader(BAG) as reader:
        messages = reader.read_all()
        topics = list(reader.topics.values())
    path = tmp_path / 'many.mcap'
    writer = McapWriter(path, chunk_size=5000)
    ids = {}
    for k, info in enumerate(topics, start=1):
        writer.add_schema(Schema(id=k, name=info.typename, encoding='ros2msg',
                                 data=(info.msgdef or '').encode()))
        writer.add_channel(Channel(id=k, topic=info.name, message_encoding='cdr', schema_id=k,
                                   metadata={}))
        ids[info.name] = k
    writer.add_messages(np.array([ids[m.topic] for m in messages]),
                        np.array([m.timestamp_ns for m in messages]), [m.data for m in messages])
    writer.finish()
    with open(path, 'rb') as handle:
        reader = make_reader(handle)
        assert len(reader.get_summary().chunk_indexes) > 50
        got = [(ch.topic, m.log_time, m.data) for _, ch, m in reader.iter_messages()]
    assert got == [(m.topic, m.timestamp_ns, m.data) for m in messages]
    with BagReader(path) as again:
        assert [m.data for m in again.messages()] == [m.data for m in messages]
