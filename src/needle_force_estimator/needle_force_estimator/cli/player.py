"""``bag_player``: play a rosbag2 bag (MCAP or sqlite3) onto the ROS graph, with ``/clock``.

    ros2 run needle_force_estimator bag_player BAG [--rate R] [--loop] [--start-offset S]
        [--duration S] [--topics T ...] [--remap FROM:=TO ...] [--no-clock] [--delay S]

Relative timing is preserved and scaled by ``--rate`` (0 = as fast as possible); ``/clock``
carries the bag's log time so nodes with ``use_sim_time`` follow the replay. Each topic is
published with its recorded QoS (the first offered profile). Messages go out as the recorded CDR
bytes. A topic whose type cannot be imported here, or whose recorded definition does not decode
with the installed one (a type changed between distros), is skipped with one warning naming
topic and type; the rest still plays.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from needle_common.ros_types import message_class, qos_from_dict

from ..bag import BagError, BagReader
from .help_format import DefaultsHelpFormatter

# Seconds to wait at the end for subscribers to acknowledge the reliable samples.
ACK_TIMEOUT = 5.0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='bag_player', description=__doc__.split('\n')[0],
                                     formatter_class=DefaultsHelpFormatter)
    parser.add_argument('bag', help='rosbag2 directory (MCAP or sqlite3), .mcap or .db3 file')
    parser.add_argument('--rate', type=float, default=1.0, help='playback rate; 0 = max speed')
    parser.add_argument('--loop', action='store_true', help='play again from the start')
    parser.add_argument('--start-offset', type=float, default=0.0, help='skip the first S s')
    parser.add_argument('--duration', type=float, default=0.0, help='play only S s (0 = all)')
    parser.add_argument('--topics', nargs='+', default=None, help='play only these topics')
    parser.add_argument('--remap', nargs='+', default=[], metavar='FROM:=TO',
                        help='publish topic FROM under the name TO')
    parser.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    parser.add_argument('--delay', type=float, default=0.5,
                        help='seconds to wait before playing (lets subscribers connect)')
    parser.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                        help='before the delay, wait (up to 60 s) until a topic played has at '
                        'least N subscribers, i.e. a listener is connected (0: do not wait)')
    parser.add_argument('--wait-topics', nargs='+', default=[], metavar='TOPIC',
                        help='wait until each of these played topics (bag or remapped name) '
                        'has N subscribers (N of --wait-for-subscribers, else 1), e.g. the '
                        'inputs of the node under test while another listener has the truth')
    return parser


def same_fields(msgdef: str | None, cls: Any) -> bool:
    """Whether a recorded ``ros2msg`` definition has the installed class's fields, in order.

    (No embedded definition: assumed the same, as before.)
    """
    if not msgdef:
        return True
    names = []
    for line in msgdef.split('\n=====')[0].splitlines():
        text = line.split('#', 1)[0].strip()
        parts = text.split()
        if len(parts) >= 2 and '=' not in text:
            names.append(parts[1])
    return names == list(cls.get_fields_and_field_types())


def as_installed(decoded: Any, cls: Any) -> Any:
    """A decoded message (the bag's definition) as an instance of the installed ``cls``.

    Fields both have are copied (nested messages likewise), the others keep their defaults.
    """
    out = cls()
    for name, kind in cls.get_fields_and_field_types().items():
        if not hasattr(decoded, name):
            continue
        value = getattr(decoded, name)
        if hasattr(value, '__dataclass_fields__'):
            nested = message_class(kind.replace('/', '/msg/', 1) if '/msg/' not in kind
                                   else kind)
            value = as_installed(value, nested) if nested is not None else value
        elif hasattr(value, 'tolist'):
            value = value.tolist()
        setattr(out, name, value)
    return out


class BagPlayerNode(Node):
    """Publishers per playable topic; a thread plays the messages in log-time order."""

    def __init__(self, args: argparse.Namespace, reader: BagReader,
                 **kwargs: Any) -> None:
        """Create the publishers (skipping what cannot be played) and start playing."""
        super().__init__('bag_player', **kwargs)
        self.args = args
        self.reader = reader
        remaps = {}
        for item in args.remap:
            source, sep, target = item.partition(':=')
            if not sep or not source or not target:
                raise SystemExit(f'bag_player: error: --remap {item!r}: expected FROM:=TO')
            remaps[source] = target
        selected = set(args.topics) if args.topics else set(reader.topics)
        unknown = selected - set(reader.topics)
        for topic in sorted(unknown):
            from needle_common.params import closest_name
            guess = closest_name(topic, reader.topics)
            self.get_logger().warning(f'{topic}: not in the bag'
                                      + (f'; did you mean {guess}?' if guess else ''))
        problems = reader.undecodable_types()
        undecodable = {t for u in problems for t in u.topics}
        for entry in problems:
            self.get_logger().warning(f'skipping {entry}')
        self.publishers_by_topic: dict[str, Any] = {}
        #: topics whose recorded definition differs from the installed type's: their class
        self.upgrades: dict[str, Any] = {}
        for topic in sorted(selected & set(reader.topics)):
            info = reader.topics[topic]
            if topic in undecodable:
                continue
            cls = message_class(info.typename)
            if cls is None:
                self.get_logger().warning(f'skipping {topic} ({info.typename}): the type is '
                                          'not installed here')
                continue
            qos = qos_from_dict(info.qos[0] if info.qos else {})
            self.publishers_by_topic[topic] = self.create_publisher(
                cls, remaps.get(topic, topic), qos)
            if not same_fields(info.msgdef, cls):
                # recorded before the type gained fields (or lost some): each message is
                # decoded with the bag's definition and published as the installed type, the
                # fields it lacks at their defaults
                self.upgrades[topic] = cls
                self.get_logger().info(
                    f'{topic}: recorded with another definition of {info.typename}; played as '
                    'the installed one (fields it lacks at their defaults: 0, empty)')
        self.clock_pub = None
        if args.no_clock and '/clock' in self.publishers_by_topic:
            del self.publishers_by_topic['/clock']  # --no-clock: not the recorded one either
            self.get_logger().info('--no-clock: not playing the recorded /clock')
        elif '/clock' in self.publishers_by_topic:
            # the bag carries its own /clock (a sim-time recording): play that one only, so
            # /clock has one publisher
            self.get_logger().info('playing the recorded /clock; not publishing another')
        elif not args.no_clock:
            self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.wait_topics = self._wait_topics(args.wait_topics)
        # --wait-topics alone waits for one listener on each
        self.wanted = max(args.wait_for_subscribers, 1 if self.wait_topics else 0)
        self.played = 0
        self.finished = False
        from needle_common.diagnostics import NodeDiagnostics
        from needle_common.ros_support import DropCounter
        self.diagnostics = NodeDiagnostics(self, {}, DropCounter(self), values=lambda: {
            'messages published': self.played, 'topics': len(self.publishers_by_topic)})
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name='bag_player', daemon=True)
        self._thread.start()

    def _wait_topics(self, names: list[str]) -> list[str]:
        """The played topics (bag names) that --wait-topics names by bag or remapped name."""
        published = {pub.topic_name: topic for topic, pub in self.publishers_by_topic.items()}
        topics = []
        for name in names:
            topic = name if name in self.publishers_by_topic else published.get(name)
            if topic is None:
                from needle_common.params import closest_name
                guess = closest_name(name, [*self.publishers_by_topic, *published])
                raise SystemExit(f'bag_player: error: --wait-topics {name}: not a played topic'
                                 + (f'; did you mean {guess}?' if guess else ''))
            topics.append(topic)
        return topics

    def _subscribed(self) -> bool:
        if self.wait_topics:  # each named topic has its listeners
            return all(self.publishers_by_topic[topic].get_subscription_count() >= self.wanted
                       for topic in self.wait_topics)
        return any(pub.get_subscription_count() >= self.wanted
                   for topic, pub in self.publishers_by_topic.items() if topic != '/clock')

    def _play(self) -> None:
        try:
            deadline = time.monotonic() + 60.0
            while self.wanted > 0 and not self._subscribed():
                if self._stop.wait(0.05):
                    return
                if time.monotonic() > deadline:
                    self.get_logger().warning(
                        f'fewer than {self.wanted} subscriber(s) after 60 s; '
                        'playing anyway')
                    break
            if self._stop.wait(self.args.delay):
                return
            while not self._stop.is_set():
                self._play_once()
                if not self.args.loop:
                    break
            self._wait_for_acks()
        except Exception as exc:  # noqa: BLE001 - reported, then the node stops
            if rclpy.ok(context=self.context) and not self._stop.is_set():
                self.get_logger().fatal(f'playback failed: {exc!r}')
        self.finished = True

    def _wait_for_acks(self) -> None:
        # The process exits when playing ends: without this, reliable samples still in flight
        # die with their publisher and a fast replay loses its tail.
        deadline = time.monotonic() + ACK_TIMEOUT
        for pub in (*self.publishers_by_topic.values(), self.clock_pub):
            if pub is None or pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                continue
            remaining = deadline - time.monotonic()
            if self._stop.is_set() or remaining <= 0:
                return
            pub.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9)))

    def _play_once(self) -> None:
        reader, args = self.reader, self.args
        start = reader.start_time
        if start is None or not self.publishers_by_topic:
            return
        begin = start + int(args.start_offset * 1e9)
        stop = begin + int(args.duration * 1e9) if args.duration > 0 else None
        wall0 = time.monotonic()
        clock = Clock()
        for msg in reader.messages(list(self.publishers_by_topic), start_ns=begin,
                                   stop_ns=stop):
            if self._stop.is_set() or not rclpy.ok(context=self.context):
                return
            if args.rate > 0:
                ahead = wall0 + (msg.timestamp_ns - begin) * 1e-9 / args.rate - time.monotonic()
                if ahead > 2e-4:
                    time.sleep(ahead)
            if self.clock_pub is not None:
                clock.clock = Time(sec=msg.timestamp_ns // 1_000_000_000,
                                   nanosec=msg.timestamp_ns % 1_000_000_000)
                self.clock_pub.publish(clock)
            upgrade = self.upgrades.get(msg.topic)
            if upgrade is None:
                self.publishers_by_topic[msg.topic].publish(msg.data)
            else:
                self.publishers_by_topic[msg.topic].publish(
                    as_installed(reader.decode(msg), upgrade))
            self.played += 1

    def close(self) -> None:
        """Stop playing and report."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        print(f'bag_player: published {self.played} messages on '
              f'{len(self.publishers_by_topic)} topics', file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator bag_player``."""
    args_in = sys.argv[1:] if argv is None else argv
    ros_args: list[str] = []
    if '--ros-args' in args_in:
        i = args_in.index('--ros-args')
        args_in, ros_args = args_in[:i], args_in[i:]
    args = _parser().parse_args(args_in)
    if args.rate < 0:
        print('bag_player: error: --rate must be >= 0', file=sys.stderr)
        return 2
    def warn(text: str) -> None:
        # Undecodable types are reported once, by the node, as the topics it skips.
        if ': cannot decode ' not in text:
            print(f'bag_player: warning: {text}', file=sys.stderr)

    try:
        reader = BagReader(args.bag, on_warning=warn)
        reader.open()
    except BagError as exc:
        print(f'bag_player: error: {exc}', file=sys.stderr)
        return 2
    if reader.message_count == 0:
        print(f'bag_player: error: {args.bag}: the bag has no messages', file=sys.stderr)
        reader.close()
        return 2
    undecodable = {t for u in reader.undecodable_types() for t in u.topics}
    playable = [t for t, info in reader.topics.items()
                if t not in undecodable and message_class(info.typename) is not None]
    if not playable:
        types = ', '.join(f'{t} ({info.typename})' for t, info in sorted(reader.topics.items()))
        print(f'bag_player: error: {args.bag}: nothing to play, no message type of the bag is '
              f'installed here: {types}', file=sys.stderr)
        reader.close()
        return 2
    if args.topics:
        present = set(args.topics) & set(reader.topics)
        if not present:
            from needle_common.params import closest_name
            hints = [f'{t} (did you mean {g}?)' if (g := closest_name(t, reader.topics)) else t
                     for t in args.topics]
            print(f'bag_player: error: --topics {", ".join(hints)}: none is in {args.bag} '
                  f'(topics: {", ".join(sorted(reader.topics))})', file=sys.stderr)
            reader.close()
            return 2
    from needle_common.ros_support import spin
    try:
        return spin(lambda: BagPlayerNode(args, reader), ['bag_player', *ros_args])
    finally:
        reader.close()


if __name__ == '__main__':
    sys.exit(main())
