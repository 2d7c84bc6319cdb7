"""The suite's rclpy-side helpers: config <-> parameters, drop counting, the node main loop.

Every node of the suite has a pure config class with ``from_parameters(mapping)`` that validates
the whole set and ``to_parameters()`` giving the defaults. :class:`ConfigParameters` declares one
ROS parameter per entry, with the description taken from the class docstring's ``Attributes:``
section (one source of truth) and the ranges given by the node, validates the set at start-up and
on every change (a refused change names parameter, value and allowed range; the node keeps its
previous values), and hands each accepted config to the node.
"""

from __future__ import annotations

import inspect
import re
import sys
from collections import Counter
from collections.abc import Callable, Mapping
from typing import Any, Generic, Protocol, TypeVar

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy


class _Config(Protocol):
    @classmethod
    def from_parameters(cls, mapping: Mapping[str, object]) -> Any: ...

    def to_parameters(self) -> dict[str, object]: ...


ConfigT = TypeVar('ConfigT')
Range = tuple[float, float]


def docstring_attributes(cls: type) -> dict[str, str]:
    """Return ``{name: description}`` from a Google-style ``Attributes:`` docstring section."""
    doc = inspect.getdoc(cls) or ''
    match = re.search(r'^Attributes:\s*\n(.*?)(?:\n\S|\Z)', doc, re.S | re.M)
    if not match:
        return {}
    out: dict[str, str] = {}
    current = None
    for line in match.group(1).splitlines():
        item = re.match(r'^\s{2,4}([A-Za-z_][\w.]*)(?:\s*\(.*?\))?:\s*(.*)$', line)
        if item:
            current = item.group(1)
            out[current] = item.group(2).strip()
        elif current and line.strip():
            out[current] += ' ' + line.strip()
    return out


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
        base: dict[str, object] = cls.from_parameters(defaults or {}).to_parameters()
        self.names = tuple(base)
        self.ros_names = tuple(self._prefix + name for name in base)
        descriptions = {**docstring_attributes(config_cls), **(descriptions or {})}
        for _field, text in list(descriptions.items()):  # fields exposed under another name
            alias = re.search(r'node parameter ``(\w+)``', text)
            if alias:
                descriptions.setdefault(alias.group(1), text)
        ranges = ranges or {}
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
            node.get_logger().fatal(f'invalid parameters: {exc}')
            raise SystemExit(f'{node.get_name()}: invalid parameters: {exc}') from None
        node.add_on_set_parameters_callback(self._validate)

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


def spin(node_factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Run one node (the Jazzy lifecycle of ros2/demos) on the events executor.

    Returns:
        The process exit code: 0 on a clean stop (Ctrl-C, shutdown, end of work), 1 when the
        node refused its parameters.

    """
    from rclpy.experimental import EventsExecutor

    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = node_factory()
        executor = EventsExecutor()
        executor.add_node(node)
        # spin_once in a loop rather than spin(): a node ends its own run by setting
        # ``finished`` (shutting the context down from another thread makes the events
        # executor busy-wait), and a signal's shutdown ends the loop too.
        while rclpy.ok() and not getattr(node, 'finished', False):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:
        if exc.code not in (None, 0):
            print(exc.code, file=sys.stderr)
            code = 1
    finally:
        if node is not None:
            closer = getattr(node, 'close', None)
            if closer is not None:
                closer()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
