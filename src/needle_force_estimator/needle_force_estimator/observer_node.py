"""``velocity_observer``: fast/slow high-gain observers on one joint of ``joint_states``.

Subscribes ``joint_states`` (sensor QoS), publishes ``velocity`` (``needle_msgs/VelocityEstimate``,
reliable) for every accepted joint sample, stamped with the sample's stamp. Topics are relative:
the default namespace ``/needle`` places them at ``/needle/joint_states`` and ``/needle/velocity``.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState

from needle_msgs.msg import VelocityEstimate

from . import diagnostics
from .conversions import JointIndex, stamp_to_sec, velocity_msg
from .diagnostics import NodeDiagnostics, arrival
from .input_monitor import InputMonitor
from .observer import ObserverConfig, VelocityObserver
from .ros_support import (
    ConfigParameters,
    DropCounter,
    describe_values,
    estimate_qos,
    log_start,
    sensor_qos,
    warn_unconnected_inputs,
)

TOPICS = (('in', 'joint_states', 'sensor_msgs/msg/JointState (sensor QoS)'),
          ('out', 'velocity', 'needle_msgs/msg/VelocityEstimate (reliable)'))


# Input QoS can be set per topic: qos_overrides./needle/joint_states.subscription.depth etc.
QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()


class VelocityObserverNode(Node):
    """Thin wrapper: parameters -> :class:`ObserverConfig`, JointState -> core -> message."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, create the observer, the subscription and the publisher."""
        kwargs.setdefault('namespace', 'needle')
        super().__init__('velocity_observer', **kwargs)
        self.params = ConfigParameters(self, ObserverConfig, on_change=self._reconfigure)
        self.drops = DropCounter(self)
        self.samples = 0
        self.resets = 0
        self.joint_states = InputMonitor('joint_states')
        self.diagnostics = NodeDiagnostics(self, {'joint_states': self.joint_states}, self.drops,
                                           values=lambda: {'observer resets': self.resets})
        self._reconfigure(self.params.config)
        self.publisher = self.create_publisher(VelocityEstimate, 'velocity', estimate_qos())
        sub = self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                       sensor_qos(), qos_overriding_options=QOS_OVERRIDES)
        log_start(self, f'velocity_observer: joint {self.params.config.joint!r}, '
                  + describe_values(self.params, ('fast_gains', 'slow_gains', 'epsilon'))
                  + f'; in {sub.topic_name} (depth {sub.qos_profile.depth}), out '
                  f'{self.publisher.topic_name} (depth {self.publisher.qos_profile.depth})')
        warn_unconnected_inputs(self, ['joint_states'])

    def _reconfigure(self, config: ObserverConfig) -> None:
        # New gains restart the observers from the next sample (reset=True on it).
        self.observer = VelocityObserver(config)
        self.joint = JointIndex(config.joint)

    def _on_joint_state(self, msg: JointState) -> None:
        self.joint_states.observe(stamp_to_sec(msg.header.stamp), arrival())
        position = self.joint.position(msg.name, msg.position)
        if position is None:
            self.drops.drop(self.joint.problem(msg.name, msg.position))
            return
        out = self.observer.update(stamp_to_sec(msg.header.stamp), position)
        if out is None:
            self.drops.drop('non-finite or repeated joint sample')
            return
        self.samples += 1
        self.resets += out.reset
        self.publisher.publish(velocity_msg(msg.header, self.joint.joint, out))

    def close(self) -> None:
        """Log what was processed."""
        self.get_logger().info(f'{self.samples} velocity samples; {self.joint_states.summary()}; '
                               f'{self.drops.summary()}')


#: ``velocity_observer --help`` and the entry point (``ros2 run ... velocity_observer``).
help_text, main = diagnostics.node_entry('velocity_observer', __doc__, TOPICS, ObserverConfig,
                                         VelocityObserverNode)


if __name__ == '__main__':
    raise SystemExit(main())
