"""``friction_estimator``: friction model (I, II, III-A, III-B, Karnopp) per velocity sample.

Subscribes ``velocity`` (``needle_msgs/VelocityEstimate``), publishes ``friction``
(``needle_msgs/FrictionEstimate``) with the velocity sample's stamp. In ``contact_mode:=detected``
it also subscribes ``cutting_force`` and takes the tissue entry from the first puncture the
cutting estimator detects.
"""

from __future__ import annotations

import math
from typing import Any

from rclpy.node import Node

from needle_msgs.msg import CuttingForce, FrictionEstimate, VelocityEstimate

from .conversions import friction_msg, stamp_to_sec
from .friction import FrictionConfig
from .observer import ObserverOutput
from .pipeline import FrictionStage
from .ros_support import ConfigParameters, DropCounter, estimate_qos, spin

POSITIVE = (0.0, 1e9)
RANGES = {'sigma0': POSITIVE, 'sigma1': POSITIVE, 'sigma2': POSITIVE, 'mu_s': POSITIVE,
          'mu_c': POSITIVE, 'alpha': POSITIVE, 'lambda': (1e-3, 100.0),
          'ramp_width': (0.0, 10.0), 'reference_length': (0.0, 10.0),
          'karnopp_coulomb': POSITIVE, 'karnopp_viscous': POSITIVE,
          'contact_length': (0.0, 10.0), 'entry_position': (-10.0, 10.0),
          'tissue_thickness': (0.0, 10.0), 'tissue_stiffness': POSITIVE,
          'tissue_damping': POSITIVE, 'displacement_deadband': (0.0, 1e-2)}


class FrictionEstimatorNode(Node):
    """Thin wrapper: parameters -> :class:`FrictionConfig`, VelocityEstimate -> core -> message."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, create the model, the subscriptions and the publisher."""
        kwargs.setdefault('namespace', 'needle')
        super().__init__('friction_estimator', **kwargs)
        self.params = ConfigParameters(self, FrictionConfig, on_change=self._reconfigure,
                                       ranges=RANGES)
        self.stage = FrictionStage(self.params.config)
        self.drops = DropCounter(self)
        self.samples = 0
        self.publisher = self.create_publisher(FrictionEstimate, 'friction', estimate_qos())
        self.create_subscription(VelocityEstimate, 'velocity', self._on_velocity, estimate_qos())
        self.create_subscription(CuttingForce, 'cutting_force', self._on_cutting, estimate_qos())

    def _reconfigure(self, config: FrictionConfig) -> None:
        self.stage.reconfigure(config)

    def _on_velocity(self, msg: VelocityEstimate) -> None:
        sample = ObserverOutput(msg.position, msg.velocity_fast, msg.velocity_slow,
                                msg.acceleration, msg.reset)
        out = self.stage.update(stamp_to_sec(msg.header.stamp), sample)
        if out is None:
            self.drops.drop('non-finite velocity estimate')
            return
        self.samples += 1
        self.publisher.publish(friction_msg(msg.header, self.stage.config.model, out))

    def _on_cutting(self, msg: CuttingForce) -> None:
        contact = self.stage.contact
        if (self.stage.config.contact_mode == 'detected' and contact.entry_position is None
                and math.isfinite(msg.entry_position)):
            contact.set_entry(msg.entry_position)
            self.get_logger().info(
                f'tissue entry detected at insertion position {msg.entry_position:.4f} m')

    def close(self) -> None:
        """Log what was processed."""
        self.get_logger().info(f'{self.samples} friction samples; {self.drops.summary()}')


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator friction_estimator``."""
    return spin(FrictionEstimatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
