"""``bag_recorder``: record topics to a rosbag2 bag (MCAP storage, zstd chunks).

    ros2 run needle_force_estimator bag_recorder -o BAG [-a | TOPIC ... | -e REGEX]
        [--max-bag-size BYTES] [--max-bag-duration S] [--no-compression] [--chunk-size BYTES]
        [--duration S]
    ros2 run needle_force_estimator bag_recorder --repair BAG

Each topic is subscribed as its publishers offer (reliable only when all of them are, so every
publisher matches) and its offered QoS goes into ``metadata.yaml``. Messages are received as raw
CDR and written by a separate thread, so a slow disk never blocks the middleware; the backlog is
reported when it grows and messages the middleware reports lost are counted per topic.
Hidden topics (a name part starting with ``_``: actions' ``_action/*``) are recorded when
named, or with ``--include-hidden-topics``; the insertion controller's ``insertion/status``
carries its goals' feedback and results as a plain topic. SIGINT/SIGTERM (or ``--duration``)
finish the file and the metadata and print per-topic counts. After a SIGKILL everything up to
the last finished chunk stays readable; ``--repair BAG`` rebuilds ``metadata.yaml`` from the
``.mcap`` files. When a ``/clock`` is published (a simulator,
``bag_player``) and ``use_sim_time`` is not given, the recorder records in that simulated time,
so the log times and ``starting_time`` match the stamps (``-p use_sim_time:=false`` keeps wall
clock).
"""

from __future__ import annotations

import argparse
import queue
import re
import sys
import threading
import time
from collections import Counter
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter

from needle_common.ros_types import message_class, qos_to_dict, recording_qos

from ..bag import DEFAULT_CHUNK_SIZE, BagError, BagWriter, TopicHandle, repair
from .help_format import DefaultsHelpFormatter

_STOP = object()


class BagRecorderNode(Node):
    """Discovers matching topics, subscribes raw, queues messages for the writer thread."""

    def __init__(self, args: argparse.Namespace, **kwargs: Any) -> None:
        """Open the bag and start discovery."""
        super().__init__('bag_recorder', **kwargs)
        self.args = args
        self.pattern = re.compile(args.regex) if args.regex else None
        self.wanted = set(args.topics)
        self.writer = BagWriter(args.output, compression=None if args.no_compression
                                else 'zstd', max_bag_size=args.max_bag_size,
                                max_bag_duration=args.max_bag_duration,
                                chunk_size=args.chunk_size)
        self.queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.received: Counter[str] = Counter()
        self.lost: Counter[str] = Counter()
        self.skipped: dict[str, str] = {}
        self.handles: dict[str, TopicHandle] = {}
        self._subs: list[Any] = []
        self._backlog_warned = 0
        self._clock_checked = False
        from needle_common.diagnostics import NodeDiagnostics
        from needle_common.ros_support import DropCounter
        # /diagnostics: messages received and lost per topic (the recorder's own account)
        self.diagnostics = NodeDiagnostics(self, {}, DropCounter(self), values=lambda: {
            **{f'received {topic}': n for topic, n in sorted(self.received.items())},
            **{f'lost {topic}': n for topic, n in sorted(self.lost.items())}})
        self._thread = threading.Thread(target=self._write_loop, name='bag_writer', daemon=True)
        self._thread.start()
        # Wall-clock timers: under use_sim_time a ROS-time timer would wait for /clock, and
        # nothing would be discovered (nor recorded) until a clock publisher shows up.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(args.discovery_interval, self._discover, clock=steady)
        self._discover()
        self.started = time.monotonic()
        if args.duration > 0:
            self.create_timer(args.duration, self._finish, clock=steady)
        self.finished = False
        self._absent_timer = self.create_timer(args.absent_warning, self._warn_absent,
                                               clock=steady)

    def _warn_absent(self) -> None:
        """Warn once about named topics that have not appeared, naming the nearest one."""
        self._absent_timer.cancel()
        from needle_common.params import closest_name
        existing = [topic for topic, _ in self.get_topic_names_and_types()]
        for topic in sorted(self.wanted - set(self.handles) - set(self.skipped)):
            guess = closest_name(topic, existing)
            hint = (f'; nearest existing topic: {guess}' if guess else
                    f'; existing topics: {", ".join(sorted(existing))}' if existing else
                    '; no topics at all (other ROS_DOMAIN_ID?)')
            self.get_logger().warning(f'{topic}: no publisher after '
                                      f'{self.args.absent_warning:g} s, nothing recorded{hint}')

    def _finish(self) -> None:
        self.finished = True

    def _wants(self, topic: str) -> bool:
        if topic in self.wanted:
            return True
        hidden = any(part.startswith('_') for part in topic.split('/'))
        if hidden and not self.args.include_hidden_topics:
            return False  # as rosbag2: an action's _action/* topics, say, only when asked
        if self.args.all:  # as `ros2 bag record -a`: no logging, no service events
            return topic != '/rosout' and not topic.endswith('/_service_event')
        return self.pattern is not None and self.pattern.search(topic) is not None

    def _follow_clock(self, topics: list[tuple[str, list[str]]]) -> None:
        """A /clock published and use_sim_time not given: record in its (simulated) time.

        Otherwise the log times (and the bag's starting_time) would be wall clock while the
        messages' stamps are simulated. Switched only before the first message; later, warned.
        """
        if self._clock_checked or not any(t == '/clock' for t, _ in topics):
            return
        if not self.get_publishers_info_by_topic('/clock'):
            return
        self._clock_checked = True
        from needle_common.ros_support import parameter_overrides
        if 'use_sim_time' in parameter_overrides(self) or self.get_parameter(
                'use_sim_time').value:
            return
        if sum(self.received.values()):
            self.get_logger().warning('/clock is published but this recorder records wall-clock '
                                      'time (restart it with -p use_sim_time:=true)')
            return
        self.set_parameters([Parameter('use_sim_time', value=True)])
        self.get_logger().info('/clock is published: recording its (simulated) time '
                               '(-p use_sim_time:=false records wall-clock time)')

    def _discover(self) -> None:
        topics = self.get_topic_names_and_types()
        self._follow_clock(topics)
        for topic, types in topics:
            if topic in self.handles or topic in self.skipped or not self._wants(topic):
                continue
            typename = types[0]
            cls = message_class(typename)
            if cls is None:
                self.skipped[topic] = typename
                self.get_logger().warning(f'not recording {topic}: type {typename} is not '
                                          'importable here')
                continue
            offered = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
            if not offered:
                continue  # no publisher yet: subscribe once one appears, with its QoS
            self.handles[topic] = self.writer.add_topic(
                topic, typename, qos=[qos_to_dict(q) for q in offered])
            events = SubscriptionEventCallbacks(
                message_lost=lambda info, t=topic: self._on_lost(t, info))
            self._subs.append(self.create_subscription(
                cls, topic, lambda data, t=topic: self._on_message(t, data),
                recording_qos(offered), raw=True, event_callbacks=events))
            self.get_logger().info(f'recording {topic} ({typename})')

    def _on_lost(self, topic: str, info: Any) -> None:
        if info.total_count_change <= 0:
            return
        self.lost[topic] += info.total_count_change
        self.get_logger().warning(f'{topic}: the middleware lost {info.total_count_change} '
                                  f'message(s) before delivery ({self.lost[topic]} in all)')

    def _on_message(self, topic: str, data: bytes) -> None:
        self.received[topic] += 1
        self.queue.put((topic, self.get_clock().now().nanoseconds, data))
        backlog = self.queue.qsize()
        if backlog >= 10000 and backlog >= 2 * self._backlog_warned:
            self._backlog_warned = backlog
            self.get_logger().warning(f'writing falls behind: {backlog} messages queued '
                                      f'(latest on {topic}); none is dropped')

    def _write_loop(self) -> None:
        while True:
            item = self.queue.get()
            if item is _STOP:
                return
            topic, stamp, data = item
            self.writer.write(self.handles[topic], stamp, data)

    def close(self) -> None:
        """Drain the queue, finish the bag, print per-topic counts."""
        self.queue.put(_STOP)
        self._thread.join()
        self.writer.close()
        counts = self.writer.message_counts
        print(f'bag_recorder: wrote {sum(counts.values())} messages to {self.args.output}',
              file=sys.stderr)
        for topic in sorted(counts):
            lost = f', {self.lost[topic]} lost in transport' if self.lost[topic] else ''
            print(f'  {topic}: {counts[topic]}{lost}', file=sys.stderr)
        for topic, typename in sorted(self.skipped.items()):
            print(f'  {topic}: not recorded (type {typename} not importable)', file=sys.stderr)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='bag_recorder', description=__doc__.split('\n')[0],
                                     formatter_class=DefaultsHelpFormatter)
    parser.add_argument('topics', nargs='*', help='topics to record')
    parser.add_argument('-o', '--output', help='bag directory to create')
    parser.add_argument('-a', '--all', action='store_true', help='record every topic')
    parser.add_argument('-e', '--regex', help='record topics matching this regular expression')
    parser.add_argument('--include-hidden-topics', action='store_true',
                        help='-a and -e also record hidden topics (a name part starting with '
                        "'_', e.g. an action's _action/status), as ros2 bag record's flag")
    parser.add_argument('--max-bag-size', type=int, default=0, help='split after BYTES')
    parser.add_argument('--max-bag-duration', type=float, default=0.0, help='split after S')
    parser.add_argument('--no-compression', action='store_true', help='no zstd chunks')
    parser.add_argument('--chunk-size', type=int, default=DEFAULT_CHUNK_SIZE,
                        help='MCAP chunk size in BYTES (uncompressed); a SIGKILL loses at most '
                        'the chunk in progress')
    parser.add_argument('--duration', type=float, default=0.0, help='stop after S seconds')
    parser.add_argument('--discovery-interval', type=float, default=0.2,
                        help='seconds between topic discovery passes')
    parser.add_argument('--absent-warning', type=float, default=3.0, metavar='S',
                        help='warn about named topics still without a publisher after S s')
    parser.add_argument('--repair', metavar='BAG',
                        help='rebuild metadata.yaml of BAG from its .mcap files and exit')
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator bag_recorder``."""
    args_in = sys.argv[1:] if argv is None else argv
    ros_args = []
    if '--ros-args' in args_in:
        i = args_in.index('--ros-args')
        args_in, ros_args = args_in[:i], args_in[i:]
    args = _parser().parse_args(args_in)
    if args.repair:
        try:
            meta = repair(args.repair)
        except BagError as exc:
            print(f'bag_recorder: error: {exc}', file=sys.stderr)
            return 2
        print(f'bag_recorder: repaired {args.repair}: {meta.message_count} messages in '
              f'{len(meta.files)} file(s)')
        return 0
    if not args.output:
        args.output = time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
    if not (args.all or args.topics or args.regex):
        print('bag_recorder: error: give topics, -e REGEX or -a', file=sys.stderr)
        return 2
    from needle_common.ros_support import spin

    def factory() -> BagRecorderNode:
        try:
            return BagRecorderNode(args)
        except BagError as exc:
            raise SystemExit(f'bag_recorder: error: {exc}') from None

    return spin(factory, ['bag_recorder', *ros_args])


if __name__ == '__main__':
    sys.exit(main())
