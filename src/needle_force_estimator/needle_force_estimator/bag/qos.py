"""QoS profiles as rosbag2 stores them (metadata v9 dicts and their YAML)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from rosbags.rosbag2.metadata import dump_qos_v9

from .errors import BagError

_QOS_ENUMS = {
    'history': ['system_default', 'keep_last', 'keep_all', 'unknown'],
    'reliability': ['system_default', 'reliable', 'best_effort', 'unknown', 'best_available'],
    'durability': [
        'system_default', 'transient_local', 'volatile', 'unknown', 'best_available'
    ],
    'liveliness': [
        'system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
        'best_available',
    ],
}
_QOS_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
_QOS_DEFAULTS: dict[str, Any] = {
    'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'volatile',
    'deadline': _QOS_INFINITE, 'lifespan': _QOS_INFINITE, 'liveliness': 'automatic',
    'liveliness_lease_duration': _QOS_INFINITE, 'avoid_ros_namespace_conventions': False,
}


def normalize_qos(profile: Mapping[str, Any]) -> dict[str, Any]:
    """Normalize one QoS profile dict to rosbag2's v9 form (policy names as lower-case strings).

    Accepts integer enums (metadata <= v8) or names in any case; missing keys get rosbag2's
    defaults (keep_last 10, reliable, volatile, infinite durations, automatic liveliness).

    Raises:
        BagError: An unknown key or policy value.

    """
    if unknown := sorted(set(profile) - set(_QOS_DEFAULTS)):
        raise BagError(f'unknown QoS key(s) {", ".join(unknown)}')
    out: dict[str, Any] = {}
    for key, default in _QOS_DEFAULTS.items():
        value = profile.get(key, default)
        if key in _QOS_ENUMS:
            names = _QOS_ENUMS[key]
            if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(names):
                value = names[value]
            elif isinstance(value, str) and value.lower() in names:
                value = value.lower()
            else:
                raise BagError(f'QoS {key} {value!r} is not one of {", ".join(names)}')
        elif key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            value = {'sec': int(value['sec']), 'nsec': int(value['nsec'])}
        elif key == 'depth':
            value = int(value)
        else:
            value = bool(value)
        out[key] = value
    return out


def qos_to_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """Serialize QoS profiles to the YAML string rosbag2 stores (empty string for none)."""
    lines: list[str] = []
    for profile in profiles:
        qos = normalize_qos(profile)
        first = True
        for key, value in qos.items():
            lead = '- ' if first else '  '
            first = False
            if isinstance(value, dict):
                lines.append(f'{lead}{key}:')
                lines.append(f'    sec: {value["sec"]}')
                lines.append(f'    nsec: {value["nsec"]}')
            elif isinstance(value, bool):
                lines.append(f'{lead}{key}: {"true" if value else "false"}')
            else:
                lines.append(f'{lead}{key}: {value}')
    return '\n'.join(lines)


def qos_from_rosbags(qos: Sequence[Any]) -> list[dict[str, Any]]:
    """The QoS profiles rosbags read, as normalised rosbag2 (metadata v9) dicts."""
    out = []
    for item in dump_qos_v9(list(qos)):
        try:
            out.append(normalize_qos(dict(item)))
        except BagError:
            out.append(dict(item))
    return out
