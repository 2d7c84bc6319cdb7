"""What the estimator nodes share: inputs taken as CDR bytes and accounted, outputs, drops.

:class:`EstimatorNode` is the base of ``velocity_observer``, ``friction_estimator``,
``cutting_estimator`` and ``needle_pipeline``. Its subscriptions take the serialized message
(``raw=True``) and decode the few fields a node reads (:mod:`conversions`); its publishers send
CDR bytes. Per sample that saves rclpy's message conversions (tens of microseconds each, more
than the estimators' work; see ``benchmarks/bench_pipeline_latency.py``). Every input is
accounted by an :class:`~.input_monitor.InputMonitor` (samples lost before delivery) and
reported in the node's summary line and on ``/diagnostics``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.subscription import Subscription

from needle_common.diagnostics import NodeDiagnostics, arrival
from needle_common.input_monitor import InputMonitor
from needle_common.param_files import stage_parameters
from needle_common.params import ConfigError
from needle_common.ros_support import (
    DropCounter,
    add_parameter_defaults,
    estimate_qos,
    parameter_overrides,
    sensor_qos,
)

from ..core.cutting_config import saturated
from ..core.pipeline import STAGES, Shared, merge, share, stage_names
from .conversions import JointStateReader, Token, token_sec, wrench_sample

# Input QoS can be set per topic: qos_overrides./needle/joint_states.subscription.depth etc.
QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()


def share_facts(node: Node, files: Sequence[str], stage: str = '') -> Shared:
    """Give the node the set-up's facts its parameter files or command line gave any stage.

    Call before declaring the parameters: a shared fact given to another stage (in
    ``files``, e.g. ``entry_position`` in the cutting_estimator section, read by a
    friction_estimator) or to one of this node's stages becomes a start value below the
    command line's, and so does the contact mode derived from it (:func:`.pipeline.share`).
    :func:`log_facts` says the notes and warnings (after the start line).

    Args:
        node: The node (its parameter overrides are what it was given).
        files: The ``--params-file`` paths of its command line.
        stage: The stage of a separate node (``'friction'``, ``'cutting'``); '' for
            needle_pipeline, whose names carry the stage prefix.

    Raises:
        SystemExit: Two values of one fact, a misspelt file, naming both.

    """
    name = node.get_name()
    try:
        staged = merge([stage_parameters([file], known=stage_names(), require_entry=False)
                        for file in files])
    except ConfigError as exc:
        raise SystemExit(f'{name}: {exc}') from None
    given = parameter_overrides(node)
    for own, cls in STAGES:
        declared = set(cls.parameter_names())
        if not stage:
            staged[own] = {key[len(own) + 1:]: value for key, value in given.items()
                           if key.startswith(f'{own}.') and key[len(own) + 1:] in declared}
        elif own == stage:
            staged[own] = {**staged[own], **{key: value for key, value in given.items()
                                             if key in declared}}
    try:
        shared = share({s: staged[s] for s, _ in STAGES})
    except ConfigError as exc:
        raise SystemExit(f'{name}: {exc}') from None
    mine = [s for s, _ in STAGES] if not stage else [stage]
    add_parameter_defaults(node, {
        (f'{s}.{key}' if not stage else key): shared.values[s][key]
        for s in mine for key in shared.derived[s]})
    return shared


def log_facts(node: Node, shared: Shared, stage: str = '') -> None:
    """Log :func:`share_facts`'s notes and warnings of the node's stage(s) ('': all)."""
    logger = node.get_logger()
    for where, line in shared.notes:
        if not stage or where == stage:
            logger.info(line)
    for where, line in shared.warnings:
        if not stage or where == stage:
            logger.warning(line)


class EstimatorNode(Node):
    """A suite estimator node: accounted raw inputs, counted outputs, drops, /diagnostics.

    Args:
        name: The node name.
        inputs: The input topics the node accounts for (relative names).
        **kwargs: Passed to ``rclpy.node.Node`` (namespace ``needle`` by default).

    """

    def __init__(self, name: str, inputs: Sequence[str], **kwargs: Any) -> None:
        """Create the node, its drop counter and its input monitors."""
        kwargs.setdefault('namespace', 'needle')
        super().__init__(name, **kwargs)
        self.drops = DropCounter(self)
        self.inputs = {topic: InputMonitor(topic) for topic in inputs}
        self.published: dict[str, int] = {}
        self.diagnostics: NodeDiagnostics | None = None

    def start_diagnostics(self, values: Callable[[], Mapping[str, object]] | None = None
                          ) -> None:
        """Publish the inputs and drops on ``/diagnostics`` (``values``: extra node values)."""
        self.diagnostics = NodeDiagnostics(self, self.inputs, self.drops, values=values)

    def subscribe(self, msg_type: Any, topic: str, callback: Callable[[bytes], None], *,
                  sensor: bool) -> Subscription:
        """A subscription that hands ``callback`` the CDR bytes.

        ``sensor``: the sensor QoS (best effort, deep; overridable per topic), else the
        estimates' (reliable).
        """
        if sensor:
            return self.create_subscription(msg_type, topic, callback, sensor_qos(),
                                            qos_overriding_options=QOS_OVERRIDES, raw=True)
        return self.create_subscription(msg_type, topic, callback, estimate_qos(), raw=True)

    def output(self, msg_type: Any, topic: str) -> Publisher:
        """A reliable estimate publisher whose messages :meth:`send` counts."""
        self.published[topic] = 0
        return self.create_publisher(msg_type, topic, estimate_qos())

    def send(self, publisher: Publisher, topic: str, data: bytes) -> None:
        """Publish CDR bytes on ``publisher`` and count them for ``topic``."""
        publisher.publish(data)
        self.published[topic] += 1

    def accept(self, topic: str, token: Token) -> float:
        """Account for an input sample; its stamp [s]."""
        stamp = token_sec(token)
        self.inputs[topic].observe(stamp, arrival())
        return stamp

    def joint_sample(self, reader: JointStateReader, data: bytes
                     ) -> tuple[Token, float, float] | None:
        """Token, stamp and joint position of a joint_states sample; None: counted as dropped."""
        try:
            token, position = reader.read(data)
        except ValueError as exc:
            self.drops.drop(str(exc))
            return None
        return token, self.accept('joint_states', token), position

    def wrench_input(self, data: bytes, force_range: float
                     ) -> tuple[Token, float, float] | None:
        """Token, stamp and force.z of a wrench sample; None: saturated (counted as dropped)."""
        token, force_z = wrench_sample(data)
        stamp = self.accept('wrench', token)
        if saturated(force_z, force_range):
            self.drops.drop('wrench force.z at or beyond force_range (saturated)')
            return None
        return token, stamp, force_z

    def now(self) -> float:
        """The node clock [s] (sim time under ``use_sim_time``)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def close(self) -> None:
        """Log the summary: what was published, received and lost per input, dropped."""
        counts = ', '.join(f'{n} {topic}' for topic, n in self.published.items())
        received = '; '.join(monitor.summary() for monitor in self.inputs.values())
        self.get_logger().info(f'published {counts}; {received}; {self.drops.summary()}')
