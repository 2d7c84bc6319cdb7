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

import math
import sys
from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from needle_common import diagnostics
from needle_common.param_files import stage_parameters
from needle_common.params import ConfigError
from needle_common.ros_support import (
    ConfigParameters,
    add_parameter_defaults,
    config_parameters,
    describe_values,
    format_help,
    log_start,
    params_files,
    spin,
    warn_unconnected_inputs,
)
from needle_msgs.msg import FrictionEstimate, TissueEstimate, VelocityEstimate

from ..core.cutting_config import CuttingConfig
from ..core.friction_config import ROTATION_JOINT, FrictionConfig
from ..core.observer_config import ObserverConfig
from ..core.pipeline import (
    KEY_PARAMETERS,
    STAGES,
    CuttingResult,
    EstimatorPipeline,
    merge,
    shared_names,
    stage_names,
)
from . import cutting_node
from .conversions import (
    JointStateReader,
    friction_cdr,
    joint_position_or_nan,
    tissue_msg,
    velocity_cdr,
)
from .live_node import EstimatorNode, log_facts, share_facts

TOPICS = (('in', 'joint_states', 'sensor_msgs/msg/JointState (sensor QoS)'),
          ('in', 'wrench', 'geometry_msgs/msg/WrenchStamped (sensor QoS)'),
          ('out', 'velocity', 'needle_msgs/msg/VelocityEstimate (reliable)'),
          ('out', 'friction', 'needle_msgs/msg/FrictionEstimate (reliable)'),
          ('out', 'cutting_force', 'needle_msgs/msg/CuttingForce (reliable)'),
          ('out', 'tissue_estimate', 'needle_msgs/msg/TissueEstimate (reliable; at most '
           '10 Hz of the wrench stamps, while the tissue bank weighs tissue hypotheses)'),
          ('srv', '~/tare', 'std_srvs/srv/Trigger: restart the F/T bias tare'),
          diagnostics.TOPIC)


def node_file_defaults(files: Sequence[str]) -> dict[str, object]:
    """The separate nodes' sections of ``files`` as this node's prefixed parameters.

    Raises:
        ConfigError: A misspelt section or a parameter no stage declares (closest name given).

    """
    each = [stage_parameters([file], known=stage_names(), require_entry=False)
            for file in files]
    out: dict[str, object] = {}
    for staged in each:
        out.update(staged[''])
    for stage, values in merge(each).items():  # a file's facts reach every stage (spread)
        out.update({f'{stage}.{name}': value for name, value in values.items()})
    return out

def with_shared_facts(params: list[Parameter]) -> list[Parameter]:
    """A parameter set with each shared fact set in every stage that reads it.

    ``friction.entry_position`` set at run time (``ros2 param set``) sets
    ``cutting.entry_position`` too, unless the same set gives it (then both must agree: the
    stages' validation refuses nothing else, :func:`.pipeline.share` at start).
    """
    names = {param.name for param in params}
    extra: list[Parameter] = []
    for fact, stages in shared_names().items():
        for param in params:
            stage, _, key = param.name.partition('.')
            if key != fact or stage not in stages:
                continue
            for other in stages:
                twin = f'{other}.{fact}'
                if twin not in names:
                    names.add(twin)
                    extra.append(Parameter(twin, value=param.value))
    return [*params, *extra]


class NeedlePipelineNode(EstimatorNode):
    """The three estimators on one executor, stages called in-process."""

    def __init__(self, node_params_files: Sequence[str] = (), **kwargs: Any) -> None:
        """Declare the three stages' parameters, create the pipeline and the endpoints.

        Args:
            node_params_files: Parameter files whose separate-node sections give the stages'
                start values (``main`` passes the ``--params-file`` paths of the command line).
            **kwargs: Passed to ``rclpy.node.Node``.

        """
        super().__init__('needle_pipeline', ['joint_states', 'wrench'], **kwargs)
        try:
            add_parameter_defaults(self, node_file_defaults(node_params_files))
        except ConfigError as exc:
            raise SystemExit(f'needle_pipeline: {exc}') from None
        facts = share_facts(self, node_params_files)
        self.observer_params = ConfigParameters(self, ObserverConfig, prefix='observer',
                                                on_change=self._reconfigure)
        self.friction_params = ConfigParameters(self, FrictionConfig, prefix='friction',
                                                on_change=self._reconfigure)
        self.cutting_params = ConfigParameters(self, CuttingConfig, prefix='cutting',
                                               on_change=self._reconfigure,
                                               read_only=cutting_node.READ_ONLY)
        # a fact of the set-up set at run time in one stage is set in every stage reading it
        self.add_pre_set_parameters_callback(with_shared_facts)
        self.pipeline = EstimatorPipeline(self.observer_params.config,
                                          self.friction_params.config,
                                          self.cutting_params.config)
        self.reader = JointStateReader(self.observer_params.config.joint)
        #: the rotation joint (a spinning needle's friction, when needle_radius > 0)
        self.rotation_reader = JointStateReader(ROTATION_JOINT)
        self.resets = 0
        self._leading = ''  # the tissue estimate's leading hypothesis last logged
        self.start_diagnostics(self._status_values)
        self.velocity_pub = self.output(VelocityEstimate, 'velocity')
        self.friction_pub = self.output(FrictionEstimate, 'friction')
        self.tissue_pub = self.output(TissueEstimate, 'tissue_estimate')
        self.cutting = cutting_node.CuttingOutputs(self, self.pipeline.cutting,
                                                   process=self._process)
        joint_sub = self.subscribe(JointState, 'joint_states', self._on_joint_state,
                                   sensor=True)
        wrench_sub = self.subscribe(WrenchStamped, 'wrench', self._on_wrench, sensor=True)
        files = f' from {", ".join(node_params_files)}' if node_params_files else ''
        log_start(self, 'needle_pipeline: '
                  + describe_values(self.friction_params, KEY_PARAMETERS['friction'],
                                    legend=False) + ', '
                  + describe_values(self.cutting_params, KEY_PARAMETERS['cutting'])
                  .removesuffix(')') + f'{files}); in '
                  f'{joint_sub.topic_name} (depth {joint_sub.qos_profile.depth}), '
                  f'{wrench_sub.topic_name} (depth {wrench_sub.qos_profile.depth}); out '
                  f'{self.velocity_pub.topic_name}, {self.friction_pub.topic_name}, '
                  f'{self.cutting.publisher.topic_name}, {self.tissue_pub.topic_name} '
                  f'(depth {self.velocity_pub.qos_profile.depth})')
        log_facts(self, facts)
        if self.friction_params.config.live_ignores:
            self.get_logger().warning(self.friction_params.config.live_ignores)
        if self.friction_params.config.notice:
            self.get_logger().warning(self.friction_params.config.notice)
        warn_unconnected_inputs(self, ['joint_states', 'wrench'])

    def _reconfigure(self, _config: object) -> None:
        pipeline = self.pipeline
        observer, friction, cutting = (self.observer_params.config, self.friction_params.config,
                                       self.cutting_params.config)
        if observer is not pipeline.observer.config:
            pipeline.observer = type(pipeline.observer)(observer)
            self.reader = JointStateReader(observer.joint)
        if friction is not pipeline.friction.config:
            pipeline.reconfigure_friction(friction)
        if cutting is not pipeline.cutting.config:
            pipeline.reconfigure_cutting(cutting)

    def close(self) -> None:
        """Count the held wrench samples, then log the summary."""
        self.cutting.close()
        super().close()

    def _status_values(self) -> dict[str, object]:
        values: dict[str, object] = {'observer resets': self.resets}
        values.update(self.cutting.status())
        bank = self.pipeline.bank
        if bank.candidates:
            estimate = bank.estimate()
            values['tissue estimate'] = (f'{estimate.hypothesis} (weight {estimate.weight:.2f}, '
                                         f'{estimate.effective_samples:.0f} effective samples)')
            values['tissue bank'] = bank.summary()
        return values

    def _on_joint_state(self, data: bytes) -> None:
        sample = self.joint_sample(self.reader, data)
        if sample is None:
            return
        token, stamp, position = sample
        rotation = (joint_position_or_nan(self.rotation_reader, data)
                    if self.pipeline.friction.config.needle_radius > 0.0 else math.nan)
        velocity, friction = self.pipeline.on_joint(stamp, position, rotation)
        if velocity is None:
            self.drops.drop('non-finite or repeated joint sample')
            return
        self.resets += velocity.reset
        self.send(self.velocity_pub, 'velocity', velocity_cdr(token, self.reader.joint, velocity))
        if friction is None:
            self.drops.drop('friction model refused the velocity sample')
            return
        self.send(self.friction_pub, 'friction',
                  friction_cdr(token, self.pipeline.friction.config.model, friction))
        if self.pipeline.cutting.pending:
            self.cutting.flush()

    def _on_wrench(self, data: bytes) -> None:
        sample = self.wrench_input(data, self.pipeline.cutting.config.force_range)
        if sample is not None:
            token, stamp, force_z = sample
            self.cutting.publish(self._saying_the_tissue(
                self.pipeline.on_wrench(stamp, force_z, token, self.now())))

    def _process(self, now: float | None) -> list[CuttingResult]:
        """The held wrench samples now ready (the cutting outputs' timer)."""
        return self._saying_the_tissue(self.pipeline.process(now))

    def _saying_the_tissue(self, results: list[CuttingResult]) -> list[CuttingResult]:
        """Publish the live tissue estimate when one is due; log when its leader changes."""
        last = next((r for r in reversed(results) if r.output is not None), None)
        if last is None:
            return results
        estimate = self.pipeline.tissue_estimate(last.stamp)
        if estimate is not None:
            self.tissue_pub.publish(tissue_msg(last.token, estimate))
            self.published['tissue_estimate'] += 1
            if estimate.hypothesis != self._leading:
                self._leading = estimate.hypothesis
                self.get_logger().info(f'tissue estimate at {last.stamp:.3f} s: '
                                       f'{self.pipeline.bank.summary()}')
        return results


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
