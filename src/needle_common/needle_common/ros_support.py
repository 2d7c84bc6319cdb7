"""The suite's rclpy-side helpers: config <-> parameters, drop counting, the node main loop.

Every node of the suite has a pure config class with ``from_parameters(mapping)`` that validates
the whole set and ``to_parameters()`` giving the defaults. :class:`ConfigParameters` declares one
ROS parameter per entry, with unit, range and description from the config's schema
(:func:`needle_common.params.param` field metadata: one source of truth), validates the
set at start-up and on every change (a refused change names parameter, value and allowed range;
the node keeps its previous values), and hands each accepted config to the node.

The command-line side lives in separate functions: :func:`spin` (``--help``, one-line errors
with exit 2, clean Ctrl-C), :func:`guard_parameter_names` (misspelt names refused with the
closest valid one), :func:`log_start` and :func:`warn_unconnected_inputs` (what a node says when
it starts).
"""

from __future__ import annotations

import functools
import importlib
import os
import signal
import sys
import threading
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Generic, Protocol, TypeVar

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from .command_line import (  # noqa: F401 (the nodes' command line, re-exported here)
    config_parameters,
    describe_spec,
    format_help,
    params_files,
    ros_arguments,
    wants_help,
)
from .param_files import read_parameter_document, wildcard_parameters, wildcard_targets
from .params import ConfigError, ParamSpec, is_generic_ros_parameter, unknown_message


class _Config(Protocol):
    @classmethod
    def from_parameters(cls, mapping: Mapping[str, object]) -> Any: ...

    def to_parameters(self) -> dict[str, object]: ...


ConfigT = TypeVar('ConfigT')
Range = tuple[float, float]


def _descriptor(name: str, value: object, description: str,
                value_range: Range | None) -> ParameterDescriptor:
    desc = ParameterDescriptor(name=name, description=description)
    if value_range is not None and isinstance(value, bool) is False:
        low, high = value_range
        if isinstance(value, int):
            desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
        elif isinstance(value, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                            to_value=float(high), step=0.0)]
    if isinstance(value, float) or (isinstance(value, (list, tuple)) and not value):
        desc.dynamic_typing = True  # `-p x:=1` (an integer) is fine for a float parameter
    return desc


def _ros_value(value: object) -> object:
    if isinstance(value, tuple):
        return list(value)
    return value


class ConfigParameters(Generic[ConfigT]):
    """Declares, validates and live-updates the parameters of one config class.

    Args:
        node: The node that owns the parameters.
        config_cls: A config class with ``from_parameters`` / ``to_parameters``.
        on_change: Called with each accepted config after start-up (run-time changes).
        ranges: Allowed ``(low, high)`` per numeric parameter, shown in the descriptors.
        read_only: Names that cannot change at run time (e.g. topic layout); True: all.
        defaults: Defaults overriding the config class's own (e.g. from a preset file).
        descriptions: Descriptions overriding those of the class docstring.
        prefix: Declare the parameters as ``prefix.name`` (several configs in one node).

    Raises:
        SystemExit: With the validation message, when the start-up set is invalid.

    """

    def __init__(self, node: Node, config_cls: type[ConfigT], *,
                 on_change: Callable[[ConfigT], None] | None = None,
                 ranges: Mapping[str, Range] | None = None,
                 read_only: tuple[str, ...] | bool = (),
                 defaults: Mapping[str, object] | None = None,
                 descriptions: Mapping[str, str] | None = None,
                 prefix: str = '') -> None:
        self._node = node
        self._prefix = f'{prefix}.' if prefix else ''
        self._cls = config_cls
        self._on_change = on_change
        cls: Any = config_cls
        schema: dict[str, ParamSpec] = cls.schema() if hasattr(cls, 'schema') else {}
        try:
            base: dict[str, object] = cls.from_parameters(defaults or {}).to_parameters()
            # the values given on the command line / in parameter files, validated by the core
            # first: its message names parameter, value and range (a descriptor range only
            # says "out of range"); the given set alone, so a rule on what a file gives (an
            # old form of a parameter) sees it without the defaults
            given = parameter_overrides(node)
            cls.from_parameters({**(defaults or {}), **{
                name: given[self._prefix + name] for name in base
                if self._prefix + name in given}})
        except ValueError as exc:
            raise SystemExit(f'{node.get_name()}: invalid parameter '
                             f'{self._prefix}{exc}') from None
        self.names = tuple(base)
        self.ros_names = tuple(self._prefix + name for name in base)
        self.defaults = dict(base)
        descriptions = {**{name: describe_spec(spec) for name, spec in schema.items()},
                        **(descriptions or {})}
        ranges = {**{name: r for name, spec in schema.items()
                     if (r := spec.ros_range()) is not None}, **(ranges or {})}
        for name, value in base.items():
            ros_name = self._prefix + name
            descriptor = _descriptor(ros_name, value, descriptions.get(name, name),
                                     ranges.get(name))
            descriptor.read_only = read_only is True or (
                not isinstance(read_only, bool) and name in read_only)
            node.declare_parameter(ros_name, _ros_value(value), descriptor)
        current = self.values()
        try:
            self.config: ConfigT = cls.from_parameters(current)
        except ValueError as exc:
            raise SystemExit(f'{node.get_name()}: invalid parameter '
                             f'{self._prefix}{exc}') from None
        node.add_on_set_parameters_callback(self._validate)

    def sources(self) -> dict[str, str]:
        """Parameter name -> where its start value came from: ``'given'`` or ``'default'``."""
        given = parameter_overrides(self._node)
        return {name: 'given' if ros_name in given else 'default'
                for name, ros_name in zip(self.names, self.ros_names, strict=True)}

    def values(self) -> dict[str, object]:
        """The current parameter values."""
        return {name: self._node.get_parameter(ros_name).value
                for name, ros_name in zip(self.names, self.ros_names, strict=False)}

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        candidate = self.values()
        mine = False
        for param in params:
            name = param.name[len(self._prefix):]
            if param.name.startswith(self._prefix) and name in candidate:
                candidate[name] = param.value
                mine = True
        if not mine:
            return SetParametersResult(successful=True)
        try:
            config = self._cls.from_parameters(candidate)  # type: ignore[attr-defined]
        except ValueError as exc:
            exc_text = f'{self._prefix}{exc}' if self._prefix else str(exc)
            self._node.get_logger().warning(f'parameter change refused: {exc_text}')
            return SetParametersResult(successful=False, reason=exc_text)
        self.config = config
        if self._on_change is not None:
            self._on_change(config)
        return SetParametersResult(successful=True)


#: Depth of the sensor-input subscriptions: 1 s of joint states at 1 kHz. Best effort as the
#: contract says, but deep: a reader that stalls (a busy core) catches up instead of losing
#: samples; ``qos_overrides./needle/<topic>.subscription.depth`` still sets it per topic.
SENSOR_QUEUE_DEPTH = 1000


def sensor_qos(depth: int = SENSOR_QUEUE_DEPTH) -> QoSProfile:
    """QoS of the sensor inputs: the sensor-data profile (best effort), ``depth`` deep."""
    from rclpy.qos import qos_profile_sensor_data
    return QoSProfile(depth=depth, history=qos_profile_sensor_data.history,
                      reliability=qos_profile_sensor_data.reliability,
                      durability=qos_profile_sensor_data.durability)


def estimate_qos(depth: int = 1000) -> QoSProfile:
    """QoS of the estimate topics: reliable, 1 s deep at 1 kHz (no loss through a hiccup)."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


class DropCounter:
    """Counts dropped inputs per reason and logs the 1st, 10th, 100th, ... of each.

    Args:
        node: The node whose logger reports the drops.

    """

    def __init__(self, node: Node) -> None:
        """Start with no drops."""
        self._logger = node.get_logger()
        self.counts: Counter[str] = Counter()

    def drop(self, reason: str) -> None:
        """Count one dropped sample for ``reason`` (e.g. 'non-finite position')."""
        self.counts[reason] += 1
        n = self.counts[reason]
        if n == 1 or n in (10, 100, 1000, 10000, 100000, 1000000):
            self._logger.warning(f'dropped {n} sample(s): {reason}')

    @property
    def total(self) -> int:
        """All drops so far."""
        return sum(self.counts.values())

    def summary(self) -> str:
        """One line: total and per reason."""
        if not self.counts:
            return 'no samples dropped'
        parts = ', '.join(f'{reason}: {n}' for reason, n in sorted(self.counts.items()))
        return f'{self.total} samples dropped ({parts})'


# --------------------------------------------------------------------------- parameter names


def parameter_overrides(node: Node) -> dict[str, object]:
    """The values the command line and parameter files give this node (name -> value).

    rclpy keeps them in ``Node._parameter_overrides`` (no public accessor; stable since Foxy).
    """
    overrides: Mapping[str, Parameter] = getattr(node, '_parameter_overrides', {})
    return {name: param.value for name, param in overrides.items()}


def add_parameter_defaults(node: Node, values: Mapping[str, object]) -> None:
    """Give parameters start values below the command line's (call before declaring them).

    Used by ``needle_pipeline`` for the separate nodes' parameter-file sections: a value the
    command line or a file gives the node itself (``-p friction.model:=II``) still wins.
    """
    overrides: dict[str, Parameter] = getattr(node, '_parameter_overrides', None)  # type: ignore[assignment]
    if overrides is None:
        return
    for name, value in values.items():
        if name == 'use_sim_time':
            if name not in overrides:
                node.set_parameters([Parameter(name, value=value)])
            continue
        overrides.setdefault(name, Parameter(name, value=value))


def _declared(node: Node) -> list[str]:
    return sorted(node._parameters)  # noqa: SLF001 - rclpy has no list of declared names


#: ament resource type naming the suite's stages: a package that runs stages (the estimator)
#: installs one resource holding ``module:function``, a function returning stage -> parameter
#: names, so any node of the suite knows what a ``/**`` section may hold without importing it.
STAGE_RESOURCE = 'needle_parameter_stages'


@functools.cache
def _stage_names() -> dict[str, tuple[str, ...]]:
    try:
        from ament_index_python.resources import get_resource, get_resources
    except ImportError:  # no ament environment: no stages known
        return {}
    names: dict[str, tuple[str, ...]] = {}
    for package in sorted(get_resources(STAGE_RESOURCE)):
        content, _ = get_resource(STAGE_RESOURCE, package)
        module, _, function = content.strip().partition(':')
        names.update(getattr(importlib.import_module(module), function)())
    return names


def _suite_names() -> list[str]:
    return sorted({n for names in _stage_names().values() for n in names})


def _wildcard_names() -> dict[str, list[str] | None]:
    """The ``/**`` names of this process's ``--params-file`` files -> the stages taking them.

    As :func:`~.params.wildcard_targets` (None: a misspelling no node declares).
    """
    known = _stage_names()
    try:
        names = wildcard_parameters(params_files(sys.argv))
    except ConfigError:
        return {}
    return {name: wildcard_targets(name, known) for name in names}


def guard_parameter_names(node: Node) -> None:
    """Refuse parameter names the node does not declare, naming the closest declared one.

    At start (call after every declaration): a name given on the command line or in a
    parameter file that the node does not declare (``-p modle:=II``) raises SystemExit with
    ``"<node>: modle: unknown parameter of friction_estimator; did you mean 'model'?"``. At
    run time a set of an undeclared name is refused with the same text as its reason.
    Generic names (``use_sim_time``, ``qos_overrides.*``) are always accepted. Idempotent.

    Raises:
        SystemExit: A start-up name that nothing declares.

    """
    if getattr(node, '_needle_names_guarded', False):
        return
    node_name = node.get_name()
    shared = _wildcard_names()
    for name in parameter_overrides(node):
        if not node.has_parameter(name) and not is_generic_ros_parameter(name):
            if name in shared and shared[name] is not None:
                continue  # a /** name another node of the suite (or of the system) takes
            if name in shared:  # a /** name no node of the suite declares: a misspelling
                raise SystemExit(f'{node_name}: ' + unknown_message(
                    name, _suite_names(), context='any node of the suite (section /**)'))
            raise SystemExit(f'{node_name}: '
                             + unknown_message(name, _declared(node), context=node_name))
    original = node.set_parameters_atomically

    def set_parameters_atomically(parameter_list: list[Parameter]) -> SetParametersResult:
        for param in parameter_list:
            if not node.has_parameter(param.name):
                reason = unknown_message(param.name, _declared(node), context=node_name)
                node.get_logger().warning(f'parameter change refused: {reason}')
                return SetParametersResult(successful=False, reason=reason)
        return original(parameter_list)

    # the parameter services call node.set_parameters_atomically per request
    node.set_parameters_atomically = set_parameters_atomically  # type: ignore[method-assign]
    node._needle_names_guarded = True  # type: ignore[attr-defined]  # noqa: SLF001


# --------------------------------------------------------------------------- command line


def _check_command_line(args: Sequence[str]) -> None:
    """Fail early, in one line, on what rcl would answer with a traceback.

    Raises:
        ConfigError: A ``--params-file`` that is missing, unreadable, not a map of node
            sections or has a section that misspells a suite node.

    """
    for path in params_files(args):
        read_parameter_document(path)
    ros = ros_arguments(args)
    if ros and ros[-1] in ('--params-file', '-p', '--param', '-r', '--remap'):
        raise ConfigError(f'{ros[-1]} needs a value')


# --------------------------------------------------------------------------- what nodes say


def log_start(node: Node, text: str) -> None:
    """Log the node's one start line (model, key parameters and sources, topics, clock).

    Call it at the end of the node's construction: it first refuses misspelt parameter names
    (:func:`guard_parameter_names`), so a refused start says nothing else.
    """
    guard_parameter_names(node)
    sim = bool(node.get_parameter('use_sim_time').value)
    node.get_logger().info(f'{text}; {"sim time (/clock)" if sim else "ROS time"}')


def describe_values(params: ConfigParameters[Any], names: Sequence[str], *,
                    legend: bool = True) -> str:
    """``'sigma0=10400*, mu_c=0.033'`` for the named parameters (``*``: given, not default)."""
    values, sources = params.values(), params.sources()
    parts = []
    for name in names:
        value = values[name]
        shown = f'{value:g}' if isinstance(value, float) else str(value)
        mark = '*' if sources[name] == 'given' else ''
        parts.append(f'{params._prefix}{name}={shown}{mark}')  # noqa: SLF001
    return ', '.join(parts) + (' (* = from the command line or a parameter file)'
                               if legend else '')



def warn_unconnected_inputs(node: Node, topics: Sequence[str], after: float = 3.0) -> None:
    """Warn once, ``after`` wall-clock seconds, about inputs that have no publisher.

    A wrong remap or namespace would otherwise just wait; the warning names the existing
    topics of the same type. Steady clock: it fires under ``use_sim_time`` before any /clock.
    """
    timer: list[Any] = []

    def check() -> None:
        for timer_handle in timer:
            timer_handle.cancel()
        types = dict(node.get_topic_names_and_types())
        for topic in topics:
            name = node.resolve_topic_name(topic)
            if node.count_publishers(name) > 0:
                continue
            wanted = set(types.get(name, ()))
            same = [t for t, ts in types.items() if t != name and (
                not wanted or wanted & set(ts)) and node.count_publishers(t) > 0]
            from .params import closest_name
            guess = closest_name(name, same) if same else None
            hint = (f'; did you mean {guess}?' if guess else
                    f' (published: {", ".join(sorted(same))})' if same else '')
            node.get_logger().warning(f'no publisher on {name} after {after:g} s{hint}')

    timer.append(node.create_timer(after, check, clock=Clock(clock_type=ClockType.STEADY_TIME)))


# --------------------------------------------------------------------------- main loop


class _SignalWake:
    """Completes ``future`` when a signal arrives: from a thread, never from the signal handler.

    A Python signal handler runs in the main thread between two bytecodes, possibly inside
    ``Future.add_done_callback``/``remove_done_callback`` (which ``spin_until_future_complete``
    calls every slice) while they hold the Future's non-reentrant lock: ``set_result`` there
    waited for that lock for ever (a recorder that ignored Ctrl-C on a busy machine). The C-level
    handler writes the signal number to a wakeup fd; this thread reads it and completes the
    Future, waiting for the lock as any other thread would.
    """

    def __init__(self, future: Future) -> None:
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)  # set_wakeup_fd's requirement
        self._previous = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._wake, args=(future,),
                                        name='signal_wake', daemon=True)
        self._thread.start()

    def _wake(self, future: Future) -> None:
        if os.read(self._read, 1) and not future.done():  # b'': close() closed the pipe
            future.set_result(None)

    def close(self) -> None:
        """Give the wakeup fd back, end the thread, close the pipe."""
        signal.set_wakeup_fd(self._previous)
        os.close(self._write)
        self._thread.join()
        os.close(self._read)


def _rclpy_error_types() -> tuple[type[BaseException], ...]:
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    return (_rclpy.RCLError, ParameterException, NameValidationException)


def spin(node_factory: Callable[[], Node], args: list[str] | None = None, *,
         help_text: Callable[[], str] | None = None) -> int:
    """Run one node (the Jazzy lifecycle of ros2/demos) on the events executor.

    ``--help`` prints ``help_text()`` and returns 0 without starting ROS. A parameter file that
    is missing or misspells a node section, a parameter out of range or that nothing declares
    give one line on stderr and exit code 2. Ctrl-C (SIGINT) and SIGTERM end the loop between
    callbacks; the node's ``close()`` then logs its summary while the context is still valid.

    Returns:
        The process exit code: 0 on a clean stop (Ctrl-C, shutdown, end of work), 2 when the
        node refused its command line or parameters.

    """
    from rclpy.experimental import EventsExecutor

    argv = list(sys.argv if args is None else args)
    if help_text is not None and wants_help(argv):
        sys.stdout.write(help_text())
        return 0
    program = (argv[0].rsplit('/', 1)[-1] if argv else 'node') or 'node'
    try:
        _check_command_line(argv)
    except ConfigError as exc:
        print(f'{program}: {exc}', file=sys.stderr)
        return 2
    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        # no lock here (see _SignalWake): the executor is woken by the wakeup fd's thread
        stop.append(signum)
        if len(stop) > 1:  # a second Ctrl-C: the user means it
            signal.signal(signal.SIGINT, signal.default_int_handler)

    # before rclpy.init and the node's construction: a Ctrl-C while starting stops it cleanly
    # (and is not lost when the shell started the process with SIGINT ignored)
    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    woken = Future()
    waker = _SignalWake(woken)

    def restore_signals() -> None:
        waker.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    errors = _rclpy_error_types()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except errors as exc:
        print(f'{program}: {str(exc).strip().splitlines()[0]}', file=sys.stderr)
        restore_signals()
        return 2
    node = None
    executor = None
    code = 0
    try:
        node = node_factory()
        guard_parameter_names(node)
        executor = EventsExecutor()
        executor.add_node(node)
        # spin in slices rather than spin(): a node ends its own run by setting ``finished``,
        # a signal by setting ``stop`` (and waking the slice); the context stays valid until
        # close(). A slice dispatches every event in C++ without returning to Python per
        # event, as spin_once would (~10 us each at 1 kHz).
        while not stop and rclpy.ok() and not getattr(node, 'finished', False):
            executor.spin_until_future_complete(woken, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:
        if exc.code not in (None, 0):
            print(str(exc.code).splitlines()[0], file=sys.stderr)
            code = 2
    except errors as exc:
        print(f'{program}: {str(exc).strip().splitlines()[0]}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            if code == 0:
                closer = getattr(node, 'close', None)
                if closer is not None:
                    closer()
            elif hasattr(node, 'abort'):
                node.abort()
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
        restore_signals()
    return code
