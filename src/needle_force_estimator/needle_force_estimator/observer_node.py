"""``velocity_observer``: fast/slow high-gain observers on one joint of ``joint_states``.

Subscribes ``joint_states`` (sensor QoS), publishes ``velocity`` (``needle_msgs/VelocityEstimate``,
reliable) for every accepted joint sample, stamped with the sample's stamp. Topics are relative:
the default namespace ``/needle`` places them at ``/needle/joint_states`` and ``/needle/velocity``.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState

from needle_msgs.msg import VelocityEstimate

from .conversions import JointIndex, stamp_to_sec, velocity_msg
from .observer import ObserverConfig, VelocityObserver
from .ros_support import ConfigParameters, DropCounter, estimate_qos, spin

RANGES = {'joint_scale': (-1e6, 1e6), 'epsilon': (1e-6, 1e3), 'reset_gap': (1e-4, 60.0),
          'acceleration_cutoff': (1e-3, 1e3), 'zero_lag_cutoff': (1e-3, 1e3)}


# Input QoS can be set per topic: qos_overrides./needle/joint_states.subscription.depth etc.
QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()


class VelocityObserverNode(Node):
    """Thin wrapper: parameters -> :class:`ObserverConfig`, JointState -> core -> message."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, create the observer, the subscription and the publisher."""
        kwargs.setdefault('namespace', 'needle')
        super().__init__('velocity_observer', **kwargs)
        self.params = ConfigParameters(self, ObserverConfig, on_change=self._reconfigure,
                                       ranges=RANGES)
        self.drops = DropCounter(self)
        self.samples = 0
        self._reconfigure(self.params.config)
        self.publisher = self.create_publisher(VelocityEstimate, 'velocity', estimate_qos())
        self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 qos_profile_sensor_data, qos_overriding_options=QOS_OVERRIDES)

    def _reconfigure(self, config: ObserverConfig) -> None:
        # New gains restart the observers from the next sample (reset=True on it).
        self.observer = VelocityObserver(config)
        self.joint = JointIndex(config.joint)

    def _on_joint_state(self, msg: JointState) -> None:
        position = self.joint.position(msg.name, msg.position)
        if position is None:
            self.drops.drop(f'joint {self.joint.joint!r} missing from joint_states')
            return
        out = self.observer.update(stamp_to_sec(msg.header.stamp), position)
        if out is None:
            self.drops.drop('non-finite or repeated joint sample')
            return
        self.samples += 1
        self.publisher.publish(velocity_msg(msg.header, self.joint.joint, out))

    def close(self) -> None:
        """Log what was processed."""
        self.get_logger().info(f'{self.samples} velocity samples; {self.drops.summary()}')


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator velocity_observer``."""
    return spin(VelocityObserverNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
