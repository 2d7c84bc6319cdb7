"""Tests of the pure-Python bag I/O core (no rclpy)."""

from __future__ import annotations

import os
import random
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_types_from_msg

PKG_DIR = Path(__file__).resolve().parent.parent
try:
    import needle_force_estimator  # noqa: F401  (installed by colcon, or on PYTHONPATH)
except ImportError:  # run straight from the source tree
    sys.path.insert(0, str(PKG_DIR))

from needle_force_estimator.bag import (  # noqa: E402
    BagError,
    BagReader,
    BagWriter,
    make_header,
    make_message,
    message_definition,
    needle_message,
    normalize_qos,
    parse_joint_state,
    parse_wrench,
    parsers,
    qos_to_yaml,
    read_joint_states,
    read_wrench,
    repair,
    serialize,
    type_hash,
    typestore,
)

# ../shared beside the repository (as CI lays it out), else the workplace's copy
_SHARED = next((p for p in (Path(__file__).resolve().parents[3] / 'shared', Path('/work/shared'))
                if p.is_dir()), Path('/work/shared'))
INTEROP = _SHARED / 'interop-bags'
RERUN = Path(sys.executable).parent / 'rerun'
RERUN_ENV = {**os.environ, 'RERUN_ANALYTICS_ENABLED': 'false'}
JOINTS = ['rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation', 'stylet_insertion']
NEEDLE_TYPES = [
    'needle_msgs/msg/VelocityEstimate',
    'needle_msgs/msg/FrictionEstimate',
    'needle_msgs/msg/CuttingForce',
    'needle_msgs/msg/InsertionTruth',
]


def joint_state(stamp_ns: int, positions, *, names=JOINTS, frame_id='', little_endian=True):
    msg = make_message(
        'sensor_msgs/msg/JointState',
        header=make_header(stamp_ns, frame_id),
        name=list(names),
        position=list(positions),
    )
    return serialize(msg, 'sensor_msgs/msg/JointState', little_endian=little_endian)


def wrench(stamp_ns: int, six, *, frame_id='ft_sensor', little_endian=True):
    msg = make_message(
        'geometry_msgs/msg/WrenchStamped',
        header=make_header(stamp_ns, frame_id),
        wrench={
            'force': dict(zip('xyz', six[:3], strict=True)),
            'torque': dict(zip('xyz', six[3:], strict=True)),
        },
    )
    return serialize(msg, 'geometry_msgs/msg/WrenchStamped', little_endian=little_endian)


def needle_samples(stamp_ns: int) -> dict[str, bytes]:
    return {
        'needle_msgs/msg/VelocityEstimate': serialize(
            needle_message(
                'VelocityEstimate', stamp_ns=stamp_ns, joint='needle_insertion', position=0.01,
                velocity_fast=0.002, velocity_slow=0.001, acceleration=-0.1, reset=True,
            ),
            'needle_msgs/msg/VelocityEstimate',
        ),
        'needle_msgs/msg/FrictionEstimate': serialize(
            needle_message(
                'FrictionEstimate', stamp_ns=stamp_ns, model='III-B', force=0.4,
                bristle_state=1e-5, contact_length=0.02, normal_load=1.0, relative_velocity=1e-3,
            ),
            'needle_msgs/msg/FrictionEstimate',
        ),
        'needle_msgs/msg/CuttingForce': serialize(
            {'header': make_header(stamp_ns, 'ft_sensor'), 'cutting_force': 1.25,
             'phase': 2, 'puncture_count': 3, 'estimate_stale': True},
            'needle_msgs/msg/CuttingForce',
        ),
        'needle_msgs/msg/InsertionTruth': serialize(
            needle_message('InsertionTruth', stamp_ns=stamp_ns, tip_depth=-0.001, layer=1),
            'needle_msgs/msg/InsertionTruth',
        ),
    }


def write_sample_bag(path: Path, n: int = 50, **kwargs) -> dict[str, list[tuple[int, bytes]]]:
    """Write joint states, wrenches and all needle types; return what was written per topic."""
    written: dict[str, list[tuple[int, bytes]]] = {}
    with BagWriter(path, **kwargs) as bag:
        js = bag.add_topic('/needle/joint_states', 'sensor_msgs/msg/JointState',
                           qos={'reliability': 'best_effort', 'depth': 5})
        wr = bag.add_topic('/needle/wrench', 'geometry_msgs/msg/WrenchStamped')
        needle = {t: bag.add_topic(f'/needle/{t.rsplit("/", 1)[1].lower()}', t,
                                   qos=[{'reliability': 1, 'durability': 2}])
                  for t in NEEDLE_TYPES}
        for i in range(n):
            stamp = 1_700_000_000_000_000_000 + i * 1_000_000
            items = [(js, joint_state(stamp, [0.0, 0.1, i * 1e-4, 0.0, 0.0]))]
            if i % 5 == 0:
                items.append((wr, wrench(stamp, [0.0, 0.0, i * 0.01, 0.0, 0.0, 0.0])))
                for typename, data in needle_samples(stamp).items():
                    items.append((needle[typename], data))
            for handle, data in items:
                bag.write(handle, stamp, data)
                written.setdefault(handle.name, []).append((stamp, data))
    return written


# ------------------------------------------------------------------------------------------
# Types and definitions
# ------------------------------------------------------------------------------------------


def test_typestore_has_needle_types_and_is_cached():
    store = typestore()
    assert store is typestore()
    for typename in NEEDLE_TYPES:
        assert typename in store.types
    assert store.types['needle_msgs/msg/CuttingForce'].PHASE_STOPPED == 5


@pytest.mark.parametrize(
    'typename', [*NEEDLE_TYPES, 'sensor_msgs/msg/JointState', 'geometry_msgs/msg/WrenchStamped',
                 'rosgraph_msgs/msg/Clock', 'rcl_interfaces/msg/Log'])
def test_message_definition_matches_rosbags(typename):
    text = message_definition(typename)
    store = typestore()
    parsed = get_types_from_msg(text, typename)
    assert typename in parsed
    for name, (_consts, fields) in parsed.items():
        assert [(n, d) for n, d in fields] == list(store.fielddefs[name][1]), name
    generated, _ = store.generate_msgdef(typename, ros_version=2)
    regenerated = get_types_from_msg(generated, typename)
    assert set(regenerated) == set(parsed)
    # rosbag2 layout: 80 '=' then MSG: line per dependency, each once
    sections = text.split('\n' + '=' * 80 + '\n')
    names = [s.split('\n', 1)[0] for s in sections[1:]]
    assert all(n.startswith('MSG: ') for n in names)
    assert len(names) == len(set(names))


def test_message_definition_is_rosbag2_text():
    text = message_definition('needle_msgs/msg/CuttingForce')
    source = (PKG_DIR.parent / 'needle_msgs' / 'msg' / 'CuttingForce.msg').read_text()
    assert text.startswith(source)
    assert '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' in text
    assert '\nMSG: builtin_interfaces/Time\n' in text


def test_type_hashes():
    # Jazzy's published hash for std_msgs/msg/String (from its type description .json)
    assert type_hash('std_msgs/msg/String') == (
        'RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18')
    for typename in NEEDLE_TYPES:
        assert type_hash(typename).startswith('RIHS01_')
        assert type_hash(typename) == typestore().hash_rihs01(typename)


def test_make_message_and_serialize_errors():
    with pytest.raises(BagError, match='no field'):
        make_message('needle_msgs/msg/CuttingForce', bogus=1)
    with pytest.raises(BagError, match='unknown message type'):
        make_message('nope_msgs/msg/Nope')
    msg = needle_message('CuttingForce', stamp_ns=3_000_000_001, cutting_force=2.0)
    data = serialize(msg, 'needle_msgs/msg/CuttingForce')
    back = typestore().deserialize_cdr(data, 'needle_msgs/msg/CuttingForce')
    assert back.cutting_force == 2.0
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (3, 1)


def test_qos_yaml_roundtrip():
    text = qos_to_yaml([{'reliability': 'BEST_EFFORT', 'history': 1, 'depth': 7}])
    assert text.startswith('- history: keep_last\n  depth: 7\n  reliability: best_effort\n')
    from rosbags.rosbag2.metadata import parse_qos

    (qos,) = parse_qos(text)
    assert qos.depth == 7 and qos.reliability.name == 'BEST_EFFORT'
    with pytest.raises(BagError, match='reliability'):
        normalize_qos({'reliability': 'sometimes'})


# ------------------------------------------------------------------------------------------
# Writer round trip
# ------------------------------------------------------------------------------------------


def test_round_trip(tmp_path):
    path = tmp_path / 'run1'
    written = write_sample_bag(path, n=60, custom_data={'operator': 'test'})
    assert sorted(os.listdir(path)) == ['metadata.yaml', 'run1_0.mcap']
    with BagReader(path) as reader:
        assert {t: i.count for t, i in reader.topics.items()} == {
            t: len(v) for t, v in written.items()}
        got: dict[str, list[tuple[int, bytes]]] = {}
        last = -1
        for topic, typename, stamp, data in reader.messages():
            assert stamp >= last
            last = stamp
            assert typename == reader.topics[topic].typename
            got.setdefault(topic, []).append((stamp, data))
        assert got == written
        assert reader.start_time == 1_700_000_000_000_000_000
        assert reader.duration == 59 * 1_000_000
        assert reader.end_time == reader.start_time + reader.duration
        assert reader.undecodable_types() == []
        js = reader.topics['/needle/joint_states']
        assert js.qos[0]['reliability'] == 'best_effort' and js.qos[0]['depth'] == 5
        assert js.type_hash == type_hash('sensor_msgs/msg/JointState')
        cut = next(m for m in reader.messages(['/needle/cuttingforce']))
        decoded = reader.decode(cut)
        assert decoded.cutting_force == 1.25 and decoded.phase == 2 and decoded.estimate_stale
        window = list(reader.messages(['/needle/wrench'], start_ns=reader.start_time + 5_000_000,
                                      stop_ns=reader.start_time + 15_000_000))
        assert [m.timestamp_ns - reader.start_time for m in window] == [5_000_000, 10_000_000]


def test_metadata_fields(tmp_path):
    path = tmp_path / 'meta'
    written = write_sample_bag(path, n=20, custom_data={'operator': 'test'})
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['relative_file_paths'] == ['meta_0.mcap']
    assert info['message_count'] == sum(len(v) for v in written.values())
    assert info['starting_time']['nanoseconds_since_epoch'] == 1_700_000_000_000_000_000
    assert info['duration']['nanoseconds'] == 19 * 1_000_000
    assert info['custom_data'] == {'operator': 'test'}
    (file,) = info['files']
    assert file['path'] == 'meta_0.mcap' and file['message_count'] == info['message_count']
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        assert entry['message_count'] == len(written[meta['name']])
        assert meta['serialization_format'] == 'cdr'
        assert isinstance(meta['offered_qos_profiles'], str)
        assert yaml.safe_load(meta['offered_qos_profiles'])[0]['history'] == 'keep_last'
        assert meta['type_description_hash'] == type_hash(meta['type'])
    # rosbags' own reader accepts it and sees the same messages
    with RosbagsReader(path) as reader:
        assert reader.message_count == info['message_count']
        assert sum(1 for _ in reader.messages()) == info['message_count']
        assert {c.topic for c in reader.connections} == set(written)


def test_mcap_reader_and_mcap_ros2_decode_everything(tmp_path):
    path = tmp_path / 'dec'
    written = write_sample_bag(path, n=20)
    with (path / 'dec_0.mcap').open('rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2'
        assert header.library == 'needle_force_estimator.bag (mcap-python)'
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        assert all(c.compression == 'zstd' for c in summary.chunk_indexes)
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        for channel in summary.channels.values():
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
            assert channel.metadata['offered_qos_profiles'].startswith('- history:')
        count = 0
        for schema, _channel, _message, decoded in reader.iter_decoded_messages():
            count += 1
            if schema.name == 'needle_msgs/msg/CuttingForce':
                assert decoded.cutting_force == 1.25 and decoded.phase == 2
                assert decoded.header.frame_id == 'ft_sensor'
            if schema.name == 'needle_msgs/msg/InsertionTruth':
                assert decoded.tip_depth == -0.001 and decoded.layer == 1
            if schema.name == 'sensor_msgs/msg/JointState':
                assert list(decoded.name) == JOINTS
        assert count == sum(len(v) for v in written.values())
        (meta,) = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert 'version: 9' in meta.metadata['serialized_metadata']


def test_embedded_schema_matches_message_definition(tmp_path):
    path = tmp_path / 'schema'
    write_sample_bag(path, n=5)
    with (path / 'schema_0.mcap').open('rb') as fh:
        summary = make_reader(fh).get_summary()
    store = typestore()
    for schema in summary.schemas.values():
        assert schema.data.decode() == message_definition(schema.name)
        parsed = get_types_from_msg(schema.data.decode(), schema.name)
        generated = get_types_from_msg(store.generate_msgdef(schema.name, ros_version=2)[0],
                                       schema.name)
        assert {k: v[1] for k, v in parsed.items()} == {k: v[1] for k, v in generated.items()}


@pytest.mark.parametrize('compression', ['zstd', 'lz4', None])
def test_compressions(tmp_path, compression):
    path = tmp_path / f'c{compression}'
    written = write_sample_bag(path, n=10, compression=compression)
    with BagReader(path) as reader:
        assert sum(1 for _ in reader.messages()) == sum(len(v) for v in written.values())


def test_split_by_size(tmp_path):
    path = tmp_path / 'bysize'
    written = write_sample_bag(path, n=2000, max_bag_size=30_000, chunk_size=4096)
    files = sorted(path.glob('*.mcap'), key=lambda p: int(p.stem.rsplit('_', 1)[1]))
    assert len(files) >= 3
    assert [f.name for f in files] == [f'bysize_{i}.mcap' for i in range(len(files))]
    for f in files[:-1]:
        # over by at most one chunk plus the summary (schemas repeated, indexes)
        assert 30_000 <= f.stat().st_size < 30_000 + 4096 + 30_000
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == [f.name for f in files]
    assert sum(f['message_count'] for f in info['files']) == info['message_count']
    with BagReader(path) as reader:
        got: dict[str, list] = {}
        for m in reader.messages():
            got.setdefault(m.topic, []).append((m.timestamp_ns, m.data))
    assert got == written
    with RosbagsReader(path) as reader:
        assert sum(1 for _ in reader.messages()) == info['message_count']


def test_split_by_duration(tmp_path):
    path = tmp_path / 'bytime'
    with BagWriter(path, max_bag_duration=0.25) as bag:
        topic = bag.add_topic('/needle/wrench', 'geometry_msgs/msg/WrenchStamped')
        for i in range(100):  # 1 s at 100 Hz
            bag.write(topic, i * 10_000_000, wrench(i * 10_000_000, [0, 0, i, 0, 0, 0]))
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert len(info['files']) == 4
    for f in info['files']:
        assert f['duration']['nanoseconds'] <= 250_000_000
    assert [f['message_count'] for f in info['files']] == [26, 26, 26, 22]
    with BagReader(path) as reader:
        stamps = [m.timestamp_ns for m in reader.messages()]
    assert stamps == [i * 10_000_000 for i in range(100)]


def test_metadata_written_at_open_and_closed_on_exception(tmp_path):
    path = tmp_path / 'exc'
    with pytest.raises(RuntimeError), BagWriter(path) as bag:
        info = yaml.safe_load((path / 'metadata.yaml').read_text())
        assert info['rosbag2_bagfile_information']['message_count'] == 0
        topic = bag.add_topic('/needle/wrench', 'geometry_msgs/msg/WrenchStamped')
        for i in range(3):
            bag.write(topic, i, wrench(i, [0] * 6))
        raise RuntimeError('boom')
    with BagReader(path) as reader:
        assert reader.topics['/needle/wrench'].count == 3


def test_writer_errors(tmp_path):
    path = tmp_path / 'err'
    with BagWriter(path) as bag:
        with pytest.raises(BagError, match='must be absolute'):
            bag.add_topic('wrench', 'geometry_msgs/msg/WrenchStamped')
        topic = bag.add_topic('/w', 'geometry_msgs/msg/WrenchStamped')
        with pytest.raises(BagError, match='already added'):
            bag.add_topic('/w', 'sensor_msgs/msg/JointState')
        with pytest.raises(BagError, match='not added'):
            bag.write('/other', 0, wrench(0, [0] * 6))
        with pytest.raises(BagError, match='not CDR'):
            bag.write(topic, 0, b'\x01\x02')
        with pytest.raises(BagError, match='no definition'):
            bag.add_topic('/x', 'nope_msgs/msg/Nope')
    with pytest.raises(BagError, match='closed'):
        bag.write(topic, 0, wrench(0, [0] * 6))
    with pytest.raises(BagError, match='already exists'):
        BagWriter(path)
    with pytest.raises(BagError, match='compression'):
        BagWriter(tmp_path / 'x', compression='gzip')


def test_copy_foreign_type_with_its_definition(tmp_path):
    src = INTEROP / 'rosbag2-mcap-cdr_test'
    out = tmp_path / 'copy'
    with BagReader(src) as reader, BagWriter(out) as bag:
        handles = {t.name: bag.add_topic(t.name, t.typename, qos=t.qos, msgdef=t.msgdef)
                   for t in reader.topics.values()}
        for m in reader.messages():
            bag.write(handles[m.topic], m.timestamp_ns, m.data)
    with BagReader(out) as reader:
        assert reader.undecodable_types() == []
        assert all(reader.decode(m) is not None for m in reader.messages())


def test_rerun_mcap_check_passes(tmp_path):
    help_text = subprocess.run([RERUN, 'mcap', 'check', '--help'], capture_output=True,
                               text=True, timeout=60, env=RERUN_ENV)
    assert help_text.returncode == 0, 'the pinned rerun-sdk has `rerun mcap check`'
    path = tmp_path / 'rr'
    write_sample_bag(path, n=200, max_bag_size=20_000, chunk_size=4096)
    for file in sorted(path.glob('*.mcap')):
        result = subprocess.run([RERUN, 'mcap', 'check', '--full', file], capture_output=True,
                                text=True, timeout=120, env=RERUN_ENV)
        assert result.returncode == 0, result.stdout + result.stderr
        assert 'ok' in result.stdout


# ------------------------------------------------------------------------------------------
# Repair
# ------------------------------------------------------------------------------------------

CHILD = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {pkg!r})
    from needle_force_estimator.bag import BagWriter, make_header, make_message, serialize
    bag = BagWriter({path!r}, chunk_size=2048, max_bag_size=40_000)
    topic = bag.add_topic('/needle/wrench', 'geometry_msgs/msg/WrenchStamped')
    i = 0
    while True:
        stamp = 1_000_000_000 + i * 5_000_000
        msg = make_message('geometry_msgs/msg/WrenchStamped',
                           header=make_header(stamp, 'ft_sensor'),
                           wrench={{'force': {{'z': float(i)}}}})
        bag.write(topic, stamp, serialize(msg, 'geometry_msgs/msg/WrenchStamped'))
        i += 1
        if i == 3000:
            print('ready', flush=True)
        if i > 3000:
            time.sleep(0.0005)
""")


def test_sigkill_then_repair(tmp_path):
    path = tmp_path / 'killed'
    proc = subprocess.Popen([sys.executable, '-c', CHILD.format(pkg=str(PKG_DIR), path=str(path))],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'ready'
        time.sleep(0.2)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    last = sorted(path.glob('*.mcap'), key=lambda p: int(p.stem.rsplit('_', 1)[1]))[-1]
    with pytest.raises(BagError, match='repair'):
        with BagReader(path) as reader:
            list(reader.messages())
    metadata = repair(path)
    assert metadata.message_count >= 2000
    assert (last.parent / (last.name + '.damaged')).exists()
    with BagReader(path) as reader:
        assert reader.message_count == metadata.message_count
        forces = [reader.decode(m).wrench.force.z for m in reader.messages()]
        # what was flushed is a gap-free prefix of what was written
        assert forces == [float(i) for i in range(len(forces))]
        stamps, force, _ = read_wrench(reader, '/needle/wrench')
        assert np.allclose(np.diff(stamps), 0.005)
    with RosbagsReader(path) as reader:
        assert reader.message_count == metadata.message_count
    # repairing a repaired bag changes nothing
    assert repair(path).message_count == metadata.message_count


@pytest.mark.parametrize('fraction', [0.0, 0.3, 0.61, 0.97])
def test_repair_truncated_file(tmp_path, fraction):
    path = tmp_path / 'trunc'
    write_sample_bag(path, n=400, chunk_size=4096)
    file = path / 'trunc_0.mcap'
    data = file.read_bytes()
    file.write_bytes(data[: max(8, int(len(data) * fraction))])
    (path / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match='repair'):
        BagReader(path).open()
    metadata = repair(path)
    with BagReader(path) as reader:
        count = sum(1 for _ in reader.messages())
    assert count == metadata.message_count
    with file.open('rb') as handle:
        assert make_reader(handle).get_header().library == 'needle_force_estimator.bag (repair)'
    if fraction >= 0.3:
        assert count > 0


def test_repair_errors(tmp_path):
    with pytest.raises(BagError, match='not a bag directory'):
        repair(tmp_path / 'missing')
    with pytest.raises(BagError, match='no .mcap files'):
        repair(tmp_path)


# ------------------------------------------------------------------------------------------
# Reader: errors and third-party bags
# ------------------------------------------------------------------------------------------


def test_reader_errors(tmp_path):
    with pytest.raises(BagError, match='does not exist'):
        BagReader(tmp_path / 'nothing').open()
    empty = tmp_path / 'empty_dir'
    empty.mkdir()
    with pytest.raises(BagError, match='no metadata.yaml'):
        BagReader(empty).open()
    bad_yaml = tmp_path / 'bad_yaml'
    bad_yaml.mkdir()
    (bad_yaml / 'metadata.yaml').write_text('rosbag2_bagfile_information: [1, 2\n')
    with pytest.raises(BagError, match='invalid rosbag2 metadata'):
        BagReader(bad_yaml).open()
    corrupt = tmp_path / 'corrupt'
    write_sample_bag(corrupt, n=5)
    (corrupt / 'corrupt_0.mcap').write_bytes(b'this is not an mcap file at all' * 10)
    with pytest.raises(BagError, match='corrupt'):
        BagReader(corrupt).open()
    other = tmp_path / 'other_storage'
    shutil.copytree(INTEROP / 'rosbag2-mcap-cdr_test', other)
    meta = other / 'metadata.yaml'
    meta.chmod(0o644)
    meta.write_text(meta.read_text().replace('storage_identifier: mcap', 'storage_identifier: x'))
    with pytest.raises(BagError, match="storage 'x' is not supported"):
        BagReader(other).open()
    missing_file = tmp_path / 'missing_file'
    shutil.copytree(INTEROP / 'rosbag2-mcap-cdr_test', missing_file)
    (missing_file / 'cdr_test_0.mcap').unlink()
    with pytest.raises(BagError, match='missing'):
        BagReader(missing_file).open()
    with pytest.raises(BagError, match='not a bag'):
        BagReader(meta).open()
    with BagReader(INTEROP / 'rosbag2-mcap-cdr_test') as reader:
        with pytest.raises(BagError, match='no topic /nope'):
            reader.messages(['/nope'])
    with pytest.raises(BagError, match='not open'):
        _ = reader.topics


def test_single_file_open():
    with BagReader(INTEROP / 'rosbag2-mcap-cdr_test' / 'cdr_test_0.mcap') as reader:
        assert reader.message_count == 7


# name -> (messages read, decodable, undecodable {type: reason regex}, error regex)
INTEROP_EXPECTED = {
    'rosbag2-mcap-cdr_test': (7, 7, {}, None),
    'rosbag2-sqlite3-cdr_test': (7, 7, {}, None),
    'rosbag2-mcap-topics_and_service_events': (
        10, 2, {'test_msgs/srv/BasicTypes_Event': 'service event.*cannot be parsed'}, None),
    'rosbag2-mcap-wrong_rmw_test': (
        0, 0, {}, r"serialization format 'wrong_format' is not supported \(only cdr\) on "
        r'/array_topic, /test_topic'),
    'rosbag2-mcap-talker': (20, 20, {}, None),
    'rosbag2-sqlite3-talker': (20, 20, {}, None),
    'rosbag2-empty_bag': (0, 0, {}, None),
    'inorbit-humble-temperature': (34, 34, {}, None),
    'ros2bag_tools-range.bag': (
        2, 0, {'sensor_msgs/msg/Range': "Jazzy definition.*decodes with Humble's"}, None),
}


@pytest.mark.skipif(not INTEROP.is_dir(), reason='interop bags not available')
@pytest.mark.parametrize('name', sorted(INTEROP_EXPECTED))
def test_interop_bag(name):
    count, decodable, undecodable, error = INTEROP_EXPECTED[name]
    path = INTEROP / name
    warnings_seen: list[str] = []
    if error is not None:
        with pytest.raises(BagError, match=error) as info:
            BagReader(path, on_warning=warnings_seen.append).open()
        assert '\n' not in str(info.value)
        return
    with BagReader(path, on_warning=warnings_seen.append) as reader:
        problems = {p.typename: p for p in reader.undecodable_types()}
        assert set(problems) == set(undecodable)
        for typename, pattern in undecodable.items():
            assert re.search(pattern, problems[typename].reason), problems[typename].reason
            assert any(typename in w for w in warnings_seen)
        stamps, decoded = [], 0
        for message in reader.messages():
            stamps.append(message.timestamp_ns)
            if reader.decode(message) is not None:
                decoded += 1
        assert len(stamps) == count == reader.message_count
        assert stamps == sorted(stamps)
        assert decoded == decodable
        # each problem is reported once, however many messages hit it
        assert len([w for w in warnings_seen if 'cannot decode' in w]) == len(undecodable)
        if count:
            assert reader.start_time == stamps[0] and reader.end_time == stamps[-1]
        else:
            assert reader.start_time is None and reader.duration == 0


def test_talker_payloads():
    for name in ('rosbag2-mcap-talker', 'rosbag2-sqlite3-talker'):
        with BagReader(INTEROP / name) as reader:
            texts = [reader.decode(m).data for m in reader.messages(['/topic'])]
        assert texts == [f'Hello, world! {i}' for i in range(10)]


# ------------------------------------------------------------------------------------------
# Fast CDR parsers
# ------------------------------------------------------------------------------------------


def random_name(rng: random.Random) -> str:
    return ''.join(rng.choice('abcdefghij_xyz') for _ in range(rng.randint(1, 13)))


@pytest.mark.parametrize('little_endian', [True, False])
def test_fast_joint_state_equals_rosbags(little_endian):
    rng = random.Random(4 if little_endian else 5)
    store = typestore()
    for _ in range(500):
        names = [random_name(rng) for _ in range(rng.randint(0, 7))]
        names = list(dict.fromkeys(names))
        npos = len(names) if rng.random() < 0.9 else 0
        msg = make_message(
            'sensor_msgs/msg/JointState',
            header=make_header(rng.randint(0, 2**40), random_name(rng) * rng.randint(0, 3)),
            name=names,
            position=[rng.uniform(-10, 10) for _ in range(npos)],
            velocity=[rng.uniform(-1, 1) for _ in range(rng.choice([0, len(names)]))],
            effort=[rng.uniform(-1, 1) for _ in range(rng.choice([0, len(names)]))],
        )
        data = serialize(msg, 'sensor_msgs/msg/JointState', little_endian=little_endian)
        ref = store.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
        stamp = ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec
        for joint in [*names, 'absent']:
            fast = parsers._fast_joint_state(data, joint.encode() + b'\0')
            if joint in names and npos:
                assert fast == (stamp, ref.position[names.index(joint)])
            else:
                assert fast is None
            assert parse_joint_state(data, joint) == fast


@pytest.mark.parametrize('little_endian', [True, False])
def test_fast_wrench_equals_rosbags(little_endian):
    rng = random.Random(7)
    store = typestore()
    for _ in range(500):
        six = [rng.uniform(-100, 100) for _ in range(6)]
        data = wrench(rng.randint(0, 2**40), six, frame_id=random_name(rng) * rng.randint(0, 3),
                      little_endian=little_endian)
        ref = store.deserialize_cdr(data, 'geometry_msgs/msg/WrenchStamped')
        stamp, values = parse_wrench(data)
        assert stamp == ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec
        f, t = ref.wrench.force, ref.wrench.torque
        assert values == (f.x, f.y, f.z, t.x, t.y, t.z)


def test_fast_parser_falls_back_and_rejects():
    data = joint_state(5, [1, 2, 3, 4, 5])
    # garbage padding bytes (as DDS leaves them) do not matter
    assert parse_joint_state(data, 'needle_insertion') == (5, 3.0)
    # an unexpected representation id goes to rosbags, which refuses it clearly
    with pytest.raises(BagError, match='JointState'):
        parse_joint_state(b'\x00\x07\x00\x00' + data[4:], 'needle_insertion')
    with pytest.raises(BagError, match='WrenchStamped'):
        parse_wrench(b'\x00\x01\x00\x00\x01')


def test_read_helpers(tmp_path):
    path = tmp_path / 'arrays'
    write_sample_bag(path, n=100)
    with BagReader(path) as reader:
        stamps, positions = read_joint_states(reader, '/needle/joint_states',
                                              'needle_insertion')
        assert stamps.shape == positions.shape == (100,)
        assert np.allclose(positions, np.arange(100) * 1e-4)
        assert np.allclose(stamps - stamps[0], np.arange(100) * 1e-3, atol=1e-6)
        ws, force, torque = read_wrench(reader, '/needle/wrench')
        assert force.shape == torque.shape == (20, 3)
        assert np.allclose(force[:, 2], np.arange(0, 100, 5) * 0.01)
        with pytest.raises(BagError, match='not found'):
            read_joint_states(reader, '/needle/joint_states', 'elbow')
        with pytest.raises(BagError, match='is sensor_msgs/msg/JointState'):
            read_wrench(reader, '/needle/joint_states')


def test_fast_parsers_on_a_large_bag(tmp_path):
    """read_joint_states / read_wrench over 50k messages: rosbags' values (speed: bench_bagio)."""
    path = tmp_path / 'large'
    n = 50_000
    with BagWriter(path) as bag:
        js = bag.add_topic('/needle/joint_states', 'sensor_msgs/msg/JointState')
        wr = bag.add_topic('/needle/wrench', 'geometry_msgs/msg/WrenchStamped')
        js_data = [joint_state(i * 1_000_000, [0, 0, i * 1e-6, 0, 0]) for i in range(1000)]
        wr_data = wrench(0, [0, 0, 1.0, 0, 0, 0])
        for i in range(n):
            bag.write(js, i * 1_000_000, js_data[i % 1000])
            if i % 5 == 0:
                bag.write(wr, i * 1_000_000, wr_data)
    with BagReader(path) as reader:
        stamps, positions = read_joint_states(reader, '/needle/joint_states',
                                              'needle_insertion')
        _, force, _ = read_wrench(reader, '/needle/wrench')
        raw = [m.data for m in reader.messages(['/needle/joint_states'])]
    store = typestore()
    expected = [store.deserialize_cdr(data, 'sensor_msgs/msg/JointState') for data in raw[:2000]]
    assert positions.shape == (n,) and force.shape == (n // 5, 3)
    assert positions[:2000].tolist() == [m.position[2] for m in expected]
    assert stamps[:2000].tolist() == [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                                      for m in expected]
    assert (force[:, 2] == 1.0).all()
