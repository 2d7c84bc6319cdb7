"""``robot_sim``: the simulated robot and tissue on ROS 2.

Publishes (relative names; default namespace ``/needle``):

- ``joint_states`` (sensor_msgs/JointState) at 1 kHz: encoder positions only, joint order of
  :data:`JOINT_NAMES`;
- ``wrench`` (geometry_msgs/WrenchStamped, frame ``ft_sensor``) at 200 Hz;
- ``sim/truth`` (needle_msgs/InsertionTruth) with every wrench sample;
- ``tip_pose`` (geometry_msgs/PoseStamped, frame ``rcm``) with every wrench sample;
- ``/clock`` (rosgraph_msgs/Clock) with every wrench sample when ``use_sim_time`` is true.

With ``profile:=commanded`` the robot holds its start pose and follows commands (see
needle_robot_sim.commands for the semantics):

- ``joint_trajectory`` (trajectory_msgs/JointTrajectory): knots for all five joints or a subset
  by name, interpolated; a new trajectory replaces the running one at its start time;
- ``insertion_velocity`` (geometry_msgs/TwistStamped): ``twist.linear.z`` = insertion velocity
  along the needle axis [m/s, + into tissue], ``twist.angular.z`` = needle rotation rate
  [rad/s], the other components zero; held for ``command.timeout``, then the robot stops;
- it publishes ``joint_commands`` (sensor_msgs/JointState, positions and velocities of the
  servos' reference) with every wrench sample. Refused and clipped commands are logged and
  counted on /diagnostics.

Stamps: with ``use_sim_time`` the simulated time (starting at 0); otherwise the ROS time at start
plus the simulated time. ``real_time_factor`` paces the run (1 = real time, 0 = as fast as
possible). ``preset`` picks a parameter file of ``share/needle_robot_sim/config`` whose values
are the defaults of every other parameter; parameters given on the command line override them.
"""

from __future__ import annotations

import inspect
import math
import re
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from needle_common.params import ParameterConfig, ParamSpec, param
from needle_common.ros_support import (
    ConfigParameters,
    config_parameters,
    format_help,
    guard_parameter_names,
    spin,
)
from needle_msgs.msg import InsertionTruth

from .commands import CommandConfig, Outcome, TrajectoryPoint
from .kinematics import JOINT_NAMES
from .profiles import ProfileConfig
from .robot import EncoderConfig, ForceSensorConfig, NeedleConfig, ServoConfig
from .sim_config import PRESET_NAMES, SPECS
from .simulator import SimConfig, SimConfigError, Simulator, load_preset
from .tissue import TissueConfig

TRUTH_MESSAGE_FIELDS = ('tip_depth', 'needle_velocity', 'needle_acceleration', 'tissue_velocity',
                        'relative_velocity', 'contact_length', 'friction_force', 'cutting_force',
                        'puncture_force', 'interaction_force', 'inertial_force', 'max_depth',
                        'tangential_friction_force', 'friction_torque', 'needle_spin_rate')


TOPICS = (('out', 'joint_states', 'sensor_msgs/msg/JointState, 1 kHz, encoder positions'),
          ('out', 'wrench', 'geometry_msgs/msg/WrenchStamped, 200 Hz, frame ft_sensor'),
          ('out', 'sim/truth', 'needle_msgs/msg/InsertionTruth, with every wrench sample'),
          ('out', 'tip_pose', 'geometry_msgs/msg/PoseStamped, frame rcm'),
          ('out', '/clock', 'rosgraph_msgs/msg/Clock, when use_sim_time is true'))
#: With profile commanded only: the commands in, the servos' reference out.
TOPICS += tuple(('cmd' if name != 'joint_commands' else 'out', name, f'{kind}, profile commanded'
                 + detail) for name, kind, detail in (
    ('joint_trajectory', 'trajectory_msgs/msg/JointTrajectory', ''),
    ('insertion_velocity', 'geometry_msgs/msg/TwistStamped', ': linear.z [m/s], angular.z '
     '[rad/s]'),
    ('joint_commands', 'sensor_msgs/msg/JointState', ': the reference')))


def docstring_attributes(cls: type) -> dict[str, str]:
    """Return ``{name: description}`` from a Google-style ``Attributes:`` docstring section.

    The simulator's physics parameters keep their descriptions in their config classes'
    docstrings (``sim_config.SPECS`` holds their ranges); the estimators' schema is field
    metadata (``needle_common.params.param``).
    """
    doc = inspect.getdoc(cls) or ''
    match = re.search(r'^Attributes:\s*\n(.*?)(?:\n\S|\Z)', doc, re.S | re.M)
    if not match:
        return {}
    out: dict[str, str] = {}
    current: list[str] = []
    for line in match.group(1).splitlines():
        # one name, or several sharing the text ("kp, ki, kd: PID gains")
        item = re.match(r'^\s{2,4}([A-Za-z_][\w.]*(?:,\s*[A-Za-z_][\w.]*)*)(?:\s*\(.*?\))?:'
                        r'\s*(.*)$', line)
        if item:
            current = [n.strip() for n in item.group(1).split(',')]
            for name in current:
                out[name] = item.group(2).strip()
        elif current and line.strip():
            for name in current:
                out[name] += ' ' + line.strip()
    shared = dict(out)
    for name, text in shared.items():  # "mu1, mu2, eta: ... [N/m, N/m, N s/m]": each its unit
        group = [n for n, t in shared.items() if t == text]
        units = re.search(r'\[([^\[\]]+)\]', text)
        if units and len(group) > 1 and len(parts := units.group(1).split(', ')) == len(group):
            out[name] = text.replace(units.group(0), f'[{parts[group.index(name)]}]')
    return {name: _plain(text) for name, text in out.items()}


def _plain(text: str) -> str:
    """Docstring markup as plain text: ``:data:`X``` -> X, double backquotes -> quotes."""
    text = re.sub(r':\w+:`~?\.?([^`]+)`', r'\1', text)
    return re.sub(r'``([^`]*)``', r"'\1'", text)


def _unit(text: str) -> str:
    """The unit a description gives in brackets (``[m or rad]``), '' for none."""
    found = re.search(r'\[([^\[\]]*[A-Za-z/][^\[\]]*)\]', text)
    return found.group(1) if found and len(found.group(1)) <= 24 else ''


@dataclass(frozen=True)
class RunOptions(ParameterConfig):
    """How the node runs the simulation (parameters of ``robot_sim`` beyond the physics).

    Each field's unit, range and description are its schema entry (``RunOptions.schema()``).
    """

    real_time_factor: float = param(1.0, '-', 'Simulated seconds per wall-clock second; '
                                    '0 = as fast as possible.', low=0.0)
    start_delay: float = param(1.0, 's', 'Wall-clock wait before the first step (lets '
                               'subscribers connect), after the wait for subscribers.',
                               low=0.0, high=60.0)
    wait_for_subscribers: int = param(0, 'subscriptions', 'Before the first step, wait (up to '
                                      'start_timeout) until this many subscriptions match '
                                      'joint_states and wrench each; 0 = do not wait.', low=0)
    start_timeout: float = param(30.0, 's', 'Longest wait for the subscribers; the run then '
                                 'starts anyway, with a warning.', low=0.0, low_open=True)
    ft_frame: str = param('ft_sensor', '', 'Frame id of the wrench.')
    base_frame: str = param('rcm', '', 'Frame id of the tip pose (the RCM frame).')

    def __post_init__(self) -> None:
        """Validate (raises ConfigError, a ValueError naming parameter, value and range)."""
        self.validate_schema()


class _SimParameters:
    """SimConfig's parameter set, with the preset's values as defaults."""

    preset: dict[str, Any] = {}

    @classmethod
    def from_parameters(cls, mapping: dict[str, object]) -> SimConfig:
        try:
            return SimConfig.from_parameters({**cls.preset, **mapping}, strict=False)
        except SimConfigError as exc:
            raise ValueError(str(exc)) from None


def _describe_parameters() -> tuple[dict[str, str], dict[str, tuple[float, float]]]:
    """Descriptions (from the config classes' docstrings) and ranges of the physics parameters."""
    sections = {'': SimConfig, 'needle': NeedleConfig, 'servo': ServoConfig,
                'encoder': EncoderConfig, 'sensor': ForceSensorConfig, 'tissue': TissueConfig,
                'profile': ProfileConfig, 'command': CommandConfig}
    docs = {section: docstring_attributes(cls) for section, cls in sections.items()}
    descriptions: dict[str, str] = {}
    ranges: dict[str, tuple[float, float]] = {}
    for name, spec in SPECS.items():
        text = docs[spec.section].get(spec.attr, name)
        PARAMETER_TEXT[name] = text
        if spec.choices:
            text += f' (one of {", ".join(spec.choices)})'
        elif spec.kind in ('float', 'int'):
            ranges[name] = (spec.lo, spec.hi)
        elif spec.kind in ('vec5', 'vec3', 'layer'):
            text += f' (each in [{spec.lo:g}, {spec.hi:g}])'
        descriptions[name] = text
    return descriptions, ranges


PARAMETER_TEXT: dict[str, str] = {}  # the docstring text alone (help, docs)
PARAMETER_DESCRIPTIONS, PARAMETER_RANGES = _describe_parameters()


def _preset_path(preset: str) -> str:
    """A preset name -> its installed file (share/needle_robot_sim/config); paths unchanged."""
    if Path(preset).suffix:
        return preset
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory('needle_robot_sim'), 'config', f'{preset}.yaml')
    except (ImportError, LookupError, ValueError, OSError):
        return preset
    return str(path) if path.is_file() else preset


#: Largest lag [s] behind the real-time schedule that is caught up by publishing faster.
MAX_LAG = 0.05
#: Shortest wall-clock interval [s] between two 'behind the real-time schedule' warnings.
WARN_INTERVAL = 1.0


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class RobotSimNode(Node):
    """Thin wrapper: parameters -> :class:`Simulator`; a thread steps it and publishes."""

    def __init__(self, **kwargs: Any) -> None:
        """Load the preset, declare parameters, create publishers and start the run thread."""
        kwargs.setdefault('namespace', 'needle')
        super().__init__('robot_sim', **kwargs)
        preset = self.declare_parameter(
            'preset', 'porcine_tissue', ParameterDescriptor(
                description='Preset parameter file (name in share/needle_robot_sim/config or '
                'a YAML path) giving the defaults of the physics parameters', read_only=True)
        ).value
        try:
            _SimParameters.preset = load_preset(_preset_path(preset))
        except SimConfigError as exc:
            raise SystemExit(f'robot_sim: {exc}') from None
        self.sim_params = ConfigParameters(self, _SimParameters,  # type: ignore[arg-type]
                                           defaults=_SimParameters.preset, read_only=True,
                                           descriptions=PARAMETER_DESCRIPTIONS,
                                           ranges=PARAMETER_RANGES)
        self.run_params = ConfigParameters(self, RunOptions, on_change=self._on_run_options)
        self.options: RunOptions = self.run_params.config
        self.sim = Simulator(self.sim_params.config)
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        # reliable (recorders and tests keep every sample) and 1 s deep at 1 kHz: a reliable
        # reader that falls behind on a busy core catches up before the history is overwritten
        sensor_qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.joint_pub = self.create_publisher(JointState, 'joint_states', sensor_qos)
        self.wrench_pub = self.create_publisher(WrenchStamped, 'wrench', sensor_qos)
        self.truth_pub = self.create_publisher(InsertionTruth, 'sim/truth', sensor_qos)
        self.pose_pub = self.create_publisher(PoseStamped, 'tip_pose', 10)
        self.clock_pub = self.create_publisher(Clock, '/clock', 10) if self.sim_time else None
        self.base_ns = 0 if self.sim_time else self.get_clock().now().nanoseconds
        self.published = 0
        self.late = 0
        self.finished = False
        from needle_common.diagnostics import NodeDiagnostics
        from needle_common.ros_support import DropCounter
        # /diagnostics: no inputs; what it published, its schedule, the simulated time
        self.diagnostics = NodeDiagnostics(self, {}, DropCounter(self), values=lambda: {
            'joint samples published': self.published,
            'late restarts of the real-time schedule': self.late,
            'simulated time [s]': self.sim.time, **self._command_counts()})
        self.command_pub = None
        self._clip_warned = -math.inf
        if self.sim.commander is not None:  # profile commanded: the command interfaces
            command_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
            self.create_subscription(JointTrajectory, 'joint_trajectory', self._on_trajectory,
                                     command_qos)
            self.create_subscription(TwistStamped, 'insertion_velocity', self._on_velocity,
                                     command_qos)
            self.command_pub = self.create_publisher(JointState, 'joint_commands', sensor_qos)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='robot_sim', daemon=True)
        guard_parameter_names(self)  # before the run starts: a misspelt name stops here
        length = ('until stopped, following commands on joint_trajectory and '
                  'insertion_velocity' if self.sim.commander is not None
                  else f'{self.sim.duration:.1f} s')
        self.get_logger().info(
            f'preset {preset}: profile {self.sim.config.profile.name}, '
            f'{length}, {self.sim.config.elements} elements, seed '
            f'{self.sim.config.seed}, real_time_factor {self.options.real_time_factor:g}; '
            f'publishing {self.joint_pub.topic_name}, {self.wrench_pub.topic_name}, '
            f'{self.truth_pub.topic_name}, {self.pose_pub.topic_name}'
            + (', /clock (sim time)' if self.sim_time else ' (ROS time stamps)'))
        self._thread.start()

    def _on_run_options(self, options: RunOptions) -> None:
        self.options = options

    # -- commands (profile commanded)
    def _command_counts(self) -> dict[str, int]:
        commander = self.sim.commander
        if commander is None:
            return {}
        return {f'commands: {name}': count for name, count in commander.counts.items()}

    def _command_time(self, stamp: Time) -> float:
        """A command's stamp as simulated time [s]; a zero stamp means now."""
        ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        return self.sim.time if ns == 0 else (ns - self.base_ns) * 1e-9

    def _report(self, what: str, outcome: Outcome) -> None:
        if not outcome.accepted:
            self.get_logger().warning(f'{what} {outcome.message}')
        elif outcome.message:
            self._warn_clip(f'{what} {outcome.message}')

    def _warn_clip(self, text: str) -> None:
        if time.monotonic() - self._clip_warned >= WARN_INTERVAL:  # said, not flooded
            self._clip_warned = time.monotonic()
            self.get_logger().warning(text + ' (clips are counted on /diagnostics)')

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        assert self.sim.commander is not None
        points = [TrajectoryPoint(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9,
                                  list(p.positions), list(p.velocities), list(p.accelerations))
                  for p in msg.points]
        now = self.sim.time
        outcome = self.sim.commander.trajectory(list(msg.joint_names), points,
                                                self._command_time(msg.header.stamp), now)
        self._report(f'joint_trajectory of {len(points)} points:', outcome)

    def _on_velocity(self, msg: TwistStamped) -> None:
        assert self.sim.commander is not None
        t = msg.twist
        others = (t.linear.x, t.linear.y, t.angular.x, t.angular.y)
        if any(v != 0.0 for v in others):
            self.sim.commander.counts['refused'] += 1
            self.get_logger().warning(
                'insertion_velocity refused: only twist.linear.z (insertion) and '
                f'twist.angular.z (needle rotation) may be set; got linear '
                f'({t.linear.x:g}, {t.linear.y:g}, {t.linear.z:g}), angular '
                f'({t.angular.x:g}, {t.angular.y:g}, {t.angular.z:g})')
            return
        outcome = self.sim.commander.velocity(t.linear.z, t.angular.z, self.sim.time)
        self._report('insertion_velocity', outcome)

    def _run(self) -> None:
        started = time.monotonic()
        try:
            self._loop()
        except Exception as exc:  # noqa: BLE001 - reported, then the node stops
            if rclpy.ok(context=self.context) and not self._stop.is_set():
                self.get_logger().fatal(f'simulation failed: {exc!r}')
                self.finished = True
            return
        if self.sim.done:
            elapsed = time.monotonic() - started - self.options.start_delay
            self.get_logger().info(
                f'end of profile after {self.sim.time:.3f} s simulated in {elapsed:.2f} s, '
                f'{self.published} joint samples published')
            if self.sim.config.exit_at_end:
                self.finished = True

    def _loop(self) -> None:
        sim = self.sim
        # JIT-compile (or load) the physics kernel on a scratch copy before anything is timed:
        # a cold numba cache costs seconds that a real-time schedule must not inherit
        self.get_logger().info('preparing the physics kernel (numba: compiles for ~20 s on a '
                               'fresh clone, then loads from its cache in about a second)')
        compile_started = time.monotonic()
        Simulator(sim.config).run(1)
        self.get_logger().info(f'physics kernel ready in {time.monotonic() - compile_started:.1f}'
                               ' s')
        wanted = self.options.wait_for_subscribers
        deadline = time.monotonic() + self.options.start_timeout
        while min(self.joint_pub.get_subscription_count(),
                  self.wrench_pub.get_subscription_count()) < wanted:
            if time.monotonic() > deadline:
                self.get_logger().warning(
                    f'starting with {self.joint_pub.get_subscription_count()} joint_states and '
                    f'{self.wrench_pub.get_subscription_count()} wrench subscribers of {wanted} '
                    f'each after {self.options.start_timeout:g} s')
                break
            if self._stop.wait(0.05):
                return
        if self._stop.wait(self.options.start_delay):  # the subscribers' side matches too
            return
        decimation = sim.config.wrench_decimation
        joint = JointState(name=list(JOINT_NAMES))
        wrench = WrenchStamped()
        wrench.header.frame_id = self.options.ft_frame
        truth = InsertionTruth()
        truth.header.frame_id = self.options.ft_frame
        pose = PoseStamped()
        pose.header.frame_id = self.options.base_frame
        clock = Clock()
        commanded = JointState(name=list(JOINT_NAMES))
        # the schedule and the stamps start at the same instant (a stamp is the time its sample
        # is due: building the messages above took ~0.5 ms, which every stamp carried before)
        wall0 = time.monotonic()
        if not self.sim_time:  # ROS-time stamps start now, not at construction
            self.base_ns = self.get_clock().now().nanoseconds - int(round(sim.time * 1e9))
        sim_t0 = sim.time
        publish_seconds = 0.0  # the previous sample's publishing (none before the first)
        warned = -math.inf  # when the last 'behind the schedule' warning was logged
        while not sim.done and not self._stop.is_set() and rclpy.ok(context=self.context):
            first_step = sim.step_count
            step_started = time.monotonic()
            rec = sim.run(min(decimation, sim.n_steps - first_step), record=True)
            assert rec is not None
            step_seconds = time.monotonic() - step_started
            for i in range(rec.time.shape[0]):
                rtf = self.options.real_time_factor
                if rtf > 0.0:
                    ahead = wall0 + (rec.time[i] - sim_t0) / rtf - time.monotonic()
                    if ahead > 0.0:  # never before the sample's stamp
                        time.sleep(ahead)
                    elif ahead < -MAX_LAG:
                        # fell behind (a pause, an overloaded machine): go on from now rather
                        # than publishing a burst to catch up, which subscribers would drop
                        self.late += 1
                        if time.monotonic() - warned >= WARN_INTERVAL:  # said, not flooded
                            warned = time.monotonic()
                            # what took the time: this node's own work, or neither (the
                            # process did not run: the machine, the interpreter)
                            self.get_logger().warning(
                                f'{-ahead * 1e3:.0f} ms behind the real-time schedule at '
                                f'{rec.time[i]:.3f} s; continuing from now ({self.late} times; '
                                f'the last {rec.time.shape[0]} physics steps took '
                                f'{step_seconds * 1e3:.1f} ms, publishing the previous sample '
                                f'{publish_seconds * 1e3:.1f} ms)')
                        wall0 -= ahead
                publish_started = time.monotonic()
                stamp = _stamp(self.base_ns + int(round(rec.time[i] * 1e9)))
                tick = (first_step + i + 1) % decimation == 0  # a wrench sample too
                if tick:
                    if self.clock_pub is not None:  # /clock at the wrench rate (200 Hz)
                        clock.clock = stamp
                        self.clock_pub.publish(clock)
                    # the wrench first: its estimate waits for this joint sample's anyway, so
                    # the tip force goes out as soon as that is done
                    values = rec.wrench[i].tolist()
                    force, torque = wrench.wrench.force, wrench.wrench.torque
                    wrench.header.stamp = stamp
                    force.x, force.y, force.z, torque.x, torque.y, torque.z = values
                    self.wrench_pub.publish(wrench)
                joint.header.stamp = stamp
                joint.position = rec.joint_positions[i].tolist()
                self.joint_pub.publish(joint)
                self.published += 1
                publish_seconds = time.monotonic() - publish_started
                if not tick:
                    continue
                truth.header.stamp = stamp
                for name in TRUTH_MESSAGE_FIELDS:
                    setattr(truth, name, float(rec.truth[name][i]))
                truth.phase = int(rec.truth['phase'][i])
                truth.layer = int(rec.truth['layer'][i])
                truth.saturated = bool(rec.truth['saturated'][i])
                self.truth_pub.publish(truth)
                pose.header.stamp = stamp
                p, q = rec.tip_position[i], rec.tip_quaternion[i]
                pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = p.tolist()
                (pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z,
                 pose.pose.orientation.w) = q.tolist()
                self.pose_pub.publish(pose)
                if self.command_pub is not None:
                    commanded.header.stamp = stamp
                    ref = rec.commands[i]
                    commanded.position = ref[0:5].tolist()
                    commanded.velocity = ref[5:10].tolist()
                    self.command_pub.publish(commanded)
                publish_seconds = time.monotonic() - publish_started
            if sim.commander is not None:
                for text in sim.commander.take_messages():
                    self._warn_clip(text)

    def close(self) -> None:
        """Stop the run thread; say how far the run got when it was stopped early."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        if self.sim.commander is not None:
            counts = ', '.join(f'{n} {name}' for name, n in self.sim.commander.counts.items())
            self.get_logger().info(
                f'stopped at {self.sim.time:.3f} s simulated; {self.published} joint samples '
                f'published, {self.late} late restarts of the real-time schedule; commands: '
                f'{counts}')
        elif not self.sim.done:
            self.get_logger().info(
                f'stopped early at {self.sim.time:.3f} s of {self.sim.duration:.1f} s simulated; '
                f'{self.published} joint samples published, {self.late} late restarts of the '
                'real-time schedule')

    def abort(self) -> None:
        """Stop the run thread without a summary (the start-up was refused)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)


def physics_parameters(preset: str = 'porcine_tissue') -> list[tuple[str, ParamSpec]]:
    """``(name, spec)`` of the physics parameters, defaults from ``preset``."""
    try:
        values = SimConfig.from_parameters(load_preset(_preset_path(preset)),
                                           strict=False).to_parameters()
    except (SimConfigError, OSError):
        values = {}
    out = []
    for name, spec in SPECS.items():
        kind = {'float': 'float', 'int': 'int', 'bool': 'bool', 'vec5': 'list', 'vec3': 'list',
                'layer': 'list'}.get(spec.kind, 'str')
        text = PARAMETER_TEXT.get(name, name)
        text = text.replace(" ('' = none)", '')
        if spec.kind == 'nanfloat':
            text += f' (nan = the profile\'s own; else in [{spec.lo:g}, {spec.hi:g}])'
        entry = ParamSpec(values.get(name, ''), _unit(text), text, choices=spec.choices,
                          kind=kind if spec.kind != 'nanfloat' else 'float')
        if kind in ('int', 'list') or spec.kind == 'float':
            entry = replace(entry, low=spec.lo, high=spec.hi)
        out.append((name, entry))
    return out


def help_text() -> str:
    """``robot_sim --help``."""
    summary = _plain(__doc__ or '') + (
        '\nPresets (-p preset:=NAME): ' + ', '.join(PRESET_NAMES)
        + '. Physics defaults below are those of porcine_tissue.')
    preset = ParamSpec('porcine_tissue', '', 'Preset parameter file (name in '
                       'share/needle_robot_sim/config or a YAML path); read-only.',
                       choices=())
    return format_help('robot_sim', summary, TOPICS,
                       [('preset', preset), *physics_parameters(),
                        *config_parameters('', RunOptions)],
                       extra='example: robot_sim --ros-args -p preset:=porcine_liver '
                       '-p profile.speed:=0.0127 -p use_sim_time:=true')


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run needle_robot_sim robot_sim``."""
    return spin(RobotSimNode, args, help_text=help_text)


if __name__ == '__main__':
    raise SystemExit(main())
