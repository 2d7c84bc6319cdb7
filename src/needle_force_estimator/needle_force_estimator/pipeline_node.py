"""``needle_pipeline``: observer -> friction -> cutting in one node, one process, one executor.

Same topics, parameters and outputs as the three separate nodes (``velocity``, ``friction``,
``cutting_force``), but the stages call each other directly (no middleware hop between them), for
the lowest latency. Parameters carry the stage prefix: ``observer.fast_gains``,
``friction.model``, ``cutting.mass``. ``--params-file`` takes the separate nodes' files as they
are (sections ``/**/velocity_observer``, ``/**/friction_estimator``, ``/**/cutting_estimator``
map onto the prefixed names) as well as this node's own prefixed form; repeated files merge in
order, and a prefixed value (``-p friction.model:=II``, a ``needle_pipeline`` section) wins.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from needle_msgs.msg import CuttingForce, FrictionEstimate, VelocityEstimate

from . import cutting_node, diagnostics, friction_node
from .conversions import JointIndex, friction_msg, stamp_to_sec, velocity_msg
from .cutting import CuttingConfig, saturated
from .diagnostics import NodeDiagnostics, arrival
from .friction import FrictionConfig
from .input_monitor import InputMonitor
from .observer import ObserverConfig
from .params import PIPELINE_PREFIXES, ConfigError, stage_parameters
from .pipeline import EstimatorPipeline
from .ros_support import (
    ConfigParameters,
    DropCounter,
    add_parameter_defaults,
    config_parameters,
    describe_values,
    estimate_qos,
    format_help,
    log_start,
    params_files,
    sensor_qos,
    spin,
    warn_unconnected_inputs,
)

TOPICS = (('in', 'joint_states', 'sensor_msgs/msg/JointState (sensor QoS)'),
          ('in', 'wrench', 'geometry_msgs/msg/WrenchStamped (sensor QoS)'),
          ('out', 'velocity', 'needle_msgs/msg/VelocityEstimate (reliable)'),
          ('out', 'friction', 'needle_msgs/msg/FrictionEstimate (reliable)'),
          ('out', 'cutting_force', 'needle_msgs/msg/CuttingForce (reliable)'),
          ('srv', '~/tare', 'std_srvs/srv/Trigger: restart the F/T bias tare'),
          diagnostics.TOPIC)
STAGES = (('observer', ObserverConfig), ('friction', FrictionConfig), ('cutting', CuttingConfig))


def node_file_defaults(files: Sequence[str]) -> dict[str, object]:
    """The separate nodes' sections of ``files`` as this node's prefixed parameters.

    Raises:
        ConfigError: A misspelt section or a parameter no stage declares (closest name given).

    """
    staged = stage_parameters(files, known={stage: cls.parameter_names()
                                            for stage, cls in STAGES}, require_entry=False)
    out: dict[str, object] = dict(staged[''])
    for stage in PIPELINE_PREFIXES.values():
        out.update({f'{stage}.{name}': value for name, value in staged[stage].items()})
    return out

# (each subscription gets its own copy of the sensor profile: rclpy writes the overrides
# into the profile object it is given)
# Input QoS can be set per topic: qos_overrides./needle/joint_states.subscription.depth etc.
QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()


class NeedlePipelineNode(Node):
    """The three estimators on one executor, stages called in-process."""

    def __init__(self, node_params_files: Sequence[str] = (), **kwargs: Any) -> None:
        """Declare the three stages' parameters, create the pipeline and the endpoints.

        Args:
            node_params_files: Parameter files whose separate-node sections give the stages'
                start values (``main`` passes the ``--params-file`` paths of the command line).
            **kwargs: Passed to ``rclpy.node.Node``.

        """
        kwargs.setdefault('namespace', 'needle')
        super().__init__('needle_pipeline', **kwargs)
        try:
            add_parameter_defaults(self, node_file_defaults(node_params_files))
        except ConfigError as exc:
            raise SystemExit(f'needle_pipeline: {exc}') from None
        self.observer_params = ConfigParameters(self, ObserverConfig, prefix='observer',
                                                on_change=self._reconfigure)
        self.friction_params = ConfigParameters(self, FrictionConfig, prefix='friction',
                                                on_change=self._reconfigure)
        self.cutting_params = ConfigParameters(self, CuttingConfig, prefix='cutting',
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
        joint_sub = self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                             sensor_qos(),
                                             qos_overriding_options=QOS_OVERRIDES)
        wrench_sub = self.create_subscription(WrenchStamped, 'wrench', self._on_wrench,
                                              sensor_qos(),
                                              qos_overriding_options=QOS_OVERRIDES)
        self.create_service(Trigger, '~/tare', self._on_tare)
        self.create_timer(0.005, self._flush)
        files = f' from {", ".join(node_params_files)}' if node_params_files else ''
        log_start(self, 'needle_pipeline: '
                  + describe_values(self.friction_params, friction_node.KEY_PARAMETERS,
                                    legend=False) + ', '
                  + describe_values(self.cutting_params, cutting_node.KEY_PARAMETERS)
                  .removesuffix(')') + f'{files}); in '
                  f'{joint_sub.topic_name} (depth {joint_sub.qos_profile.depth}), '
                  f'{wrench_sub.topic_name} (depth {wrench_sub.qos_profile.depth}); out '
                  f'{self.velocity_pub.topic_name}, {self.friction_pub.topic_name}, '
                  f'{self.cutting_pub.topic_name} (depth {qos.depth})')
        warn_unconnected_inputs(self, ['joint_states', 'wrench'])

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
            self.drops.drop(self.joint.problem(msg.name, msg.position))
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
        if saturated(msg.wrench.force.z, self.pipeline.cutting.config.force_range):
            self.drops.drop('wrench force.z at or beyond force_range (saturated)')
            return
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


def help_text() -> str:
    """``needle_pipeline --help``."""
    parameters = [item for stage, cls in STAGES for item in config_parameters(stage, cls)]
    parameters += diagnostics.help_parameters()
    return format_help('needle_pipeline', __doc__ or '', TOPICS, parameters, extra=(
        'example: needle_pipeline --ros-args -p use_sim_time:=true --params-file '
        'share/needle_force_estimator/config/porcine_liver.yaml'))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator needle_pipeline``."""
    files = params_files(sys.argv if args is None else args)
    return spin(lambda: NeedlePipelineNode(node_params_files=files), args,
                help_text=help_text)


if __name__ == '__main__':
    raise SystemExit(main())
