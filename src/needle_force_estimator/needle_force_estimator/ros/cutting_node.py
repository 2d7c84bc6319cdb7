"""``cutting_estimator``: tip cutting force for every wrench sample.

Subscribes ``wrench`` (``geometry_msgs/WrenchStamped``, sensor QoS), ``velocity`` and
``friction`` (reliable); publishes ``cutting_force`` (``needle_msgs/CuttingForce``) stamped with
the wrench stamp, in wrench order. A wrench sample whose estimate is not in yet is held up to
``max_wait`` (node clock: sim time under ``use_sim_time``); after that the newest estimate is held
and flagged stale when it is older than ``max_estimate_age``. ``~/tare`` (std_srvs/Trigger)
restarts the F/T bias tare.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.publisher import Publisher
from std_srvs.srv import Trigger

from needle_common import diagnostics
from needle_common.params import ConfigError
from needle_common.ros_support import (
    ConfigParameters,
    describe_values,
    estimate_qos,
    log_start,
    params_files,
    spin,
    warn_unconnected_inputs,
)
from needle_msgs.msg import CuttingForce, FrictionEstimate, VelocityEstimate

from ..core.cutting import tare_line
from ..core.cutting_config import CuttingConfig
from ..core.friction_config import FrictionConfig
from ..core.pipeline import KEY_PARAMETERS as SHARED_KEYS
from ..core.pipeline import CuttingResult, CuttingStage
from ..core.tissue_bank import TissueBank
from .conversions import FRICTION, VELOCITY, cutting_cdr, estimate_sample
from .live_node import EstimatorNode, log_facts, share_facts

READ_ONLY = ('buffer_capacity',)
TOPICS = (('in', 'wrench', 'geometry_msgs/msg/WrenchStamped (sensor QoS)'),
          ('in', 'velocity', 'needle_msgs/msg/VelocityEstimate (reliable)'),
          ('in', 'friction', 'needle_msgs/msg/FrictionEstimate (reliable)'),
          ('out', 'cutting_force', 'needle_msgs/msg/CuttingForce (reliable)'),
          ('srv', '~/tare', 'std_srvs/srv/Trigger: restart the F/T bias tare'))
KEY_PARAMETERS = SHARED_KEYS['cutting']
_FRICTION_FORCE = FRICTION.names.index('force')
_CONTACT_LENGTH = FRICTION.names.index('contact_length')


class CuttingOutputs:
    """A cutting stage's outputs on a node: ``cutting_force``, ``~/tare`` and the wait timer.

    Publishes every processed wrench sample (stamped with its token), counts the dropped ones
    and keeps the newest output for ``/diagnostics``. Shared by ``cutting_estimator`` and
    ``needle_pipeline``.

    Args:
        node: The node.
        stage: The cutting stage (reconfigured in place; never replaced).
        process: Processes the held wrench samples (default: the stage's ``process``).

    """

    def __init__(self, node: EstimatorNode, stage: CuttingStage,
                 process: Callable[[float | None], list[CuttingResult]] | None = None) -> None:
        """Create the publisher, the tare service and the timer that ends waits."""
        self.node = node
        self.stage = stage
        #: what processes the held samples: the stage's own, or the pipeline's (tissue choice)
        self.process = process if process is not None else stage.process
        self.last_output: Any = None
        self._tare_said = False
        self.publisher: Publisher = node.output(CuttingForce, 'cutting_force')
        node.create_service(Trigger, '~/tare', self._on_tare)
        node.create_timer(0.005, self.flush)

    def publish(self, results: list[CuttingResult]) -> None:
        """Publish processed wrench samples; count the dropped ones."""
        node, entry = self.node, self.stage.estimator.entry_detected_position
        for result in results:
            if result.output is None:
                node.drops.drop(
                    f'wrench sample without a usable estimate ({result.status.name.lower()})'
                    if result.status.name in ('MISSING', 'STALE') else
                    'non-finite or out-of-order wrench sample')
                continue
            self.last_output = result.output
            node.send(self.publisher, 'cutting_force', cutting_cdr(result.token, result.output,
                                                                   entry))
        if not self._tare_said and self.stage.estimator.tare_at_contact is not None:
            self._say_tare()

    def _say_tare(self) -> None:
        """Say once, at the first contact, whether the F/T tare completed before it."""
        self._tare_said = True
        estimator, config = self.stage.estimator, self.stage.config
        line, missed = tare_line(estimator.tare_at_contact, estimator.bias,
                                 config.tare_samples, config.entry_position)
        partial = (estimator.tare_at_contact or 0) < config.tare_samples
        logger = self.node.get_logger()
        (logger.warning if missed or partial else logger.info)(line)

    def flush(self) -> None:
        """Emit the held wrench samples whose estimate arrived or whose wait ran out."""
        if self.stage.pending:
            self.publish(self.process(self.node.now()))

    def close(self) -> None:
        """Count the wrench samples still held at shutdown (their estimate never came)."""
        for _ in range(self.stage.pending):
            self.node.drops.drop('wrench sample held at shutdown (its estimate never came)')

    def status(self) -> dict[str, object]:
        """Key values for /diagnostics: age and staleness of the newest output's estimate."""
        output = self.last_output
        if output is None:
            return {'estimate': 'none published yet'}
        return {'estimate age [s]': output.estimate_age,
                'estimate stale': output.estimate_stale, 'punctures': output.puncture_count}

    def _on_tare(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        samples = self.stage.estimator.tare()
        response.success = True
        response.message = (f'tare restarted: averaging the next {samples} samples taken '
                            'outside the tissue with the needle at rest')
        self.node.get_logger().info(response.message)
        return response


class CuttingEstimatorNode(EstimatorNode):
    """Thin wrapper: parameters -> :class:`CuttingConfig`, messages -> stage -> CuttingForce."""

    def __init__(self, node_params_files: Sequence[str] = (), **kwargs: Any) -> None:
        """Declare parameters, create the stage, subscriptions, publisher, service and timer.

        Args:
            node_params_files: The ``--params-file`` paths of the command line: the set-up's
                facts any section of them gives (``entry_position`` in friction_estimator's)
                reach this node too (:func:`.live_node.share_facts`).
            **kwargs: Passed to ``rclpy.node.Node``.

        """
        super().__init__('cutting_estimator', ['wrench', 'velocity', 'friction'], **kwargs)
        facts = share_facts(self, node_params_files, 'cutting')
        self.params = ConfigParameters(self, CuttingConfig, on_change=self._reconfigure,
                                       read_only=READ_ONLY)
        # the 1-sigma's bank of one hypothesis reads the friction section the files give
        # (the tip-free margin, the tissue thickness, the error floor), as process_bag does
        try:
            bank_friction = FrictionConfig.from_parameters(facts.values.get('friction', {}))
        except ConfigError as exc:
            raise SystemExit(f'cutting_estimator: {exc}') from None
        self.stage = CuttingStage(self.params.config, bank=TissueBank(
            bank_friction, self.params.config, []))
        self.cutting = CuttingOutputs(self, self.stage)
        self.start_diagnostics(self.cutting.status)
        self.subscribe(VelocityEstimate, 'velocity', self._on_velocity, sensor=False)
        self.subscribe(FrictionEstimate, 'friction', self._on_friction, sensor=False)
        sub = self.subscribe(WrenchStamped, 'wrench', self._on_wrench, sensor=True)
        log_start(self, 'cutting_estimator: ' + describe_values(self.params, KEY_PARAMETERS)
                  + f'; in {sub.topic_name} (depth {sub.qos_profile.depth}), velocity, '
                  f'friction (depth {estimate_qos().depth}), out '
                  f'{self.cutting.publisher.topic_name}')
        log_facts(self, facts, 'cutting')
        warn_unconnected_inputs(self, ['wrench', 'velocity', 'friction'])

    def _reconfigure(self, config: CuttingConfig) -> None:
        self.stage.reconfigure(config)

    def close(self) -> None:
        """Count the held wrench samples, then log the summary."""
        self.cutting.close()
        super().close()

    def _on_velocity(self, data: bytes) -> None:
        token, values = estimate_sample(VELOCITY, data, VelocityEstimate)
        stamp = self.accept('velocity', token)
        if not self.stage.buffer.push_velocity(stamp, *values[:4]):
            self.drops.drop('velocity estimate refused (non-finite or too old)')

    def _on_friction(self, data: bytes) -> None:
        token, values = estimate_sample(FRICTION, data, FrictionEstimate)
        stamp = self.accept('friction', token)
        if not self.stage.buffer.push_friction(stamp, values[_FRICTION_FORCE],
                                                values[_CONTACT_LENGTH]):
            self.drops.drop('friction estimate refused (non-finite or too old)')
            return
        if self.stage.pending:
            self.cutting.flush()

    def _on_wrench(self, data: bytes) -> None:
        sample = self.wrench_input(data, self.stage.config.force_range)
        if sample is None:
            return
        token, stamp, force_z = sample
        self.stage.add_wrench(stamp, force_z, token)
        self.cutting.flush()


#: ``cutting_estimator --help``.
help_text, _ = diagnostics.node_entry('cutting_estimator', __doc__, TOPICS, CuttingConfig,
                                      CuttingEstimatorNode)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_force_estimator cutting_estimator``."""
    files = params_files(sys.argv if args is None else args)
    return spin(lambda: CuttingEstimatorNode(node_params_files=files), args,
                help_text=help_text)


if __name__ == '__main__':
    raise SystemExit(main())
