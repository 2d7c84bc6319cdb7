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

from . import diagnostics
from .conversions import friction_msg, stamp_to_sec
from .diagnostics import NodeDiagnostics, arrival
from .friction import FrictionConfig
from .input_monitor import InputMonitor
from .observer import ObserverOutput
from .pipeline import FrictionStage
from .ros_support import (
    ConfigParameters,
    DropCounter,
    describe_values,
    estimate_qos,
    log_start,
    warn_unconnected_inputs,
)

TOPICS = (('in', 'velocity', 'needle_msgs/msg/VelocityEstimate (reliable)'),
          ('in', 'cutting_force', "needle_msgs/msg/CuttingForce (contact_mode 'detected')"),
          ('out', 'friction', 'needle_msgs/msg/FrictionEstimate (reliable)'))
KEY_PARAMETERS = ('model', 'contact_mode', 'sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c',
                  'alpha', 'entry_position')


class FrictionEstimatorNode(Node):
    """Thin wrapper: parameters -> :class:`FrictionConfig`, VelocityEstimate -> core -> message."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, create the model, the subscriptions and the publisher."""
        kwargs.setdefault('namespace', 'needle')
        super().__init__('friction_estimator', **kwargs)
        self.params = ConfigParameters(self, FrictionConfig, on_change=self._reconfigure)
        self.stage = FrictionStage(self.params.config)
        self.drops = DropCounter(self)
        self.samples = 0
        self.velocity_input = InputMonitor('velocity')
        self.diagnostics = NodeDiagnostics(self, {'velocity': self.velocity_input}, self.drops,
                                           values=self._status_values)
        self.publisher = self.create_publisher(FrictionEstimate, 'friction', estimate_qos())
        sub = self.create_subscription(VelocityEstimate, 'velocity', self._on_velocity,
                                       estimate_qos())
        self.create_subscription(CuttingForce, 'cutting_force', self._on_cutting, estimate_qos())
        log_start(self, 'friction_estimator: ' + describe_values(self.params, KEY_PARAMETERS)
                  + f'; in {sub.topic_name} (depth {sub.qos_profile.depth}), out '
                  f'{self.publisher.topic_name} (depth {self.publisher.qos_profile.depth})')
        inputs = ['velocity'] + (['cutting_force']
                                 if self.params.config.contact_mode == 'detected' else [])
        warn_unconnected_inputs(self, inputs)

    def _reconfigure(self, config: FrictionConfig) -> None:
        self.stage.reconfigure(config)

    def _status_values(self) -> dict[str, object]:
        entry = self.stage.contact.entry_position
        return {'model': self.stage.config.model,
                'tissue entry [m]': 'not detected' if entry is None else entry}

    def _on_velocity(self, msg: VelocityEstimate) -> None:
        self.velocity_input.observe(stamp_to_sec(msg.header.stamp), arrival())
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
        self.get_logger().info(f'{self.samples} friction samples; '
                               f'{self.velocity_input.summary()}; {self.drops.summary()}')


#: ``friction_estimator --help`` and the entry point (``ros2 run ... friction_estimator``).
help_text, main = diagnostics.node_entry('friction_estimator', __doc__, TOPICS, FrictionConfig,
                                         FrictionEstimatorNode)


if __name__ == '__main__':
    raise SystemExit(main())
