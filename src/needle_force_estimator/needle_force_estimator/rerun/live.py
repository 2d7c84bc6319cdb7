"""Live source of ``rerun_view``: the contract topics -> the logger, in column batches.

A 1 kHz run sends ~3.6k messages a second (joint states, velocity and friction at 1 kHz; wrench,
cutting force and truth at 200 Hz). An rclpy callback per message, with the message turned into
a Python object and logged on its own, cannot keep up with that on a shared core (docs/models.md,
"Lab notes"). So:

* the subscriptions take serialized messages (``raw``) on a node that is never spun: DDS keeps
  arriving samples in each reader's history (`QUEUE_DEPTH` deep, several seconds at 1 kHz);
* `LiveSource.drain` takes every waiting message of every subscription in a tight loop (no
  executor, no wait set, no callback per message), as bytes plus the reception time;
* `LiveSource.flush` decodes each topic's bytes column by column (`.decode.decode_source`,
  the bag path's decoder) and logs them with the logger's batch methods (one
  ``send_columns`` per entity).

What could not be kept is counted, per topic (`StreamAccount`): messages received, samples
missing by gaps in the header stamps against the topic's nominal period (lost in transport or
upstream), and repeated stamps; `LiveSource.summary` gives one line per topic.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from needle_force_estimator.rerun.decode import (
    DEFAULT_NAMESPACE,
    LOG_ORDER,
    MISSING_VIEWS,
    SOURCES,
    TOPICS,
    Messages,
    decode_source,
    log_source,
    topic_name,
)
from needle_force_estimator.rerun.views import NeedleRerunLogger

#: History depth of the live subscriptions: 10 s of 1 kHz data between two drains.
QUEUE_DEPTH = 10000
#: Samples a nominal period is estimated from (the median positive stamp step).
PERIOD_SAMPLES = 50


class StreamAccount:
    """Received, missing and repeated samples of one stream, from its header stamps.

    The nominal period is the median positive stamp step of the first `PERIOD_SAMPLES` samples;
    after that every step of ``k`` periods (rounded) counts ``k - 1`` missing samples, a zero
    step counts a repeated stamp, and a backward step (a restarted source) starts a new segment
    without counting anything.
    """

    def __init__(self) -> None:
        """Start with nothing received."""
        self.received = 0
        self.missing = 0
        self.repeated = 0
        self.period: float | None = None
        self._pending: list[np.ndarray] = []
        self._last: float | None = None

    def add(self, stamps: np.ndarray) -> None:
        """Account for the stamps [s] of a batch of received messages, in arrival order."""
        t = np.asarray(stamps, dtype=np.float64).reshape(-1)
        t = t[np.isfinite(t)]
        self.received += len(t)
        if self.period is None:
            self._pending.append(t)
            seen = np.concatenate(self._pending)
            steps = np.diff(seen)
            steps = steps[steps > 0]
            if len(steps) < PERIOD_SAMPLES:
                return
            self.period = float(np.median(steps))
            self._pending = []
            t = seen
        if len(t) == 0:
            return
        prev = t[0] if self._last is None else self._last
        steps = np.diff(t, prepend=prev)
        if self._last is None:
            steps = steps[1:]
        self._last = float(t[-1])
        self.repeated += int((steps == 0).sum())
        forward = steps[steps > 0]
        k = np.rint(forward / self.period).astype(np.int64)
        self.missing += int(np.clip(k - 1, 0, None).sum())

    def line(self, name: str) -> str:
        """One summary line: ``<name>: N received, M missing (...), R repeated stamps``."""
        rate = '' if self.period is None else f' at {1.0 / self.period:.0f} Hz'
        return (f'{name}: {self.received} received, {self.missing} missing (stamp gaps{rate}), '
                f'{self.repeated} repeated stamps')


class LiveSource:
    """Subscriptions to the contract topics whose messages are drained and logged in batches."""

    def __init__(self, logger: NeedleRerunLogger, *, namespace: str = DEFAULT_NAMESPACE,
                 context: Any = None, depth: int = QUEUE_DEPTH) -> None:
        """Create the (never spun) node and its raw subscriptions.

        Args:
            logger: Logger the batches go to.
            namespace: Namespace of the contract topics.
            context: rclpy context (initialised); the default context when None.
            depth: History depth of each subscription.

        """
        import rclpy
        from geometry_msgs.msg import WrenchStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        from needle_force_estimator.bag import typestore

        self.logger = logger
        self.namespace = namespace
        self.node = rclpy.create_node('rerun_view', namespace=namespace, context=context)
        self._store = typestore()
        reliable = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        # Sensor inputs best effort as the contract's sensor-data QoS, but deep.
        sensor = QoSProfile(depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT)
        types: dict[str, tuple[Any, Any]] = {
            'joint_states': (JointState, sensor), 'wrench': (WrenchStamped, sensor)}
        try:
            from needle_msgs.msg import (
                CuttingForce,
                FrictionEstimate,
                InsertionStatus,
                InsertionTruth,
                VelocityEstimate,
            )
        except ImportError:
            self.node.get_logger().warning('needle_msgs is not installed: only joint states '
                                           'and wrench are shown')
        else:
            types.update({'velocity': (VelocityEstimate, reliable),
                          'friction': (FrictionEstimate, reliable),
                          'cutting_force': (CuttingForce, reliable),
                          'sim/truth': (InsertionTruth, reliable),
                          'joint_commands': (JointState, reliable),
                          'insertion/status': (InsertionStatus, reliable)})
        self._subs: dict[str, Any] = {}
        for source, (msg_type, qos) in types.items():
            self._subs[source] = self.node.create_subscription(
                msg_type, TOPICS[source][0], _never_called, qos, raw=True)
        self.accounts: dict[str, StreamAccount] = {s: StreamAccount() for s in TOPICS}
        self._datas: dict[str, list[bytes]] = {s: [] for s in self._subs}
        self._log_ns: dict[str, list[int]] = {s: [] for s in self._subs}
        self._decoders: dict[str, Callable[[bytes], Any]] = {
            s: self._decoder(TOPICS[s][1]) for s in self._subs}

    def _decoder(self, typename: str) -> Callable[[bytes], Any]:
        store = self._store

        def decode(data: bytes) -> Any:
            try:
                return store.deserialize_cdr(data, typename)
            except Exception:  # noqa: BLE001 - a malformed message is skipped, counted below
                return None

        return decode

    def drain(self) -> int:
        """Take every message waiting in the subscriptions' histories; return how many."""
        taken = 0
        for source, sub in self._subs.items():
            datas, log_ns = self._datas[source], self._log_ns[source]
            handle, msg_type = sub.handle, sub.msg_type
            with handle:
                while (item := handle.take_message(msg_type, True)) is not None:
                    data, info = item
                    datas.append(data)
                    received = int(info.get('received_timestamp', 0)) if info else 0
                    log_ns.append(received if received > 0 else time.time_ns())
                    taken += 1
        return taken

    def pending(self) -> int:
        """Messages drained and not yet logged."""
        return sum(len(d) for d in self._datas.values())

    def flush(self) -> None:
        """Decode and log everything drained, topic by topic in `LOG_ORDER`."""
        for source in LOG_ORDER:
            datas = self._datas.get(source)
            if not datas:
                continue
            log_ns = np.asarray(self._log_ns[source], dtype=np.int64)
            msgs = Messages.from_list(datas)
            self._datas[source] = []
            self._log_ns[source] = []
            t, values = decode_source(self._store, source, msgs, self._decoders[source])
            order = np.argsort(t, kind='stable')  # several publishers may interleave
            self.accounts[source].add(t[order])
            if not (order == np.arange(len(order))).all():
                t, log_ns = t[order], log_ns[order]
                values = {k: v[order] for k, v in values.items()}
            keep = np.isfinite(t)
            if not keep.all():
                t, log_ns = t[keep], log_ns[keep]
                values = {k: v[keep] for k, v in values.items()}
            log_source(self.logger, source, t, values, log_ns)

    def summary(self) -> list[str]:
        """One line per topic: received, missing by stamp gaps, repeated; or what is lost."""
        lines = []
        for source, account in self.accounts.items():
            name = topic_name(self.namespace, TOPICS[source][0])
            if account.received == 0 and SOURCES[source].optional:
                continue  # only a commanded run has it
            if account.received == 0:
                lines.append(f'no messages on {name} ({TOPICS[source][1]}): '
                             f'{MISSING_VIEWS[source]}')
            else:
                lines.append(account.line(name))
        return lines

    def destroy(self) -> None:
        """Destroy the node and its subscriptions."""
        self.node.destroy_node()


def _never_called(msg: Any) -> None:  # the node is never spun; `LiveSource.drain` takes
    raise AssertionError('rerun_view subscriptions are drained, not spun')


def run_live(logger: NeedleRerunLogger, namespace: str, duration: float | None, *,
             period: float = 0.05, on_start: Callable[[LiveSource], None] | None = None
             ) -> LiveSource | None:
    """Drain and log the contract topics every ``period`` [s] until Ctrl-C or ``duration``.

    Returns:
        The source (its ``accounts`` and ``summary()``), or None when it could not start.

    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=None)
    source = None
    try:
        source = LiveSource(logger, namespace=namespace)
        if on_start is not None:
            on_start(source)
        deadline = None if duration is None else time.monotonic() + duration
        while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            tick = time.monotonic()
            source.drain()
            source.flush()
            time.sleep(max(0.0, period - (time.monotonic() - tick)))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if source is not None:
            source.drain()  # what arrived until the stop
            source.flush()
            source.destroy()
        rclpy.try_shutdown()
    return source


__all__ = ['PERIOD_SAMPLES', 'QUEUE_DEPTH', 'LiveSource', 'StreamAccount', 'run_live']
