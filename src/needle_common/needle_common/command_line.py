"""A node's command line without rclpy: ``--ros-args`` parts, parameter files, ``--help`` text.

:mod:`.ros_support` re-exports these for the nodes; the offline tools use them too.
"""

from __future__ import annotations

from collections.abc import Sequence

from .params import ParamSpec

__all__ = ['config_parameters', 'describe_spec', 'format_help', 'params_files',
           'ros_arguments', 'wants_help']


def describe_spec(spec: ParamSpec) -> str:
    """A descriptor's description: text, unit and allowed values."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    return f'{spec.description}{unit} (allowed: {spec.range_text()})'


def ros_arguments(args: Sequence[str]) -> list[str]:
    """The ``--ros-args`` part(s) of a command line (up to ``--`` each)."""
    out: list[str] = []
    inside = False
    for arg in args:
        if arg == '--ros-args':
            inside = True
        elif arg == '--' and inside:
            inside = False
        elif inside:
            out.append(arg)
    return out


def params_files(args: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths of the ``--ros-args`` part, in order."""
    ros = ros_arguments(args)
    return [ros[i + 1] for i, arg in enumerate(ros[:-1]) if arg == '--params-file']


def wants_help(args: Sequence[str]) -> bool:
    """True for ``--help`` / ``-h`` anywhere on the line (``--ros-args --help`` too)."""
    return any(arg in ('--help', '-h') for arg in args[1:])


def format_help(executable: str, summary: str,
                topics: Sequence[tuple[str, str, str]],
                parameters: Sequence[tuple[str, ParamSpec]], *,
                extra: str = '') -> str:
    """``--help`` text: what it does, its topics, every parameter with unit, default, range.

    Args:
        executable: The executable name.
        summary: What it does (a paragraph).
        topics: ``(direction, relative name, type)`` per topic, direction ``'in'``/``'out'``.
        parameters: ``(ROS name, spec)`` of every parameter.
        extra: A closing paragraph (examples).

    """
    lines = [f'usage: ros2 run <package> {executable} [--help] '
             '[--ros-args [-p NAME:=VALUE] [--params-file FILE] [-r FROM:=TO]]', '',
             summary.strip().replace('``', '`'), '',
             'topics (relative to the namespace, default /needle):']
    for direction, name, typename in topics:
        lines.append(f'  {direction:<4} {name:<24} {typename}')
    lines += ['', 'parameters (-p NAME:=VALUE or --params-file; NAME [unit] = default, allowed):']

    def entry(name: str, spec: ParamSpec) -> list[str]:
        default = spec.default
        shown = (list(default) if isinstance(default, tuple) else default)
        unit = f' [{spec.unit}]' if spec.unit else ''
        return [f'  {name}{unit} = {shown!r}, {spec.range_text()}', f'      {spec.description}']

    advanced = [(name, spec) for name, spec in parameters if spec.advanced]
    for name, spec in parameters:
        if not spec.advanced:
            lines += entry(name, spec)
    inputs = any(direction == 'in' for direction, _, _ in topics)
    lines += ['', 'Also: use_sim_time (bool, default false)' + (
        '; qos_overrides./<topic>.subscription.depth etc. for the inputs\' QoS.' if inputs
        else '.')]
    if extra:
        lines += ['', extra.strip()]
    if advanced:
        lines += ['', 'advanced parameters (tolerances, buffer sizes, detector smoothing, '
                  'numerical constants: the defaults suit every set-up we know):']
        for name, spec in advanced:
            lines += entry(name, spec)
    return '\n'.join(lines) + '\n'


def config_parameters(prefix: str, config_cls: type) -> list[tuple[str, ParamSpec]]:
    """``(ROS name, spec)`` of a config class's schema, with a stage prefix."""
    schema: dict[str, ParamSpec] = config_cls.schema()  # type: ignore[attr-defined]
    lead = f'{prefix}.' if prefix else ''
    return [(lead + name, spec) for name, spec in schema.items()]
