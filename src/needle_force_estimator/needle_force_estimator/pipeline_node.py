"""``needle_pipeline``: observer -> friction -> cutting in one node, one process, one executor.

Same topics, parameters and outputs as the three separate nodes (``velocity``, ``friction``,
``cutting_force``), but the stages call each other directly (no middleware hop between them), for
the lowest latency. Parameters carry the stage prefix: ``observer.fast_gains``,
``friction.model``, ``cutting.mass``; ``params.pipeline_parameter_file`` turns the separate
nodes' parameter file into one for this node (``process_bag`` reads either form).
"""

from __future__ import annotations

from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from needle_msgs.msg import CuttingForce, FrictionEstimate, VelocityEstimate

from . import cutting_node, friction_node, observer_node
from .conversions import JointIndex, friction_msg, stamp_to_sec, velocity_msg
from .cutting import CuttingConfig
from .diagnostics import NodeDiagnostics, arrival
from .friction import FrictionConfig
from .input_monitor import InputMonitor
from .observer import ObserverConfig
from .pipeline import EstimatorPipeline
from .ros_support import ConfigParameters, DropCounter, estimate_qos, sensor_qos, spin

# Input QoS can be set per topic: qos_overrides./needle/joint_states.subscription.depth etc.
QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()


class NeedlePipelineNode(Node):
    """The three estimators on one executor, stages called in-process."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the three stages' parameters, create the pipeline and the endpoints."""
        kwargs.setdefault('namespace', 'needle')
        super().__init__('needle_pipeline', **kwargs)
        self.observer_params = ConfigParameters(self, ObserverConfig, prefix='observer',
                                                ranges=observer_node.RANGES,
                                                on_change=self._reconfigure)
        self.friction_params = ConfigParameters(self, FrictionConfig, prefix='friction',
                                                ranges=friction_node.RANGES,
                                                on_change=self._reconfigure)
        self.cutting_params = ConfigParameters(self, CuttingConfig, prefix='cutting',
                                               ranges=cutting_node.RANGES,
                                               on_change=self._reconfigure,
                                               read_only=cutting_node.READ_ONLY)
        self.pipeline = EstimatorPipeline(self.observer_params.config,
                                          self.friction_params.config,
                                          self.cutting_params.config)
        self.joint = JointIndex(self.observer_params.config.joint)
        self.drops = DropCounter(self)
        self.counts = {'velocity': 0, 'friction': 0, 'cutting_force': 0}
        self.inputs = {topic: InputMonitor(topic) for topic in ('joint_states', 'wrench')}
        self.resets = 0
        self.last_output: Any = None
        self.diagnostics = NodeDiagnostics(self, self.inputs, self.drops,
                                           values=self._status_values)
        qos = estimate_qos()
        self.velocity_pub = self.create_publisher(VelocityEstimate, 'velocity', qos)
        self.friction_pub = self.create_publisher(FrictionEstimate, 'friction', qos)
        self.cutting_pub = self.create_publisher(CuttingForce, 'cutting_force', qos)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 sensor_qos(), qos_overriding_options=QOS_OVERRIDES)
        self.create_subscription(WrenchStamped, 'wrench', self._on_wrench,
                                 sensor_qos(), qos_overriding_options=QOS_OVERRIDES)
        self.create_service(Trigger, '~/tare', self._on_tare)
        self.create_timer(0.005, self._flush)

    def _reconfigure(self, _config: object) -> None:
        pipeline = self.pipeline
        observer, friction, cutting = (self.observer_params.config, self.friction_params.config,
                                       self.cutting_params.config)
        if observer is not pipeline.observer.config:
            pipeline.observer = type(pipeline.observer)(observer)
            self.joint = JointIndex(observer.joint)
        if friction is not pipeline.friction.config:
            pipeline.friction.reconfigure(friction)
        if cutting is not pipeline.cutting.config:
            pipeline.cutting.reconfigure(cutting)

    def _status_values(self) -> dict[str, object]:
        values: dict[str, object] = {'observer resets': self.resets}
        values.update(cutting_node.cutting_status(self.last_output))
        return values

    def _on_joint_state(self, msg: JointState) -> None:
        self.inputs['joint_states'].observe(stamp_to_sec(msg.header.stamp), arrival())
        position = self.joint.position(msg.name, msg.position)
        if position is None:
            self.drops.drop(f'joint {self.joint.joint!r} missing from joint_states')
            return
        velocity, friction = self.pipeline.on_joint(stamp_to_sec(msg.header.stamp), position)
        if velocity is None:
            self.drops.drop('non-finite or repeated joint sample')
            return
        self.resets += velocity.reset
        self.velocity_pub.publish(velocity_msg(msg.header, self.joint.joint, velocity))
        self.counts['velocity'] += 1
        if friction is None:
            self.drops.drop('friction model refused the velocity sample')
            return
        self.friction_pub.publish(friction_msg(msg.header, self.pipeline.friction.config.model,
                                               friction))
        self.counts['friction'] += 1
        if self.pipeline.cutting.pending:
            self._flush()

    def _on_wrench(self, msg: WrenchStamped) -> None:
        self.inputs['wrench'].observe(stamp_to_sec(msg.header.stamp), arrival())
        results = self.pipeline.on_wrench(stamp_to_sec(msg.header.stamp), msg.wrench.force.z,
                                          msg.header, self._now())
        self.last_output = cutting_node.last_output(results, self.last_output)
        self.counts['cutting_force'] += cutting_node.publish_results(
            self, self.cutting_pub, self.pipeline.cutting, results, self.drops)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _flush(self) -> None:
        if self.pipeline.cutting.pending:
            results = self.pipeline.cutting.process(self._now())
            self.last_output = cutting_node.last_output(results, self.last_output)
            self.counts['cutting_force'] += cutting_node.publish_results(
                self, self.cutting_pub, self.pipeline.cutting, results, self.drops)

    def _on_tare(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        samples = self.pipeline.cutting.estimator.tare()
        response.success = True
        response.message = f'tare restarted: averaging the next {samples} samples'
        return response

    def close(self) -> None:
        """Log what was processed."""
        counts = ', '.join(f'{n} {topic}' for topic, n in self.counts.items())
        received = '; '.join(monitor.summary() for monitor in self.inputs.values())
        self.get_logger().info(f'published {counts}; {received}; {self.drops.summary()}')


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator needle_pipeline``."""
    return spin(NeedlePipelineNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
