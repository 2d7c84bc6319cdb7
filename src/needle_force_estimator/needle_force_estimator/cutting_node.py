"""``cutting_estimator``: tip cutting force for every wrench sample.

Subscribes ``wrench`` (``geometry_msgs/WrenchStamped``, sensor QoS), ``velocity`` and
``friction`` (reliable); publishes ``cutting_force`` (``needle_msgs/CuttingForce``) stamped with
the wrench stamp, in wrench order. A wrench sample whose estimate is not in yet is held up to
``max_wait`` (node clock: sim time under ``use_sim_time``); after that the newest estimate is held
and flagged stale when it is older than ``max_estimate_age``. ``~/tare`` (std_srvs/Trigger)
restarts the F/T bias tare.
"""

from __future__ import annotations

from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from std_srvs.srv import Trigger

from needle_msgs.msg import CuttingForce, FrictionEstimate, VelocityEstimate

from . import diagnostics
from .conversions import cutting_msg, stamp_to_sec
from .cutting import CuttingConfig, saturated
from .diagnostics import NodeDiagnostics, arrival
from .input_monitor import InputMonitor
from .pipeline import CuttingResult, CuttingStage
from .ros_support import (
    ConfigParameters,
    DropCounter,
    describe_values,
    estimate_qos,
    log_start,
    sensor_qos,
    warn_unconnected_inputs,
)

READ_ONLY = ('buffer_capacity',)
TOPICS = (('in', 'wrench', 'geometry_msgs/msg/WrenchStamped (sensor QoS)'),
          ('in', 'velocity', 'needle_msgs/msg/VelocityEstimate (reliable)'),
          ('in', 'friction', 'needle_msgs/msg/FrictionEstimate (reliable)'),
          ('out', 'cutting_force', 'needle_msgs/msg/CuttingForce (reliable)'),
          ('srv', '~/tare', 'std_srvs/srv/Trigger: restart the F/T bias tare'))
KEY_PARAMETERS = ('mass', 'entry_position', 'max_wait', 'tare_samples')


def publish_results(node: Node, publisher: Any, stage: CuttingStage,
                    results: list[CuttingResult], drops: DropCounter) -> int:
    """Publish processed wrench samples (token = the wrench header); count the dropped ones."""
    sent = 0
    for result in results:
        if result.output is None:
            drops.drop(f'wrench sample without a usable estimate ({result.status.name.lower()})'
                       if result.status.name in ('MISSING', 'STALE') else
                       'non-finite or out-of-order wrench sample')
            continue
        publisher.publish(cutting_msg(result.token, result.output,
                                      stage.estimator.entry_detected_position))
        sent += 1
    return sent


def last_output(results: list[CuttingResult], previous: Any) -> Any:
    """The newest published output of ``results`` (for /diagnostics), else ``previous``."""
    for result in reversed(results):
        if result.output is not None:
            return result.output
    return previous


def cutting_status(output: Any) -> dict[str, object]:
    """Key values of the cutting estimate for /diagnostics: age and staleness of its estimate."""
    if output is None:
        return {'estimate': 'none published yet'}
    return {'estimate age [s]': output.estimate_age, 'estimate stale': output.estimate_stale,
            'punctures': output.puncture_count}


# Input QoS can be set per topic: qos_overrides./needle/joint_states.subscription.depth etc.
QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()


class CuttingEstimatorNode(Node):
    """Thin wrapper: parameters -> :class:`CuttingConfig`, messages -> stage -> CuttingForce."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, create the stage, subscriptions, publisher, service and timer."""
        kwargs.setdefault('namespace', 'needle')
        super().__init__('cutting_estimator', **kwargs)
        self.params = ConfigParameters(self, CuttingConfig, on_change=self._reconfigure,
                                       read_only=READ_ONLY)
        self.stage = CuttingStage(self.params.config)
        self.drops = DropCounter(self)
        self.samples = 0
        self.inputs = {topic: InputMonitor(topic) for topic in ('wrench', 'velocity', 'friction')}
        self.last_output: Any = None
        self.diagnostics = NodeDiagnostics(self, self.inputs, self.drops,
                                           values=lambda: cutting_status(self.last_output))
        self.publisher = self.create_publisher(CuttingForce, 'cutting_force', estimate_qos())
        self.create_subscription(VelocityEstimate, 'velocity', self._on_velocity, estimate_qos())
        self.create_subscription(FrictionEstimate, 'friction', self._on_friction, estimate_qos())
        sub = self.create_subscription(WrenchStamped, 'wrench', self._on_wrench,
                                       sensor_qos(), qos_overriding_options=QOS_OVERRIDES)
        self.create_service(Trigger, '~/tare', self._on_tare)
        self.create_timer(0.005, self._flush)
        log_start(self, 'cutting_estimator: ' + describe_values(self.params, KEY_PARAMETERS)
                  + f'; in {sub.topic_name} (depth {sub.qos_profile.depth}), velocity, '
                  f'friction (depth {estimate_qos().depth}), out {self.publisher.topic_name}')
        warn_unconnected_inputs(self, ['wrench', 'velocity', 'friction'])

    def _reconfigure(self, config: CuttingConfig) -> None:
        self.stage.reconfigure(config)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_velocity(self, msg: VelocityEstimate) -> None:
        self.inputs['velocity'].observe(stamp_to_sec(msg.header.stamp), arrival())
        if not self.stage.buffer.push_velocity(stamp_to_sec(msg.header.stamp), msg.position,
                                                msg.velocity_fast, msg.velocity_slow,
                                                msg.acceleration):
            self.drops.drop('velocity estimate refused (non-finite or too old)')

    def _on_friction(self, msg: FrictionEstimate) -> None:
        self.inputs['friction'].observe(stamp_to_sec(msg.header.stamp), arrival())
        if not self.stage.buffer.push_friction(stamp_to_sec(msg.header.stamp), msg.force,
                                                msg.contact_length):
            self.drops.drop('friction estimate refused (non-finite or too old)')
            return
        if self.stage.pending:
            self._flush()

    def _on_wrench(self, msg: WrenchStamped) -> None:
        self.inputs['wrench'].observe(stamp_to_sec(msg.header.stamp), arrival())
        if saturated(msg.wrench.force.z, self.stage.config.force_range):
            self.drops.drop('wrench force.z at or beyond force_range (saturated)')
            return
        self.stage.add_wrench(stamp_to_sec(msg.header.stamp), msg.wrench.force.z, msg.header)
        self._flush()

    def _flush(self) -> None:
        if self.stage.pending:
            results = self.stage.process(self._now())
            self.last_output = last_output(results, self.last_output)
            self.samples += publish_results(self, self.publisher, self.stage, results,
                                            self.drops)

    def _on_tare(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        samples = self.stage.estimator.tare()
        response.success = True
        response.message = (f'tare restarted: averaging the next {samples} samples taken '
                            'outside the tissue with the needle at rest')
        self.get_logger().info(response.message)
        return response

    def close(self) -> None:
        """Log what was processed."""
        received = '; '.join(monitor.summary() for monitor in self.inputs.values())
        self.get_logger().info(f'{self.samples} cutting samples; {received}; '
                               f'{self.drops.summary()}')


#: ``cutting_estimator --help`` and the entry point (``ros2 run ... cutting_estimator``).
help_text, main = diagnostics.node_entry('cutting_estimator', __doc__, TOPICS, CuttingConfig,
                                         CuttingEstimatorNode)


if __name__ == '__main__':
    raise SystemExit(main())
