"""Graph commands of the minimal ``ros2`` fallback: ``param`` and ``topic`` on a running graph.

``tools/ros2`` (standard library only) hands ``ros2 param ...`` and ``ros2 topic ...`` to this
module in the venv's Python::

    ros2 param list [NODE]            ros2 topic list [-t]
    ros2 param get NODE NAME          ros2 topic echo TOPIC [--once | -n N]
    ros2 param describe NODE NAME     ros2 topic hz TOPIC [--window N] [-n REPORTS]
    ros2 param set NODE NAME VALUE

Output follows ros2cli's wording where a user would compare (``Double value is: 1203.0``,
``Set parameter successful``, ``average rate: 200.000``). Messages are printed as YAML-like
``field: value`` lines. Errors are one line on stderr with exit code 1 (ros2cli's code).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from .ros_types import message_class

TIMEOUT = 5.0
TYPE_NAMES = {ParameterType.PARAMETER_BOOL: 'boolean', ParameterType.PARAMETER_INTEGER: 'integer',
              ParameterType.PARAMETER_DOUBLE: 'double', ParameterType.PARAMETER_STRING: 'string',
              ParameterType.PARAMETER_BYTE_ARRAY: 'byte array',
              ParameterType.PARAMETER_BOOL_ARRAY: 'boolean array',
              ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array',
              ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
              ParameterType.PARAMETER_STRING_ARRAY: 'string array'}


class GraphError(Exception):
    """A one-line error for the user (unknown node, topic, parameter; no answer)."""


def _value(value: ParameterValue) -> Any:
    kind = value.type
    field = {ParameterType.PARAMETER_BOOL: 'bool_value',
             ParameterType.PARAMETER_INTEGER: 'integer_value',
             ParameterType.PARAMETER_DOUBLE: 'double_value',
             ParameterType.PARAMETER_STRING: 'string_value',
             ParameterType.PARAMETER_BYTE_ARRAY: 'byte_array_value',
             ParameterType.PARAMETER_BOOL_ARRAY: 'bool_array_value',
             ParameterType.PARAMETER_INTEGER_ARRAY: 'integer_array_value',
             ParameterType.PARAMETER_DOUBLE_ARRAY: 'double_array_value',
             ParameterType.PARAMETER_STRING_ARRAY: 'string_array_value'}.get(kind)
    if field is None:
        return None
    result = getattr(value, field)
    return list(result) if kind >= ParameterType.PARAMETER_BYTE_ARRAY else result


def _to_parameter_value(text: str) -> ParameterValue:
    """A command-line value (YAML, as ``ros2 param set``) -> ParameterValue."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    out = ParameterValue()
    if isinstance(value, bool):
        out.type, out.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        out.type, out.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        out.type, out.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, list) and value and all(isinstance(v, (int, float))
                                                   and not isinstance(v, bool) for v in value):
        out.type = ParameterType.PARAMETER_DOUBLE_ARRAY
        out.double_array_value = [float(v) for v in value]
    elif isinstance(value, list) and all(isinstance(v, str) for v in value):
        out.type, out.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, value
    else:
        out.type, out.string_value = ParameterType.PARAMETER_STRING, str(text)
    return out


class Graph:
    """A short-lived node that asks the graph."""

    def __init__(self) -> None:
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(args=['ros2'], signal_handler_options=SignalHandlerOptions.NO)
        self.node = Node(f'ros2_fallback_{int(time.time() * 1000) % 100000}',
                         start_parameter_services=False)

    def close(self) -> None:
        """Destroy the node and the context."""
        self.node.destroy_node()
        rclpy.try_shutdown()

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``done()`` or ``timeout`` seconds; return ``done()``."""
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                return False
            rclpy.spin_once(self.node, timeout_sec=0.05)
        return True

    def settle(self, timeout: float = 4.0, quiet: float = 0.7) -> None:
        """Wait for discovery: until the graph stops changing for ``quiet`` s (max ``timeout``)."""
        end = time.monotonic() + timeout
        last, changed = None, time.monotonic()
        while time.monotonic() < end:
            state = (tuple(sorted(self.node.get_node_names_and_namespaces())),
                     tuple(sorted(n for n, _ in self.node.get_topic_names_and_types())))
            if state != last:
                last, changed = state, time.monotonic()
            elif len(state[0]) > 1 and time.monotonic() - changed >= quiet:
                return
            rclpy.spin_once(self.node, timeout_sec=0.1)

    def nodes(self) -> list[str]:
        """Fully qualified names of the other nodes on the graph."""
        self.settle()
        names = self.node.get_node_names_and_namespaces()
        own = self.node.get_name()
        return sorted((ns.rstrip('/') + '/' + name) for name, ns in names if name != own)

    def resolve_node(self, name: str) -> str:
        """A node name as the user typed it -> its full name (GraphError naming the closest)."""
        full = name if name.startswith('/') else '/' + name
        own = self.node.get_name()

        def found() -> bool:
            return any((ns.rstrip('/') + '/' + n) == full
                       for n, ns in self.node.get_node_names_and_namespaces() if n != own)

        if self.spin_until(found, 3.0):
            return full
        nodes = self.nodes()
        if full in nodes:
            return full
        from .params import closest_name
        guess = closest_name(full, nodes)
        raise GraphError(f'Node not found: {full}' + (f' (did you mean {guess}?)' if guess
                                                        else f' (nodes: {", ".join(nodes)})'))

    def call(self, node: str, service: str, srv: Any, request: Any) -> Any:
        """Call ``node/service`` and return the response (GraphError on no answer)."""
        client = self.node.create_client(srv, f'{node}/{service}')
        try:
            if not self.spin_until(client.service_is_ready, TIMEOUT):
                raise GraphError(f'{node}: no {service} service (is it a ROS node with '
                                 'parameters?)')
            future = client.call_async(request)
            if not self.spin_until(future.done, TIMEOUT):
                raise GraphError(f'{node}/{service}: no answer within {TIMEOUT:g} s')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def parameter_names(self, node: str) -> list[str]:
        """The node's parameter names, sorted."""
        return sorted(self.call(node, 'list_parameters', ListParameters,
                                ListParameters.Request()).result.names)

    def check_parameter(self, node: str, name: str) -> None:
        """GraphError naming the closest parameter when ``name`` is not one of the node's."""
        names = self.parameter_names(node)
        if name not in names:
            from .params import closest_name
            guess = closest_name(name, names)
            raise GraphError(f'Parameter not set: {name} on {node}'
                             + (f' (did you mean {guess}?)' if guess else ''))


def cmd_param(graph: Graph, argv: Sequence[str]) -> int:
    """``ros2 param list|get|describe|set``."""
    parser = argparse.ArgumentParser(prog='ros2 param')
    sub = parser.add_subparsers(dest='verb', required=True)
    p_list = sub.add_parser('list', help='parameter names of a node (or of every node)')
    p_list.add_argument('node', nargs='?')
    for verb in ('get', 'describe'):
        p = sub.add_parser(verb)
        p.add_argument('node')
        p.add_argument('name')
    p_set = sub.add_parser('set')
    p_set.add_argument('node')
    p_set.add_argument('name')
    p_set.add_argument('value')
    args = parser.parse_args(argv)
    if args.verb == 'list':
        nodes = [graph.resolve_node(args.node)] if args.node else graph.nodes()
        for node in nodes:
            try:
                names = graph.parameter_names(node)
            except GraphError:
                continue
            print(f'{node}:')
            for name in names:
                print(f'  {name}')
        return 0
    node = graph.resolve_node(args.node)
    graph.check_parameter(node, args.name)
    if args.verb == 'get':
        reply = graph.call(node, 'get_parameters', GetParameters,
                           GetParameters.Request(names=[args.name]))
        value = reply.values[0]
        kind = TYPE_NAMES.get(value.type, 'unknown').capitalize()
        print(f'{kind} value is: {_value(value)}')
        return 0
    if args.verb == 'describe':
        reply = graph.call(node, 'describe_parameters', DescribeParameters,
                           DescribeParameters.Request(names=[args.name]))
        desc = reply.descriptors[0]
        print(f'Parameter name: {desc.name}')
        print(f'  Type: {TYPE_NAMES.get(desc.type, "not set")}')
        print(f'  Description: {desc.description}')
        print('  Constraints:')
        if desc.read_only:
            print('    Read only: true')
        if desc.dynamic_typing:
            print('    Dynamic typing: true')
        for rng in (*desc.floating_point_range, *desc.integer_range):
            print(f'    Min value: {rng.from_value}')
            print(f'    Max value: {rng.to_value}')
            if rng.step:
                print(f'    Step: {rng.step}')
        return 0
    request = SetParameters.Request(parameters=[
        ParameterMsg(name=args.name, value=_to_parameter_value(args.value))])
    result = graph.call(node, 'set_parameters', SetParameters, request).results[0]
    if result.successful:
        print('Set parameter successful')
        return 0
    print(f'Setting parameter failed: {result.reason}')
    return 1


def _yaml_lines(msg: Any, indent: str = '') -> list[str]:
    lines = []
    for field in msg.get_fields_and_field_types():
        value = getattr(msg, field)
        if hasattr(value, 'get_fields_and_field_types'):
            lines.append(f'{indent}{field}:')
            lines += _yaml_lines(value, indent + '  ')
        elif isinstance(value, (list, tuple)) or (hasattr(value, 'tolist')
                                                   and not isinstance(value, (int, float))):
            items = list(value)
            if items and hasattr(items[0], 'get_fields_and_field_types'):
                lines.append(f'{indent}{field}:')
                for item in items:
                    sub = _yaml_lines(item, indent + '  ')
                    lines.append(f'{indent}- {sub[0].strip()}')
                    lines += sub[1:]
            else:
                plain = [v.item() if hasattr(v, 'item') else v for v in items]
                lines.append(f'{indent}{field}: {plain}')
        else:
            lines.append(f'{indent}{field}: {value!r}' if isinstance(value, str)
                         else f'{indent}{field}: {value}')
    return lines


def _topic_type(graph: Graph, topic: str) -> tuple[str, type]:
    wanted = topic if topic.startswith('/') else '/' + topic
    end = time.monotonic() + TIMEOUT  # discovery on a busy machine takes seconds
    types: dict[str, list[str]] = {}
    while time.monotonic() < end:
        types = dict(graph.node.get_topic_names_and_types())
        if wanted in types:
            break
        rclpy.spin_once(graph.node, timeout_sec=0.1)
    if wanted not in types:
        from .params import closest_name
        guess = closest_name(wanted, types)
        raise GraphError(f'Could not determine the type for the passed topic {wanted}'
                         + (f' (did you mean {guess}?)' if guess else ''))
    cls = message_class(types[wanted][0])
    if cls is None:
        raise GraphError(f'{wanted}: type {types[wanted][0]} is not importable here')
    return wanted, cls


def cmd_topic(graph: Graph, argv: Sequence[str]) -> int:
    """``ros2 topic list|echo|hz``."""
    parser = argparse.ArgumentParser(prog='ros2 topic')
    sub = parser.add_subparsers(dest='verb', required=True)
    p_list = sub.add_parser('list')
    p_list.add_argument('-t', '--show-types', action='store_true')
    p_echo = sub.add_parser('echo')
    p_echo.add_argument('topic')
    p_echo.add_argument('--once', action='store_true')
    p_echo.add_argument('-n', '--max-count', type=int, default=0)
    p_hz = sub.add_parser('hz')
    p_hz.add_argument('topic')
    p_hz.add_argument('--window', '-w', type=int, default=10000)
    p_hz.add_argument('-n', '--reports', type=int, default=0,
                      help='stop after N reports (0 = until Ctrl-C)')
    args = parser.parse_args(argv)
    if args.verb == 'list':
        graph.settle()
        for name, types in sorted(graph.node.get_topic_names_and_types()):
            print(f'{name} [{", ".join(types)}]' if args.show_types else name)
        return 0
    topic, cls = _topic_type(graph, args.topic)
    # best effort matches reliable and best-effort publishers alike
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    if args.verb == 'echo':
        limit = 1 if args.once else args.max_count
        seen = [0]

        def show(msg: Any) -> None:
            if limit and seen[0] >= limit:
                return
            seen[0] += 1
            print('\n'.join(_yaml_lines(msg)) + '\n---', flush=True)

        graph.node.create_subscription(cls, topic, show, qos)
        graph.spin_until(lambda: bool(limit) and seen[0] >= limit, math.inf)
        return 0
    stamps: deque[float] = deque(maxlen=args.window)
    graph.node.create_subscription(cls, topic, lambda _m: stamps.append(time.monotonic()), qos)
    reports = 0
    while not args.reports or reports < args.reports:
        graph.spin_until(lambda: False, 1.0)
        if len(stamps) < 2:
            continue
        gaps = [b - a for a, b in zip(list(stamps)[:-1], list(stamps)[1:], strict=True)]
        mean = sum(gaps) / len(gaps)
        std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
        print(f'average rate: {1.0 / mean:.3f}\n\tmin: {min(gaps):.3f}s max: {max(gaps):.3f}s '
              f'std dev: {std:.5f}s window: {len(stamps)}', flush=True)
        reports += 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m needle_common.ros2_graph {param,topic} ...``."""
    args = list(sys.argv[1:] if argv is None else argv)
    commands = {'param': cmd_param, 'topic': cmd_topic}
    if not args or args[0] not in commands:
        print('usage: ros2 {param,topic} ...', file=sys.stderr)
        return 2
    graph = Graph()
    try:
        return commands[args[0]](graph, args[1:])
    except GraphError as exc:
        print(str(exc), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        graph.close()


if __name__ == '__main__':
    sys.exit(main())
