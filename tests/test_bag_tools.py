"""Bag tools end to end: bag_recorder, bag_player and process_bag as real processes on real DDS.

Each tool runs through ``ros2 run`` in its own process group (``RosProcess``); the test process
publishes and subscribes in an isolated rclpy context. Bags are checked with the suite's reader
and with third-party readers (``mcap`` + ``mcap_ros2``, ``rerun mcap check``).
"""

from __future__ import annotations

import csv
import math
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest
import yaml
from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from needle_force_estimator.bag import BagError, BagReader, BagWriter
from needle_msgs.msg import CuttingForce, FrictionEstimate, VelocityEstimate

from msg_samples import sample
from ros_harness import ROOT, RosContext, RosProcess, reliable_qos

PKG = 'needle_force_estimator'
# play once the test's listener is matched (a busy core slows discovery past any fixed delay)
LISTENED = ('--wait-for-subscribers', '1', '--delay', '1.0')
# ../shared beside the repository (as CI lays it out), else the workplace's copy
_SHARED = next((p for p in (ROOT.parent / 'shared', Path('/work/shared')) if p.is_dir()),
               Path('/work/shared'))
INTEROP = _SHARED / 'interop-bags'
PARAMS = ROOT / 'install' / PKG / 'share' / PKG / 'config' / 'porcine_tissue.yaml'
N = 30  # messages per topic in the round trip


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def run_tool(executable: str, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Run a tool to completion through ``ros2 run``; stdout and stderr captured apart."""
    return subprocess.run([shutil.which('ros2') or 'ros2', 'run', PKG, executable, *args],
                          capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def own_lines(text: str) -> list[str]:
    """The lines a tool printed, without Fast DDS's shared-memory transport noise."""
    return [line for line in text.splitlines() if line.strip() and 'RTPS_' not in line]


def spin_until(ros: RosContext, predicate: Callable[[], bool], timeout: float, what: str) -> None:
    assert ros.spin_until(predicate, timeout), f'timed out after {timeout} s waiting for {what}'


class RawCollector:
    """Raw (CDR bytes) subscriptions on several topics; bytes kept per topic in arrival order."""

    def __init__(self, node: Node, topics: dict[str, type], depth: int = 500) -> None:
        self.received: dict[str, list[bytes]] = {topic: [] for topic in topics}
        self.subs = [node.create_subscription(cls, topic, self._callback(topic),
                                              reliable_qos(depth), raw=True)
                     for topic, cls in topics.items()]

    def _callback(self, topic: str) -> Callable[[bytes], None]:
        return lambda data: self.received[topic].append(bytes(data))

    def count(self, topic: str) -> int:
        return len(self.received[topic])


def make_sequence() -> dict[str, tuple[type, list[bytes]]]:
    """A known sequence on three topics: String, JointState and a needle_msgs type (CDR bytes)."""
    strings = [String(data=f'message {i}' + '!' * (i % 7)) for i in range(N)]
    joints = [JointState(header=Header(stamp=Time(sec=100 + i, nanosec=7 * i), frame_id='base'),
                         name=['needle_insertion', 'needle_rotation'],
                         position=[1e-3 * i, -0.5 * i], velocity=[0.1, 0.2], effort=[])
              for i in range(N)]
    velocity = [sample('needle_msgs/msg/VelocityEstimate', i) for i in range(N)]
    return {'/bt_rt/chatter': (String, [bytes(serialize_message(m)) for m in strings]),
            '/bt_rt/joint_states': (JointState, [bytes(serialize_message(m)) for m in joints]),
            '/bt_rt/velocity': (VelocityEstimate,
                                [bytes(serialize_message(m)) for m in velocity])}


def publish_and_record(ros: RosContext, bag: Path, sequence: dict[str, tuple[type, list[bytes]]],
                       recorder_args: Sequence[str] = ()) -> RosProcess:
    """Start a recorder on the sequence's topics, publish it all once matched; return it."""
    node = ros.node('bt_publisher')
    pubs = {topic: node.create_publisher(cls, topic, reliable_qos(200))
            for topic, (cls, _) in sequence.items()}
    recorder = RosProcess(PKG, 'bag_recorder', ['-o', str(bag), *recorder_args, *sequence])
    try:
        spin_until(ros, lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()),
                   30.0, f'the recorder to subscribe\n{recorder.output()}')
        for i in range(N):
            for topic, (_, data) in sequence.items():
                pubs[topic].publish(data[i])  # bytes go out as they are: exact payloads
        for pub in pubs.values():
            assert pub.wait_for_all_acked(Duration(seconds=20)), 'recorder did not ack'
        # Acknowledged means in the recorder's reader cache; its executor takes them at once.
        # No event tells the test when it has, so give it a moment before stopping it.
        ros.spin_for(1.0)
    except BaseException:
        recorder.stop()
        raise
    return recorder


def same_cdr(got: Sequence[bytes], published: Sequence[bytes]) -> bool:
    """Equal payloads, allowing only the zero padding DDS adds up to a multiple of 4 bytes."""
    return len(got) == len(published) and all(
        g[:len(p)] == p and g[len(p):] == bytes(len(g) - len(p)) and len(g) - len(p) < 4
        for g, p in zip(got, published, strict=True))


def metadata_counts(bag: Path) -> dict[str, int]:
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {t['topic_metadata']['name']: int(t['message_count'])
            for t in info['topics_with_message_count']}


def bag_payloads(bag: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    with BagReader(bag) as reader:
        for msg in reader.messages():
            out.setdefault(msg.topic, []).append(msg.data)
    return out


# --------------------------------------------------------------------------------------------
# 1-2. round trip: publish -> bag_recorder -> bag -> bag_player -> subscriber; foreign readers
# --------------------------------------------------------------------------------------------


def test_record_play_round_trip(ros: RosContext, tmp_path: Path) -> None:
    """Every published message is recorded once, in order, and replayed with the same bytes."""
    sequence = make_sequence()
    bag = tmp_path / 'roundtrip'
    recorder = publish_and_record(ros, bag, sequence)
    assert recorder.stop() == 0, recorder.output()
    assert 'bag_recorder: wrote 90 messages' in recorder.output(), recorder.output()

    assert metadata_counts(bag) == {topic: N for topic in sequence}
    recorded = bag_payloads(bag)
    for topic, (_, data) in sequence.items():
        assert same_cdr(recorded[topic], data), f'{topic}: recorded bytes differ from published'

    node = ros.node('bt_round_trip_listener')
    collector = RawCollector(node, {topic: cls for topic, (cls, _) in sequence.items()})
    with RosProcess(PKG, 'bag_player', [str(bag), '--rate', '0', *LISTENED,
                                        '--wait-topics', *sequence]) as player:
        spin_until(ros, lambda: all(collector.count(t) >= N for t in sequence), 40.0,
                   f'the replay\n{player.output()}')
        assert player.wait(20.0) == 0, player.output()
    assert 'published 90 messages on 3 topics' in player.output()
    for topic, (_, data) in sequence.items():
        assert collector.received[topic] == recorded[topic], f'{topic}: replay differs from bag'
        assert same_cdr(collector.received[topic], data)


def test_recorded_bag_opens_in_foreign_readers(ros: RosContext, tmp_path: Path) -> None:
    """The recorder's MCAP decodes with mcap_ros2 (needle_msgs too) and passes rerun's check."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    sequence = make_sequence()
    bag = tmp_path / 'foreign'
    recorder = publish_and_record(ros, bag, sequence)
    assert recorder.stop() == 0, recorder.output()
    files = sorted(bag.glob('*.mcap'))
    assert len(files) == 1
    decoded: dict[str, list[Any]] = {}
    with files[0].open('rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for schema, channel, _, message in reader.iter_decoded_messages():
            assert schema.encoding == 'ros2msg'
            decoded.setdefault(channel.topic, []).append(message)
    assert {t: len(m) for t, m in decoded.items()} == {t: N for t in sequence}
    assert [m.data for m in decoded['/bt_rt/chatter']] == [f'message {i}' + '!' * (i % 7)
                                                          for i in range(N)]
    assert [m.position[0] for m in decoded['/bt_rt/joint_states']] == [1e-3 * i
                                                                      for i in range(N)]
    velocities = decoded['/bt_rt/velocity']
    for i, msg in enumerate(velocities):
        want = sample('needle_msgs/msg/VelocityEstimate', i)
        assert (msg.joint, msg.position, msg.velocity_fast, msg.reset) == (
            want.joint, want.position, want.velocity_fast, want.reset)
    rerun = shutil.which('rerun')
    assert rerun is not None, 'rerun CLI not on PATH'
    check = subprocess.run([rerun, 'mcap', 'check', '--full', str(files[0])],
                           capture_output=True, text=True, timeout=60,
                           env={**os.environ, 'CI': '1'})
    assert check.returncode == 0, check.stdout + check.stderr


# --------------------------------------------------------------------------------------------
# 3. a SIGKILLed recorder leaves a bag that --repair makes readable
# --------------------------------------------------------------------------------------------


def test_sigkill_then_repair(ros: RosContext, tmp_path: Path) -> None:
    """After SIGKILL, --repair keeps every message of the finished chunks, in order."""
    sequence = make_sequence()
    bag = tmp_path / 'killed'
    recorder = publish_and_record(ros, bag, sequence, ['--chunk-size', '512',
                                                       '--no-compression'])
    os.killpg(recorder.proc.pid, signal.SIGKILL)
    recorder.proc.wait(timeout=10)
    assert recorder.returncode == -signal.SIGKILL
    with pytest.raises(BagError, match='repair'):  # no footer, no counts yet
        BagReader(bag).open()
    repair = run_tool('bag_recorder', '--repair', str(bag))
    assert repair.returncode == 0, repair.stdout + repair.stderr
    assert 'repaired' in repair.stdout
    counts = metadata_counts(bag)
    recovered = bag_payloads(bag)
    # 512-byte chunks: all but the chunk in progress (at most a few messages) are on disk.
    assert sum(counts.values()) >= 3 * N - 10, counts
    for topic, (_, data) in sequence.items():
        got = recovered.get(topic, [])
        assert counts.get(topic, 0) == len(got)
        assert same_cdr(got, data[:len(got)]), f'{topic}: recovered messages are not a prefix'


# --------------------------------------------------------------------------------------------
# 4. the player's options, and third-party bags
# --------------------------------------------------------------------------------------------

T0 = 1_000 * 1_000_000_000  # first log time of the options bag [ns]
STEP = 500_000_000  # 0.5 s between messages: a 19.5 s bag


@pytest.fixture
def options_bag(tmp_path: Path) -> Path:
    """Two String topics, 40 messages each, one every 0.5 s of log time."""
    path = tmp_path / 'options'
    with BagWriter(path) as writer:
        for topic in ('/bt_opt/a', '/bt_opt/b'):
            writer.add_topic(topic, 'std_msgs/msg/String',
                             qos={'reliability': 'reliable', 'depth': 100})
        for i in range(40):
            for topic in ('/bt_opt/a', '/bt_opt/b'):
                writer.write(topic, T0 + i * STEP,
                             bytes(serialize_message(String(data=f'{topic} {i}'))))
    return path


def texts(collector: RawCollector, topic: str) -> list[str]:
    from rclpy.serialization import deserialize_message
    return [deserialize_message(d, String).data for d in collector.received[topic]]


def test_player_rate_topics_remap_clock(ros: RosContext, options_bag: Path) -> None:
    """--rate 0 plays a 19.5 s bag at once; --topics, --remap pick and rename; /clock advances."""
    node = ros.node('bt_player_listener')
    collector = RawCollector(node, {'/bt_opt/renamed': String, '/bt_opt/a': String,
                                    '/bt_opt/b': String})
    clocks: list[int] = []
    node.create_subscription(Clock, '/clock',
                             lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
                             reliable_qos(100))
    started = time.monotonic()
    with RosProcess(PKG, 'bag_player', [str(options_bag), '--rate', '0', *LISTENED,
                                        '--topics', '/bt_opt/a',
                                        '--remap', '/bt_opt/a:=/bt_opt/renamed']) as player:
        spin_until(ros, lambda: collector.count('/bt_opt/renamed') >= 40, 30.0,
                   f'the replay\n{player.output()}')
        assert player.wait(20.0) == 0, player.output()
        ros.spin_for(0.3)
    assert time.monotonic() - started < 19.5, 'rate 0 did not play as fast as possible'
    assert texts(collector, '/bt_opt/renamed') == [f'/bt_opt/a {i}' for i in range(40)]
    assert collector.count('/bt_opt/a') == 0 and collector.count('/bt_opt/b') == 0
    assert len(clocks) >= 2, 'no /clock'
    assert clocks == sorted(clocks) and clocks[-1] > clocks[0]
    assert T0 <= clocks[0] and clocks[-1] <= T0 + 39 * STEP


def test_player_start_offset_duration(ros: RosContext, options_bag: Path) -> None:
    """--start-offset 5 --duration 5 plays log times [5 s, 10 s) of the bag: messages 10..19."""
    node = ros.node('bt_offset_listener')
    collector = RawCollector(node, {'/bt_opt/a': String, '/bt_opt/b': String})
    with RosProcess(PKG, 'bag_player', [str(options_bag), '--rate', '0', *LISTENED,
                                        '--wait-topics', '/bt_opt/a', '/bt_opt/b',
                                        '--start-offset', '5', '--duration', '5']) as player:
        spin_until(ros, lambda: min(collector.count('/bt_opt/a'),
                                    collector.count('/bt_opt/b')) >= 10, 30.0,
                   f'the replay\n{player.output()}')
        assert player.wait(20.0) == 0, player.output()
        ros.spin_for(0.3)
    for topic in ('/bt_opt/a', '/bt_opt/b'):
        assert texts(collector, topic) == [f'{topic} {i}' for i in range(10, 20)]


def test_player_wait_topics_must_be_played(options_bag: Path) -> None:
    """--wait-topics names a topic the player plays; a misspelt one is refused, with a guess."""
    result = run_tool('bag_player', str(options_bag), '--wait-topics', '/bt_opt/b', '/bt_opt/aa')
    lines = own_lines(result.stdout + result.stderr)
    assert result.returncode == 2, lines
    assert ('bag_player: error: --wait-topics /bt_opt/aa: not a played topic; did you mean '
            '/bt_opt/a?') in lines, lines


def _importable(typename: str) -> bool:
    from needle_common.ros_types import message_class
    return message_class(typename) is not None


def _interop_expectations(name: str) -> tuple[dict[str, tuple[type, int]], list[str]]:
    """Topics that must arrive (class, count), and the skip warnings (one per type) expected."""
    from needle_common.ros_types import message_class
    with BagReader(INTEROP / name, on_warning=lambda text: None) as reader:
        problems = reader.undecodable_types()
        undecodable = {t for u in problems for t in u.topics}
        skipped = [f'skipping {entry}' for entry in problems]
        played: dict[str, tuple[type, int]] = {}
        for topic, info in sorted(reader.topics.items()):
            cls = message_class(info.typename)
            if topic in undecodable:
                continue
            if cls is None:
                skipped.append(f'skipping {topic} ({info.typename})')
            elif info.count and topic not in ('/rosout', '/parameter_events'):
                played[topic] = (cls, info.count)
    return played, skipped


INTEROP_BAGS = sorted(p.name for p in INTEROP.iterdir() if p.is_dir()) if INTEROP.is_dir() else []


def test_interop_bags_are_found_beside_the_repository() -> None:
    # CI lays ../shared out beside the clone: the third-party replays below must run there,
    # not skip because the bags were not found
    if not _SHARED.is_dir():
        pytest.skip(f'no shared folder ({_SHARED}): a checkout without ../shared')
    assert len(INTEROP_BAGS) >= 5, f'{INTEROP}: {INTEROP_BAGS}'


@pytest.mark.skipif(not INTEROP_BAGS, reason='interop bags not available')
@pytest.mark.parametrize('name', INTEROP_BAGS)
def test_player_third_party_bag(ros: RosContext, name: str) -> None:
    """Plays what decodes, skips with one warning per undecodable topic, refuses a bad bag."""
    path = INTEROP / name
    if name == 'rosbag2-mcap-wrong_rmw_test':
        result = run_tool('bag_player', str(path), '--rate', '0')
        lines = own_lines(result.stdout + result.stderr)
        assert result.returncode == 2, lines
        assert lines == [f"bag_player: error: {path}: serialization format 'wrong_format' is "
                         'not supported (only cdr) on /array_topic, /test_topic']
        return
    played, skipped = _interop_expectations(name)
    if name == 'ros2bag_tools-range.bag':
        assert len(skipped) == 1 and '/range (sensor_msgs/msg/Range)' in skipped[0]
    if not played:  # an empty bag, or nothing that decodes here: nothing useful to do
        result = run_tool('bag_player', str(path), '--rate', '0')
        lines = own_lines(result.stdout + result.stderr)
        assert result.returncode == 2, lines
        errors = [line for line in lines if line.startswith('bag_player: error: ')]
        assert len(errors) == 1, lines
        assert ('the bag has no messages' in errors[0]
                or 'nothing to play' in errors[0]), (errors, skipped)
        return
    node = ros.node('bt_interop_listener')
    collector = RawCollector(node, {topic: cls for topic, (cls, _) in played.items()})
    # the player plays once this listener's subscriptions are matched (a busy core slows
    # discovery past any fixed delay)
    with RosProcess(PKG, 'bag_player', [str(path), '--rate', '0', *LISTENED,
                                        '--wait-topics', *played]) as player:
        spin_until(ros, lambda: all(collector.count(t) >= n for t, (_, n) in played.items()),
                   30.0, f'the replay\n{player.output()}')
        assert player.wait(20.0) == 0, player.output()
        output = player.output()
    for topic, (_, count) in played.items():
        assert collector.count(topic) == count, topic
    warnings = [line for line in own_lines(output) if 'warn' in line.lower()
                and 'embedded definition of' not in line]
    for entry in skipped:
        hits = [line for line in warnings if entry in line]
        assert len(hits) == 1, f'{entry}: expected one warning naming topic and type, got\n' \
            + '\n'.join(warnings)
    assert len(warnings) == len(skipped), '\n'.join(warnings)
    assert 'published' in output


# --------------------------------------------------------------------------------------------
# 5. process_bag
# --------------------------------------------------------------------------------------------

ESTIMATE_TOPICS = ('/needle/velocity', '/needle/friction', '/needle/cutting_force')


def _decoded(bag: Path, topic: str) -> list[Any]:
    with BagReader(bag) as reader:
        return [reader.decode(m) for m in reader.messages([topic])]


def _stamp(msg: Any) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _fields(msg: Any) -> dict[str, Any]:
    return {name: getattr(msg, name) for name in msg.__dataclass_fields__
            if name not in ('header', '__msgtype__')}


def _differences(live: Any, offline: Any) -> list[str]:
    """Fields that differ by more than 1e-9 relative (NaN equals NaN)."""
    a, b = _fields(live), _fields(offline)
    assert a.keys() == b.keys()
    out = []
    for key, x in a.items():
        y = b[key]
        if isinstance(x, float):
            same = (math.isnan(x) and math.isnan(y)) or math.isclose(x, y, rel_tol=1e-9,
                                                                     abs_tol=1e-12)
        else:
            same = x == y
        if not same:
            out.append(f'{key} live {x!r} offline {y!r}')
    return out


def _assert_same(name: str, live: Any, offline: Any) -> None:
    diff = _differences(live, offline)
    assert not diff, f'{name} at stamp {_stamp(live)}: ' + '; '.join(diff)


@pytest.fixture(scope='module')
def live_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short porcine_tissue insertion: simulator + the three live nodes, recorded."""
    bag = tmp_path_factory.mktemp('live') / 'live'
    sim_time = ['-p', 'use_sim_time:=true']
    params = [*sim_time, '--params-file', str(PARAMS)]
    nodes = [RosProcess(PKG, exe, ros_args=params)
             for exe in ('velocity_observer', 'friction_estimator', 'cutting_estimator')]
    nodes.append(RosProcess(PKG, 'bag_recorder', ['-o', str(bag), '-e', '^/needle/'],
                            ros_args=sim_time))
    try:
        with RosContext() as ros:
            node = ros.node('bt_live_watch')
            # observer, friction, cutting and recorder subscribed where they should be
            wanted = {'/needle/velocity': 3, '/needle/friction': 2, '/needle/cutting_force': 2}
            spin_until(ros, lambda: all(node.count_subscribers(t) >= n
                                        for t, n in wanted.items()), 40.0,
                       'the live nodes and the recorder\n'
                       + '\n'.join(p.output()[-800:] for p in nodes))
        sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            *sim_time, '-p', 'preset:=porcine_tissue', '-p', 'real_time_factor:=1.0',
            '-p', 'wait_for_subscribers:=2', '-p', 'start_delay:=0.5',
            '-p', 'profile.depth:=0.02', '-p', 'profile.speed:=0.0254',
            '-p', 'profile.hold_time:=0.5', '-p', 'exit_at_end:=true'])
        nodes.append(sim)
        assert sim.wait(60.0) == 0, sim.output()
        time.sleep(1.0)  # the last estimates reach the recorder (no end-of-run event to wait on)
    finally:
        codes = {proc.cmd[3]: proc.stop(timeout=60.0) for proc in reversed(nodes)}
    recorder = nodes[3]
    assert codes['bag_recorder'] == 0, f'bag_recorder exited {codes}:\n{recorder.output()[-3000:]}'
    return bag


def test_process_bag_matches_live_nodes(live_run: Path, tmp_path: Path) -> None:
    """Offline estimates equal the live nodes' sample by sample where the live run lost nothing.

    Compared: every velocity sample; friction and cutting samples up to the detected tissue
    entry, cutting ones only where the live node had the estimate at the wrench stamp in time
    (``estimate_age`` 0: not held past ``max_wait``). After the entry the live friction depends
    on how fast the puncture travels cutting_estimator -> friction_estimator (a feedback over
    the middleware) and is not reproducible sample by sample; see the report in the test log.
    """
    out = tmp_path / 'offline'
    result = run_tool('process_bag', str(live_run), str(out), '--params-file', str(PARAMS),
                      '--quiet', '--causal')
    assert result.returncode == 0, result.stdout + result.stderr
    joints = _decoded(live_run, '/needle/joint_states')
    wrenches = _decoded(live_run, '/needle/wrench')
    assert len(joints) > 1000 and len(wrenches) > 200
    joint_stamps = [_stamp(m) for m in joints]
    wrench_stamps = [_stamp(m) for m in wrenches]
    # Joint samples are 1 ms apart: the first gap is where the recorded inputs stop being whole.
    gaps = [i for i in range(1, len(joint_stamps))
            if joint_stamps[i] - joint_stamps[i - 1] != 1_000_000]
    complete_until = joint_stamps[gaps[0] - 1] if gaps else joint_stamps[-1]
    offline_friction = {_stamp(m): m for m in _decoded(out, '/needle/friction')}
    entry = min((t for t, m in offline_friction.items() if m.contact_length > 0),
                default=complete_until + 1)
    # The puncture detector's state depends on every estimate it got; a live estimate held past
    # max_wait (load) can move the detection by a sample, so compare up to the first detection.
    punctures = [_stamp(m) for path in (live_run, out)
                 for m in _decoded(path, '/needle/cutting_force') if m.puncture_count > 0]
    # The live friction node applies the entry when the puncture reaches it over the
    # middleware; on a busy core it lags, so the entry lands on earlier velocity stamps.
    live_contact = [_stamp(m) for m in _decoded(live_run, '/needle/friction')
                    if m.contact_length > 0]
    entry = min([entry, *punctures, *live_contact[:1]])
    report = []
    for topic in ESTIMATE_TOPICS:
        live = {_stamp(m): m for m in _decoded(live_run, topic)}
        offline = {_stamp(m): m for m in _decoded(out, topic)}
        inputs = wrench_stamps if topic.endswith('cutting_force') else joint_stamps
        # where the live node had every input up to the stamp (its state depends on them all)
        stamps = []
        for stamp in inputs:
            if stamp > complete_until or stamp not in live:
                break
            stamps.append(stamp)
        # Sensor topics are best effort: a loaded machine may lose some; compare up to there.
        assert len(stamps) >= min(200, len(inputs) // 4), \
            f'{topic}: live run lost inputs early ({len(stamps)} of {len(inputs)} complete)'
        if not topic.endswith('velocity'):
            stamps = [t for t in stamps if t < entry]
        if topic.endswith('cutting_force'):
            stamps = [t for t in stamps if live[t].estimate_age == 0.0]
        assert stamps, topic
        for stamp in stamps:
            assert stamp in offline, f'{topic}: no offline estimate at {stamp}'
            _assert_same(topic, live[stamp], offline[stamp])
        after = [t for t in live if t in offline and t >= entry]
        differing = sum(1 for t in after if _differences(live[t], offline[t]))
        report.append(f'{topic}: {len(stamps)} samples equal; {differing} of {len(after)} '
                      f'after the entry at {entry * 1e-9:.3f} s differ')
    print('\n'.join(report))


def test_process_bag_csv_and_output_bag(live_run: Path, tmp_path: Path) -> None:
    """--csv has one row per wrench sample; the output bag holds the inputs plus the estimates."""
    out = tmp_path / 'processed'
    table = tmp_path / 'cutting.csv'
    result = run_tool('process_bag', str(live_run), str(out), '--params-file', str(PARAMS),
                      '--csv', str(table), '--quiet')
    assert result.returncode == 0, result.stdout + result.stderr
    with BagReader(live_run) as reader:
        input_topics = dict(reader.topics)
    with table.open() as handle:
        rows = list(csv.DictReader(handle))
    wrenches = _decoded(live_run, '/needle/wrench')
    assert len(rows) == len(wrenches) == input_topics['/needle/wrench'].count
    assert [float(r['stamp [s]']) for r in rows] == pytest.approx(
        [_stamp(m) * 1e-9 for m in wrenches], abs=1e-9)
    assert [float(r['force_z [N]']) for r in rows] == [m.wrench.force.z for m in wrenches]
    with BagReader(out) as reader:
        topics = reader.topics
        assert set(topics) == set(input_topics) | set(ESTIMATE_TOPICS)
        for name, info in input_topics.items():
            if name not in ESTIMATE_TOPICS:
                assert topics[name].count == info.count, name
        assert topics['/needle/cutting_force'].count == len(wrenches)
        assert topics['/needle/velocity'].count == input_topics['/needle/joint_states'].count
        stamps = [m.timestamp_ns for m in reader.messages()]
        assert stamps == sorted(stamps)
        for topic, cls in (('/needle/velocity', VelocityEstimate),
                           ('/needle/friction', FrictionEstimate),
                           ('/needle/cutting_force', CuttingForce)):
            first = next(reader.messages([topic]))
            from rclpy.serialization import deserialize_message
            msg = deserialize_message(first.data, cls)  # the rclpy type reads it
            assert msg.header.frame_id == reader.decode(first).header.frame_id


def test_process_bag_errors(tmp_path: Path) -> None:
    """A missing bag, a non-bag directory and a bag without a wrench: exit 2, one error line."""
    not_a_bag = tmp_path / 'plain'
    not_a_bag.mkdir()
    (not_a_bag / 'notes.txt').write_text('hello')
    no_wrench = tmp_path / 'joints_only'
    with BagWriter(no_wrench) as writer:
        writer.add_topic('/needle/joint_states', 'sensor_msgs/msg/JointState')
        writer.write('/needle/joint_states', 1, bytes(serialize_message(JointState(
            name=['needle_insertion'], position=[0.0]))))
    cases = {tmp_path / 'missing': 'no such bag',
             not_a_bag: 'not a rosbag2 bag',
             no_wrench: 'no topic /needle/wrench'}
    for bag, reason in cases.items():
        result = run_tool('process_bag', str(bag), str(tmp_path / f'{bag.name}_out'))
        lines = own_lines(result.stdout + result.stderr)
        assert result.returncode == 2, lines
        assert len(lines) == 1 and lines[0].startswith('process_bag: error: '), lines
        assert reason in lines[0], lines
        assert not (tmp_path / f'{bag.name}_out').exists()



def _estimate_bytes(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    with BagReader(bag) as reader:
        return {topic: [(m.timestamp_ns, m.data) for m in reader.messages([topic])]
                for topic in ESTIMATE_TOPICS}


def test_process_bag_many_bags_on_dask(tmp_path: Path) -> None:
    """A folder of two short bags and a broken one, on a LocalCluster of two workers.

    Each good bag's output (OUT/<name>) holds the same estimates as process_bag on that bag
    alone; the broken bag is reported by name, the others are still done, and the exit code
    says that one failed.
    """
    folder = tmp_path / 'recordings'
    folder.mkdir()
    names = ('velocity_modulated', 'insert_25mm_s')
    for name in names:
        shutil.copytree(ROOT / 'bags' / name, folder / name)
    broken = folder / 'broken'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: [not, a, bag]\n')
    out = tmp_path / 'out'
    result = run_tool('process_bag', str(folder), str(out), '--workers', '2', '--quiet',
                      timeout=240.0)
    lines = own_lines(result.stdout + result.stderr)
    assert result.returncode == 2, lines
    errors = [line for line in lines if line.startswith('process_bag: error: ')]
    assert len(errors) == 1 and errors[0].startswith('process_bag: error: broken: '), lines
    assert any('3 bags, 2 done, 1 failed (broken)' in line for line in lines), lines
    assert sorted(p.name for p in out.iterdir()) == sorted(names)
    for name in names:
        alone = tmp_path / f'{name}_alone'
        single = run_tool('process_bag', str(folder / name), str(alone), '--quiet')
        assert single.returncode == 0, single.stdout + single.stderr
        assert _estimate_bytes(out / name) == _estimate_bytes(alone), name


def test_process_bag_on_an_existing_scheduler(tmp_path: Path) -> None:
    """--scheduler ADDRESS: the bags run on a cluster the caller started; --csv per bag."""
    from distributed import LocalCluster

    bags = [ROOT / 'bags' / 'velocity_modulated', ROOT / 'bags' / 'insert_25mm_s']
    out, tables = tmp_path / 'out', tmp_path / 'csv'
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        result = run_tool('process_bag', *map(str, bags), str(out), '--scheduler',
                          cluster.scheduler_address, '--csv', str(tables), '--quiet',
                          timeout=240.0)
    lines = own_lines(result.stdout + result.stderr)
    assert result.returncode == 0, lines
    assert any('2 bags, 2 done, 0 failed' in line for line in lines), lines
    for bag in bags:
        with BagReader(bag) as reader:
            wrenches = reader.topics['/needle/wrench'].count
        with BagReader(out / bag.name) as reader:
            assert reader.topics['/needle/cutting_force'].count == wrenches
        with (tables / f'{bag.name}.csv').open() as handle:
            assert len(list(csv.DictReader(handle))) == wrenches
