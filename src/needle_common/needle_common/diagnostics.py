"""``/diagnostics`` for the suite's nodes: per input and per node, at a wall-clock rate.

Each node publishes one ``diagnostic_msgs/DiagnosticArray`` per period (parameter
``diagnostics.period``, 1 s by default) on the absolute topic ``/diagnostics``, as
``diagnostic_aggregator`` and ``rqt_runtime_monitor`` expect. It holds:

* one status per input (``<node>: input <topic>``): the rate, samples lost before delivery
  (gaps in the input's stamps, :mod:`input_monitor`), repeated and backwards stamps, pauses, the
  time since the last sample; WARN / ERROR by the thresholds of :class:`DiagnosticsConfig`;
* one status for the node (``<node>``): samples it dropped or repaired, by cause, resets and
  whatever the node adds (estimate age, staleness); its level is the worst of its inputs and WARN
  when it dropped samples within the period.

The timer runs on the steady clock, so a node whose sim time stopped still reports (that is
exactly when its input stopped).
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from .input_monitor import DiagnosticsConfig, InputCounts, InputMonitor, Level, input_level
from .params import ParamSpec
from .ros_support import ConfigParameters, DropCounter, config_parameters, format_help, spin

_LEVEL_BYTES = {level: bytes([int(level)]) for level in Level}


def _kv(key: str, value: object) -> KeyValue:
    if isinstance(value, float):
        value = f'{value:.6g}'
    return KeyValue(key=key, value=str(value))


class NodeDiagnostics:
    """Publishes a node's inputs and drops on ``/diagnostics``.

    Args:
        node: The node (declares the ``diagnostics.*`` parameters on it).
        inputs: The node's input monitors by topic name.
        drops: The node's drop counter.
        values: Called at each period for extra key/values of the node status (e.g. resets).

    """

    def __init__(self, node: Node, inputs: Mapping[str, InputMonitor], drops: DropCounter,
                 *, values: Callable[[], Mapping[str, object]] | None = None) -> None:
        """Declare the parameters, create the publisher and the steady-clock timer."""
        self._node = node
        self._inputs = dict(inputs)
        self._drops = drops
        self._values = values
        self.params = ConfigParameters(node, DiagnosticsConfig, prefix='diagnostics',
                                       on_change=self._restart)
        self._publisher = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._last: dict[str, InputCounts] = {name: m.counts() for name, m in inputs.items()}
        self._last_drops: Counter[str] = Counter()
        self._last_time = time.monotonic()
        self.published = 0
        self._timer = node.create_timer(self.params.config.period, self.publish,
                                        clock=self._clock)

    def _restart(self, config: DiagnosticsConfig) -> None:
        self._timer.cancel()
        self._node.destroy_timer(self._timer)
        self._timer = self._node.create_timer(config.period, self.publish, clock=self._clock)

    def statuses(self) -> list[DiagnosticStatus]:
        """The statuses for the period since the last call."""
        config = self.params.config
        now = time.monotonic()
        elapsed = max(now - self._last_time, 1e-9)
        self._last_time = now
        name = self._node.get_fully_qualified_name()
        out = []
        worst = Level.OK
        for topic, monitor in self._inputs.items():
            counts = monitor.counts()
            interval = counts.minus(self._last[topic])
            self._last[topic] = counts
            age = monitor.age(now)
            level, message = input_level(config, interval, age)
            worst = max(worst, level)
            period = monitor.period
            out.append(DiagnosticStatus(
                level=_LEVEL_BYTES[level], name=f'{name}: input {topic}', message=message,
                hardware_id=name, values=[
                    _kv('rate [Hz]', interval.received / elapsed),
                    _kv('nominal rate [Hz]', 1.0 / period if period else 'unknown'),
                    _kv('received', counts.received),
                    _kv('lost before delivery', counts.lost),
                    _kv('lost in period', interval.lost),
                    _kv('repeated stamps', counts.repeated),
                    _kv('stamps that went back', counts.backwards),
                    _kv('pauses', counts.pauses),
                    _kv('time since last sample [s]', 'never' if age is None else age)]))
        drops = Counter(self._drops.counts)
        new_drops = drops - self._last_drops
        self._last_drops = drops
        node_level = max(worst, Level.WARN if new_drops else Level.OK)
        message = ('dropped samples: ' + ', '.join(f'{reason}: {n}' for reason, n in
                                                    sorted(new_drops.items()))
                   if new_drops else 'ok' if node_level == Level.OK else 'input degraded')
        values = [_kv('dropped (total)', self._drops.total)]
        values += [_kv(f'dropped: {reason}', n) for reason, n in sorted(drops.items())]
        if self._values is not None:
            values += [_kv(key, value) for key, value in self._values().items()]
        out.append(DiagnosticStatus(level=_LEVEL_BYTES[node_level], name=name,
                                    message=message, hardware_id=name, values=values))
        return out

    def publish(self) -> None:
        """Publish one DiagnosticArray (the timer's callback)."""
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = self.statuses()
        self._publisher.publish(msg)
        self.published += 1


#: The ``/diagnostics`` line of a node's ``--help`` topic table.
TOPIC = ('out', '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray (1 Hz, inputs and drops)')


def help_parameters() -> list[tuple[str, ParamSpec]]:
    """The ``diagnostics.*`` parameters every node declares, for ``--help`` (advanced)."""
    return [(name, dataclasses.replace(spec, advanced=True))
            for name, spec in config_parameters('diagnostics', DiagnosticsConfig)]


def node_help(executable: str, doc: str | None, topics: Sequence[tuple[str, str, str]],
              config_cls: type) -> str:
    """``--help`` of a one-config node: its topics, its and the diagnostics' parameters."""
    return format_help(executable, doc or '', [*topics, TOPIC],
                       config_parameters('', config_cls) + help_parameters())


def node_entry(executable: str, doc: str | None, topics: Sequence[tuple[str, str, str]],
               config_cls: type, node_cls: Callable[..., Node]
               ) -> tuple[Callable[[], str], Callable[..., int]]:
    """``(help_text, main)`` of a one-config estimator node (``main(args=None) -> exit code``)."""
    def help_text() -> str:
        return node_help(executable, doc, topics, config_cls)

    def main(args: list[str] | None = None) -> int:
        return spin(node_cls, args, help_text=help_text)

    return help_text, main


def arrival() -> float:
    """The arrival time the nodes give :meth:`InputMonitor.observe` (the steady clock) [s]."""
    return time.monotonic()
