"""Tests of BagWriter.write_many: the bulk path writes the same file as per-message writes."""

from __future__ import annotations

import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader as RosbagsReader

PKG_DIR = Path(__file__).resolve().parent.parent
try:
    import needle_force_estimator  # noqa: F401  (installed by colcon, or on PYTHONPATH)
except ImportError:  # run straight from the source tree
    sys.path.insert(0, str(PKG_DIR))

from needle_force_estimator.bag import (  # noqa: E402  # noqa: E402
    DEFAULT_CHUNK_SIZE,
    BagError,
    BagReader,
    BagWriter,
    joint_state_parser,
    make_header,
    make_message,
    parse_joint_state,
    serialize,
)

RERUN = Path(sys.executable).parent / 'rerun'
RERUN_ENV = {**os.environ, 'RERUN_ANALYTICS_ENABLED': 'false', 'CI': '1'}
TOPICS = [('/needle/wrench', 'geometry_msgs/msg/WrenchStamped'),
          ('/needle/joint_states', 'sensor_msgs/msg/JointState'),
          ('/clock', 'rosgraph_msgs/msg/Clock')]


def _messages(n: int, seed: int = 1) -> tuple[list[int], list[int], list[bytes]]:
    """Random topics, non-decreasing log times (some equal, one step back) and CDR payloads."""
    rng = random.Random(seed)
    topics, times, datas = [], [], []
    t = 1_700_000_000_000_000_000
    for i in range(n):
        k = rng.randrange(len(TOPICS))
        t += rng.choice([0, 1000, 5_000_000])
        if i == n // 3:
            t -= 7_000_000  # out of order once, as write() allows
        stamp = t - 10_000
        if k == 0:
            data = serialize(make_message(
                'geometry_msgs/msg/WrenchStamped', header=make_header(stamp, 'ft'),
                wrench={'force': {'z': float(i)}}), 'geometry_msgs/msg/WrenchStamped')
        elif k == 1:
            data = serialize(make_message(
                'sensor_msgs/msg/JointState', header=make_header(stamp),
                name=['needle_insertion'] * (1 + i % 3), position=[0.001 * i] * (1 + i % 3)),
                'sensor_msgs/msg/JointState')
        else:
            sec, nsec = divmod(stamp, 1_000_000_000)
            data = serialize({'clock': {'sec': sec, 'nanosec': nsec}},
                             'rosgraph_msgs/msg/Clock')
        topics.append(k)
        times.append(t)
        datas.append(data)
    return topics, times, datas


def _write(path: Path, bulk: str, n: int = 3000, *, chunk_size: int = 4096,
           prefix: int = 0, **kwargs) -> BagWriter:
    topics, times, datas = _messages(n)
    with BagWriter(path, chunk_size=chunk_size, **kwargs) as bag:
        handles = [bag.add_topic(name, typename) for name, typename in TOPICS]
        for k, t, d in zip(topics[:prefix], times[:prefix], datas[:prefix], strict=True):
            bag.write(handles[k], t, d)
        rest = slice(prefix, None)
        if bulk == 'none':
            for k, t, d in zip(topics[rest], times[rest], datas[rest], strict=True):
                bag.write(handles[k], t, d)
        elif bulk == 'index':
            bag.write_many(handles, np.array(times[rest]), datas[rest],
                           topic_index=np.array(topics[rest]))
        elif bulk == 'names':
            bag.write_many([TOPICS[k][0] for k in topics[rest]], times[rest], datas[rest])
        else:  # two halves, then single-message writes in between
            mid = (n - prefix) // 2 + prefix
            bag.write_many([handles[k] for k in topics[prefix:mid]], times[prefix:mid],
                           datas[prefix:mid])
            bag.write(handles[topics[mid]], times[mid], datas[mid])
            bag.write_many(handles, times[mid + 1:], datas[mid + 1:],
                           topic_index=topics[mid + 1:])
    return bag


def _files(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


@pytest.mark.parametrize('bulk', ['index', 'names', 'mixed'])
@pytest.mark.parametrize('prefix', [0, 5, 700])
@pytest.mark.parametrize('chunk_size', [1, 4096, DEFAULT_CHUNK_SIZE])
def test_write_many_is_byte_equal(tmp_path, bulk, prefix, chunk_size):
    # Same bag name in two places: the file names are in the metadata.
    _write(tmp_path / 'a' / 'bag', 'none', prefix=prefix, chunk_size=chunk_size)
    bag = _write(tmp_path / 'b' / 'bag', bulk, prefix=prefix, chunk_size=chunk_size)
    assert _files(tmp_path / 'b' / 'bag') == _files(tmp_path / 'a' / 'bag')
    assert bag.message_count == 3000


@pytest.mark.parametrize('compression', ['lz4', 'none'])
def test_write_many_compressions_and_split_fallback(tmp_path, compression):
    _write(tmp_path / 'a' / 'bag', 'none', compression=compression)
    _write(tmp_path / 'b' / 'bag', 'index', compression=compression)
    assert _files(tmp_path / 'b' / 'bag') == _files(tmp_path / 'a' / 'bag')
    _write(tmp_path / 'c' / 'bag', 'none', compression=compression, max_bag_size=30_000)
    _write(tmp_path / 'd' / 'bag', 'mixed', compression=compression, max_bag_size=30_000)
    a, b = _files(tmp_path / 'c' / 'bag'), _files(tmp_path / 'd' / 'bag')
    assert len(a) > 2
    assert b == a


def test_write_many_readers_accept(tmp_path):
    path = tmp_path / 'bulk'
    _write(path, 'index', n=2000)
    topics, times, datas = _messages(2000)
    with RosbagsReader(path) as reader:
        got = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
    expected = sorted(zip(topics, times, datas, strict=True), key=lambda row: row[1])
    assert sorted(got, key=lambda row: row[1]) == [
        (TOPICS[k][0], t, d) for k, t, d in expected]
    with (path / 'bulk_0.mcap').open('rb') as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 2000
        seqs: dict[str, list[int]] = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            seqs.setdefault(channel.topic, []).append(message.sequence)
        for values in seqs.values():
            assert values == list(range(len(values)))
    with BagReader(path) as reader:
        assert reader.message_count == 2000


def test_write_many_rerun_mcap_check(tmp_path):
    help_text = subprocess.run([RERUN, 'mcap', 'check', '--help'], capture_output=True,
                               text=True, timeout=60, env=RERUN_ENV)
    assert help_text.returncode == 0, 'the pinned rerun-sdk has `rerun mcap check`'
    path = tmp_path / 'rr'
    _write(path, 'mixed', n=2000, prefix=3)
    result = subprocess.run([RERUN, 'mcap', 'check', '--full', path / 'rr_0.mcap'],
                            capture_output=True, text=True, timeout=120, env=RERUN_ENV)
    assert result.returncode == 0, result.stdout + result.stderr


def test_write_many_errors_write_nothing(tmp_path):
    topics, times, datas = _messages(10)
    with BagWriter(tmp_path / 'e') as bag:
        handle = bag.add_topic('/needle/wrench', 'geometry_msgs/msg/WrenchStamped')
        with pytest.raises(BagError, match='not added'):
            bag.write_many('/nope', times, datas)
        with pytest.raises(BagError, match='not CDR'):
            bag.write_many(handle, times[:3], [datas[0], b'\x01\x01\0\0', datas[2]])
        with pytest.raises(BagError, match='not CDR'):
            bag.write_many(handle, times[:2], [datas[0], b'\0'])
        with pytest.raises(BagError, match='out of range'):
            bag.write_many(handle, [times[0], -1], datas[:2])
        with pytest.raises(BagError, match='out of range'):
            bag.write_many(handle, [times[0], 2**63], datas[:2])
        with pytest.raises(BagError, match='topic_index'):
            bag.write_many([handle], times[:2], datas[:2], topic_index=[0, 1])
        with pytest.raises(BagError):
            bag.write_many(handle, times[:3], datas[:2])
        assert bag.message_count == 0
        bag.write_many(handle, [], [])
        bag.write_many(handle, times[:2], datas[:2], publish_times_ns=[5, 6])
        assert bag.message_count == 2
    with pytest.raises(BagError, match='closed'):
        bag.write_many(handle, times[:1], datas[:1])


@pytest.mark.parametrize('little_endian', [True, False])
def test_joint_state_parser_equals_parse_joint_state(little_endian):
    """Runs of one layout (the cached path) and layout changes, truncations, missing joints."""
    rng = random.Random(11)
    layouts = []
    for _ in range(12):
        names = list(dict.fromkeys(rng.choice(['a', 'needle_insertion', 'rcm_yaw', 'bb', 'c'])
                                   for _ in range(rng.randint(0, 5))))
        layouts.append((names, 'frame' * rng.randint(0, 3),
                        len(names) if rng.random() < 0.85 else 0))
    messages = []
    for _ in range(1500):
        names, frame, npos = layouts[rng.randrange(len(layouts))] if rng.random() < 0.1 \
            else (layouts[0] if not messages else messages[-1][1])
        msg = make_message(
            'sensor_msgs/msg/JointState',
            header=make_header(rng.randint(0, 2**40), frame), name=names,
            position=[rng.uniform(-10, 10) for _ in range(npos)],
            velocity=[rng.uniform(-1, 1) for _ in range(rng.choice([0, len(names)]))])
        data = serialize(msg, 'sensor_msgs/msg/JointState', little_endian=little_endian)
        if rng.random() < 0.02:
            data = data[:rng.randint(16, len(data))]
        messages.append((data, (names, frame, npos)))
    for joint in ['needle_insertion', 'a', 'absent']:
        parse = joint_state_parser(joint)
        for data, _ in messages:
            try:
                expected = parse_joint_state(data, joint)
            except BagError:
                with pytest.raises(BagError):
                    parse(data)
                continue
            assert parse(data) == expected


_BAGS = Path(__file__).resolve().parents[3] / 'bags'
_INTEROP = next((p for p in (Path(__file__).resolve().parents[3].parent / 'shared',
                             Path('/work/shared')) if p.is_dir()), Path('/work/shared'))
# every readable bag (the wrong_rmw one is refused by design: test_bagio checks its message)
_READ_ALL_BAGS = sorted(p for p in [*_BAGS.glob('*'), *(_INTEROP / 'interop-bags').glob('*')]
                        if ((p / 'metadata.yaml').is_file() or p.suffix in ('.mcap', '.db3'))
                        and 'wrong_rmw' not in p.name)


@pytest.mark.parametrize('path', _READ_ALL_BAGS[:24], ids=lambda p: p.name)
def test_read_all_equals_messages(path):
    reader = BagReader(path, on_warning=lambda text: None)
    reader.__enter__()
    try:
        assert reader.read_all() == list(reader.messages())
        topics = sorted(reader.topics)[:2]
        assert reader.read_all(topics) == list(reader.messages(topics))
    finally:
        reader.__exit__(None, None, None)


def test_read_all_of_written_bags(tmp_path):
    """Several chunks and files, equal log times across chunks, one topic filtered."""
    _write(tmp_path / 'a', 'index', n=3000, chunk_size=1500, max_bag_size=40_000)
    with BagReader(tmp_path / 'a') as reader:
        assert reader._bulk(None) is not None
        assert reader.read_all() == list(reader.messages())
        assert reader.read_all(['/clock']) == list(reader.messages(['/clock']))
        with pytest.raises(BagError, match='no topic'):
            reader.read_all(['/nope'])
