"""``friction_estimator``: friction model (I, II, III-A, III-B, Karnopp) per velocity sample.

Subscribes ``velocity`` (``needle_msgs/VelocityEstimate``), publishes ``friction``
(``needle_msgs/FrictionEstimate``) with the velocity sample's stamp. In ``contact_mode:=detected``
it also subscribes ``cutting_force`` and takes the tissue entry from the first puncture the
cutting estimator detects. With ``needle_radius`` > 0 at start (a spinning needle) it also
subscribes ``joint_states`` and gives each velocity sample the ``needle_rotation`` position of
the joint sample with its stamp (none arrived: no spin for that sample).
"""

from __future__ import annotations

import math
import sys
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

from sensor_msgs.msg import JointState

from needle_common import diagnostics, ros_support
from needle_msgs.msg import CuttingForce, FrictionEstimate, VelocityEstimate

from ..core.friction_config import ROTATION_JOINT, FrictionConfig
from ..core.observer_config import ObserverOutput
from ..core.pipeline import KEY_PARAMETERS as SHARED_KEYS
from ..core.pipeline import FrictionStage
from .conversions import (
    CUTTING,
    VELOCITY,
    JointStateReader,
    estimate_sample,
    friction_cdr,
)
from .live_node import EstimatorNode, log_facts, share_facts

TOPICS = (('in', 'velocity', 'needle_msgs/msg/VelocityEstimate (reliable)'),
          ('in', 'cutting_force', "needle_msgs/msg/CuttingForce (contact_mode 'detected')"),
          ('in', 'joint_states', 'sensor_msgs/msg/JointState (needle_radius > 0: the rotation)'),
          ('out', 'friction', 'needle_msgs/msg/FrictionEstimate (reliable)'))
KEY_PARAMETERS = SHARED_KEYS['friction']
_ENTRY = CUTTING.names.index('entry_position')
#: Rotation samples kept for the velocity samples not yet in (1 s of joint states at 1 kHz).
ROTATIONS_KEPT = 1000


class FrictionEstimatorNode(EstimatorNode):
    """Thin wrapper: parameters -> :class:`FrictionConfig`, VelocityEstimate -> core -> message."""

    def __init__(self, node_params_files: Sequence[str] = (), **kwargs: Any) -> None:
        """Declare parameters, create the model, the subscriptions and the publisher.

        Args:
            node_params_files: The ``--params-file`` paths of the command line: the set-up's
                facts any section of them gives (``entry_position`` in cutting_estimator's)
                reach this node too (:func:`.live_node.share_facts`).
            **kwargs: Passed to ``rclpy.node.Node``.

        """
        super().__init__('friction_estimator', ['velocity'], **kwargs)
        facts = share_facts(self, node_params_files, 'friction')
        self.params = ros_support.ConfigParameters(self, FrictionConfig,
                                                   on_change=self._reconfigure)
        self.stage = FrictionStage(self.params.config)
        self.start_diagnostics(self._status_values)
        self.publisher = self.output(FrictionEstimate, 'friction')
        sub = self.subscribe(VelocityEstimate, 'velocity', self._on_velocity, sensor=False)
        self.subscribe(CuttingForce, 'cutting_force', self._on_cutting, sensor=False)
        #: the rotation joint by joint stamp (sec, nanosec), for the velocity samples to come
        self._rotations: OrderedDict[tuple[int, int], float] = OrderedDict()
        self._rotation_reader = JointStateReader(ROTATION_JOINT)
        #: the newest rotation received (its stamp), and the velocity samples that took it
        #: because their own joint sample had not arrived
        self._last_rotation: tuple[tuple[int, int], float] = ((-1, 0), math.nan)
        self.rotation_misses = 0
        if self.params.config.needle_radius > 0.0:
            self.subscribe(JointState, 'joint_states', self._on_joint_state, sensor=True)
        ros_support.log_start(
            self, 'friction_estimator: ' + ros_support.describe_values(self.params, KEY_PARAMETERS)
            + f'; in {sub.topic_name} (depth {sub.qos_profile.depth}), out '
            f'{self.publisher.topic_name} (depth {self.publisher.qos_profile.depth})')
        log_facts(self, facts, 'friction')
        if self.params.config.live_ignores:
            self.get_logger().warning(self.params.config.live_ignores)
        if self.params.config.notice:
            self.get_logger().warning(self.params.config.notice)
        inputs = ['velocity'] + (['cutting_force']
                                 if self.params.config.contact_mode == 'detected' else [])
        ros_support.warn_unconnected_inputs(self, inputs)

    def _reconfigure(self, config: FrictionConfig) -> None:
        self.stage.reconfigure(config)

    def _status_values(self) -> dict[str, object]:
        entry = self.stage.contact.entry_position
        return {'model': self.stage.config.model,
                'tissue entry [m]': 'not detected' if entry is None else entry,
                'rotation from the previous joint sample': self.rotation_misses}

    def _on_velocity(self, data: bytes) -> None:
        token, values = estimate_sample(VELOCITY, data, VelocityEstimate)
        stamp = self.accept('velocity', token)
        rotation = self._rotations.pop((token[0], token[1]), math.nan)
        if math.isnan(rotation) and self._last_rotation[0] <= (token[0], token[1]):
            # its joint sample not in (yet, or lost: best-effort input): the newest rotation
            # before it, a sample old, rather than a spin that stops and starts
            self.rotation_misses += 1
            rotation = self._last_rotation[1]
        out = self.stage.update(stamp, ObserverOutput(*values), rotation)
        if out is None:
            self.drops.drop('non-finite velocity estimate')
            return
        self.send(self.publisher, 'friction', friction_cdr(token, self.stage.config.model, out))

    def _on_joint_state(self, data: bytes) -> None:
        try:
            token, rotation = self._rotation_reader.read(data)
        except ValueError:  # no rotation joint in this message: no spin for its sample
            return
        self._rotations[token[0], token[1]] = rotation
        if (token[0], token[1]) >= self._last_rotation[0]:
            self._last_rotation = ((token[0], token[1]), rotation)
        while len(self._rotations) > ROTATIONS_KEPT:
            self._rotations.popitem(last=False)

    def _on_cutting(self, data: bytes) -> None:
        contact = self.stage.contact
        if self.stage.config.contact_mode != 'detected' or contact.entry_position is not None:
            return
        entry = estimate_sample(CUTTING, data, CuttingForce)[1][_ENTRY]
        if math.isfinite(entry):
            contact.set_entry(entry)
            self.get_logger().info(f'tissue entry detected at insertion position {entry:.4f} m')


#: ``friction_estimator --help``.
help_text, _ = diagnostics.node_entry('friction_estimator', __doc__, TOPICS, FrictionConfig,
                                      FrictionEstimatorNode)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator friction_estimator``."""
    files = ros_support.params_files(sys.argv if args is None else args)
    return ros_support.spin(lambda: FrictionEstimatorNode(node_params_files=files), args,
                            help_text=help_text)


if __name__ == '__main__':
    raise SystemExit(main())
