"""The published reference bags (bags/<name>/, made by tools/make_reference_bags.py).

No ROS graph: the bags are read with needle_force_estimator.bag and one short bag is
regenerated into a temporary directory and compared byte for byte with the committed one.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from needle_force_estimator.bag import BagReader, make_message, serialize

ROOT = Path(__file__).resolve().parent.parent
BAG_DIR = ROOT / 'bags'


def _load_tool():
    path = ROOT / 'tools' / 'make_reference_bags.py'
    spec = importlib.util.spec_from_file_location('make_reference_bags', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look the module up while building
    spec.loader.exec_module(module)
    return module


mrb = _load_tool()
NAMES = [spec.name for spec in mrb.BAGS]
EXPECTED_TYPES = {name: typename for name, typename, _ in mrb.TOPICS}
SLOW_TOPICS = (mrb.WRENCH_TOPIC, mrb.TRUTH_TOPIC, mrb.POSE_TOPIC, mrb.CLOCK_TOPIC)
FRAMES = {mrb.JOINT_TOPIC: '', mrb.WRENCH_TOPIC: 'ft_sensor', mrb.TRUTH_TOPIC: 'ft_sensor',
          mrb.POSE_TOPIC: 'rcm'}
SAMPLE = 300  # messages decoded per topic at the start, the middle and the end


def _shortest() -> str:
    durations = {s.name: mrb.Simulator(s.parameters()).duration for s in mrb.BAGS}
    return min(durations, key=durations.get)


def test_every_reference_bag_is_there():
    have = sorted(p.parent.name for p in BAG_DIR.glob('*/metadata.yaml'))
    assert sorted(NAMES) == [n for n in have if n in NAMES], have
    assert (BAG_DIR / 'README.md').is_file()


@pytest.fixture(scope='module', params=NAMES)
def bag(request):
    path = BAG_DIR / request.param
    if not (path / 'metadata.yaml').is_file():
        pytest.fail(f'{path} missing: run tools/make_reference_bags.py')
    spec = mrb.BAGS_BY_NAME[request.param]
    with BagReader(path) as reader:
        yield spec, reader


def test_topics_counts_and_qos(bag):
    spec, reader = bag
    topics = reader.topics
    assert {n: t.typename for n, t in topics.items()} == EXPECTED_TYPES
    assert reader.storage_identifier == 'mcap' and reader.ros_distro == 'jazzy'
    sim = mrb.Simulator(spec.parameters())
    steps = round(sim.duration / sim.dt)
    joints = topics[mrb.JOINT_TOPIC].count
    duration_s = reader.duration / 1e9
    rate = 1000 / spec.joint_decimation  # 1 kHz, or a 500 Hz robot's
    assert abs(joints - duration_s * rate) <= 1  # over the bag's span
    assert joints == steps // spec.joint_decimation
    for name in SLOW_TOPICS:
        assert topics[name].count == steps // sim.config.wrench_decimation, name
    # simulated time from 0: the first joint state at its first publishing step
    assert reader.start_time == round(sim.dt * 1e9) * spec.joint_decimation
    assert reader.end_time == steps * round(sim.dt * 1e9)
    for name, _, qos in mrb.TOPICS:
        (offered,) = topics[name].qos
        assert offered['reliability'] == 'reliable' and offered['history'] == 'keep_last'
        assert offered['depth'] == qos['depth'] == (100 if name in (
            mrb.JOINT_TOPIC, mrb.WRENCH_TOPIC, mrb.TRUTH_TOPIC) else 10)


def _windows(spec, reader, topic):
    start, end = reader.start_time, reader.end_time
    mid = (start + end) // 2
    sim = mrb.Simulator(spec.parameters()).config
    step = round(sim.dt * 1e9)
    rate = step * (spec.joint_decimation if topic == mrb.JOINT_TOPIC else sim.wrench_decimation)
    for lo in (start, mid, end - SAMPLE * rate):
        yield from reader.messages([topic], start_ns=max(lo, start), stop_ns=lo + SAMPLE * rate)


@pytest.mark.parametrize('topic', list(EXPECTED_TYPES))
def test_sample_decodes(bag, topic):
    spec, reader = bag
    n = 0
    last = -1
    for message in _windows(spec, reader, topic):
        msg = reader.decode(message)
        assert msg is not None, (topic, message.timestamp_ns)
        stamp = msg.clock if topic == mrb.CLOCK_TOPIC else msg.header.stamp
        assert stamp.sec * 1_000_000_000 + stamp.nanosec == message.timestamp_ns
        assert message.timestamp_ns > last
        last = message.timestamp_ns
        if topic in FRAMES:
            assert msg.header.frame_id == FRAMES[topic]
        if topic == mrb.JOINT_TOPIC:
            assert list(msg.name) == list(mrb.JOINT_NAMES)
            assert len(msg.position) == 5 and np.isfinite(msg.position).all()
            assert len(msg.velocity) == 0 and len(msg.effort) == 0
        elif topic == mrb.TRUTH_TOPIC:
            assert 0 <= msg.phase <= 5 and np.isfinite(msg.tip_depth)
        elif topic == mrb.POSE_TOPIC:
            q = msg.pose.orientation
            assert abs(q.x**2 + q.y**2 + q.z**2 + q.w**2 - 1.0) < 1e-9
        n += 1
    assert n >= 2 * SAMPLE


def _random_columns(typename, n, rng):
    _, numeric, _ = mrb._compile(mrb.LAYOUTS[typename])
    cols = {}
    for name, kind, _ in numeric:
        if name.startswith('stamp.'):
            continue
        if kind == 'f8':
            cols[name] = rng.normal(size=n) * 10.0 ** rng.integers(-6, 3, size=n)
        elif kind == 'u1':
            cols[name] = rng.integers(0, 6, size=n)
        elif kind == 'b1':
            cols[name] = rng.integers(0, 2, size=n).astype(bool)
    return cols


def _nested(cols, i):
    out: dict = {}
    for name, values in cols.items():
        if '[' in name:
            key, idx = name[:-1].split('[')
            out.setdefault(key, {})[int(idx)] = float(values[i])
            continue
        parts = name.split('.')
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        value = values[i]
        node[parts[-1]] = (bool(value) if isinstance(value, np.bool_) else
                           int(value) if isinstance(value, np.integer) else float(value))
    for key, value in list(out.items()):
        if isinstance(value, dict) and value and all(isinstance(k, int) for k in value):
            out[key] = [value[k] for k in sorted(value)]
    return out


@pytest.mark.parametrize('typename', list(mrb.LAYOUTS))
def test_fixed_layout_encoder_matches_serialize(typename):
    rng = np.random.default_rng(7)
    n = 40
    stamps = np.concatenate([[0, 1, 999_999_999, 1_000_000_000],
                             rng.integers(0, 2**40, size=n - 4)])
    cols = _random_columns(typename, n, rng)
    rows = mrb.encode_columns(typename, cols, stamps)
    frame = {mrb.JOINT_TYPE: '', mrb.WRENCH_TYPE: 'ft_sensor', mrb.TRUTH_TYPE: 'ft_sensor',
             mrb.POSE_TYPE: 'rcm'}
    for i in range(n):
        values = _nested(cols, i)
        sec, nanosec = divmod(int(stamps[i]), 1_000_000_000)
        if typename == mrb.CLOCK_TYPE:
            values['clock'] = {'sec': sec, 'nanosec': nanosec}
        else:
            values['header'] = {'stamp': {'sec': sec, 'nanosec': nanosec},
                                'frame_id': frame[typename]}
        if typename == mrb.JOINT_TYPE:
            values['name'] = list(mrb.JOINT_NAMES)
        reference = serialize(make_message(typename, values), typename)
        assert rows[i].tobytes() == reference, (typename, i)


def test_regenerates_bit_identically(tmp_path):
    name = _shortest()
    committed = BAG_DIR / name
    result = mrb.make_bag(name, tmp_path)
    assert result.seconds < 30
    made = sorted(p.name for p in result.path.iterdir())
    assert made == sorted(p.name for p in committed.iterdir())
    for file in made:
        assert (result.path / file).read_bytes() == (committed / file).read_bytes(), file


def test_readme_table_is_current():
    """bags/README.md's table of the set is what make_reference_bags.py --table prints."""
    assert mrb.set_table(BAG_DIR) in (BAG_DIR / 'README.md').read_text(), \
        'bags/README.md is not current: python tools/make_reference_bags.py --table'


def test_truth_versions_decode_with_their_definitions():
    """The first set keeps InsertionTruth as first published; the spin bags carry its spin fields.

    ``truth_v1`` reproduces the definition and hash the first set was recorded with, and the
    reader decodes those bags with it (no spin fields), the spin bags with today's definition.
    """
    v1_layout, v1_text, v1_hash = mrb.truth_v1()
    assert [name for name, _, _ in v1_layout][-1] == mrb.TRUTH_V1_LAST
    for spec in mrb.BAGS:
        with BagReader(BAG_DIR / spec.name) as reader:
            info = reader.topics[mrb.TRUTH_TOPIC]
            msg = reader.decode(next(reader.messages([mrb.TRUTH_TOPIC])))
            assert msg is not None and not reader.undecodable_types(), spec.name
            if spec.truth_version == 1:
                assert (info.msgdef, info.type_hash) == (v1_text, v1_hash), spec.name
                assert not hasattr(msg, 'friction_torque')
            else:
                assert info.msgdef != v1_text and info.type_hash != v1_hash, spec.name
                assert {'tangential_friction_force', 'friction_torque',
                        'needle_spin_rate'} <= set(msg.__dataclass_fields__)


def test_spin_bags_carry_the_friction_torque():
    """On the spinning bags torque.z is the truth's friction torque plus the sensor's noise."""
    for name in ('insert_porcine_spin', 'insert_porcine_spin_oscillating'):
        with BagReader(BAG_DIR / name) as reader:
            decode = reader.decoder(mrb.TRUTH_TYPE)
            truth = [decode(m.data) for m in reader.messages([mrb.TRUTH_TOPIC])]
            wrench = [reader.decode(m) for m in reader.messages([mrb.WRENCH_TOPIC])]
        torque = np.array([m.friction_torque for m in truth])
        spin = np.array([m.needle_spin_rate for m in truth])
        measured = np.array([w.wrench.torque.z for w in wrench])
        assert np.abs(spin).max() == pytest.approx(4 * np.pi, rel=0.01)
        assert torque.max() > 5e-4  # N m
        assert np.sqrt(np.mean((measured - torque) ** 2)) < 1e-4  # noise, bias, resolution
