"""``velocity_observer``: fast/slow high-gain observers on one joint of ``joint_states``.

Subscribes ``joint_states`` (sensor QoS), publishes ``velocity`` (``needle_msgs/VelocityEstimate``,
reliable) for every accepted joint sample, stamped with the sample's stamp. Topics are relative:
the default namespace ``/needle`` places them at ``/needle/joint_states`` and ``/needle/velocity``.
"""

from __future__ import annotations

from typing import Any

from sensor_msgs.msg import JointState

from needle_common import diagnostics
from needle_common.ros_support import (
    ConfigParameters,
    describe_values,
    log_start,
    warn_unconnected_inputs,
)
from needle_msgs.msg import VelocityEstimate

from ..core.observer import VelocityObserver
from ..core.observer_config import ObserverConfig
from .conversions import JointStateReader, velocity_cdr
from .live_node import EstimatorNode

TOPICS = (('in', 'joint_states', 'sensor_msgs/msg/JointState (sensor QoS)'),
          ('out', 'velocity', 'needle_msgs/msg/VelocityEstimate (reliable)'))


class VelocityObserverNode(EstimatorNode):
    """Thin wrapper: parameters -> :class:`ObserverConfig`, JointState -> core -> message."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters, create the observer, the subscription and the publisher."""
        super().__init__('velocity_observer', ['joint_states'], **kwargs)
        self.params = ConfigParameters(self, ObserverConfig, on_change=self._reconfigure)
        self.resets = 0
        self.start_diagnostics(lambda: {'observer resets': self.resets})
        self._reconfigure(self.params.config)
        self.publisher = self.output(VelocityEstimate, 'velocity')
        sub = self.subscribe(JointState, 'joint_states', self._on_joint_state, sensor=True)
        log_start(self, f'velocity_observer: joint {self.params.config.joint!r}, '
                  + describe_values(self.params, ('fast_gains', 'slow_gains', 'epsilon'))
                  + f'; in {sub.topic_name} (depth {sub.qos_profile.depth}), out '
                  f'{self.publisher.topic_name} (depth {self.publisher.qos_profile.depth})')
        warn_unconnected_inputs(self, ['joint_states'])

    def _reconfigure(self, config: ObserverConfig) -> None:
        # New gains restart the observers from the next sample (reset=True on it).
        self.observer = VelocityObserver(config)
        self.reader = JointStateReader(config.joint)

    def _on_joint_state(self, data: bytes) -> None:
        sample = self.joint_sample(self.reader, data)
        if sample is None:
            return
        token, stamp, position = sample
        out = self.observer.update(stamp, position)
        if out is None:
            self.drops.drop('non-finite or repeated joint sample')
            return
        self.resets += out.reset
        self.send(self.publisher, 'velocity', velocity_cdr(token, self.reader.joint, out))


#: ``velocity_observer --help`` and the entry point (``ros2 run ... velocity_observer``).
help_text, main = diagnostics.node_entry('velocity_observer', __doc__, TOPICS, ObserverConfig,
                                         VelocityObserverNode)


if __name__ == '__main__':
    raise SystemExit(main())
