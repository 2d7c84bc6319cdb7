"""Shared parameter validation for the estimator cores (no rclpy).

Every core's config dataclass builds itself from the ROS node parameter names with
``from_parameters(mapping)``; the helpers here read one value each and raise
:class:`ConfigError` with a message that names the parameter, the offending value and the allowed
range, e.g. ``"epsilon=-1.0: must be > 0"``. Parameter files in ROS 2 form are read with
:func:`load_parameter_file`, and the package's presets live in :func:`config_dir`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Self

import yaml

PACKAGE_NAME = 'needle_force_estimator'

#: Parameters every ROS 2 node carries that are not part of a core's configuration.
ROS_PARAMETER_NAMES = frozenset({'use_sim_time', 'start_type_description_service'})


class ParameterConfig:
    """Mixin for frozen dataclass configs whose fields are their node's parameter names."""

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """Return the node parameter names this config reads."""
        return tuple(cls.__dataclass_fields__)  # type: ignore[attr-defined]

    @classmethod
    def from_parameters(cls, mapping: Mapping[str, object]) -> Self:
        """Build and validate a config from node parameters.

        Args:
            mapping: Parameter name -> value; missing names take their defaults, names that are
                not parameters of this config are ignored (``check_unknown`` refuses them).

        Returns:
            The validated config.

        Raises:
            ConfigError: Naming the parameter, the offending value and the allowed range.

        """
        return cls(**{name: mapping[name] for name in cls.parameter_names() if name in mapping})

    def to_parameters(self) -> dict[str, object]:
        """Return the node parameters."""
        return {name: getattr(self, name) for name in self.parameter_names()}


class ConfigError(ValueError):
    """A configuration value, a set of values or a parameter file is invalid."""


def _describe(value: object) -> str:
    """Format a parameter value for an error message, lists as ``[a, b]``."""
    if isinstance(value, (list, tuple)) or _is_array_like(value):
        return '[' + ', '.join(_describe(item) for item in value) + ']'  # type: ignore[attr-defined]
    if isinstance(value, str):
        return repr(value)
    return str(value)


def _is_array_like(value: object) -> bool:
    """Tell whether a value is a non-string sequence (list, tuple, array.array, numpy array)."""
    if isinstance(value, (str, bytes, Mapping)):
        return False
    return hasattr(value, '__len__') and hasattr(value, '__getitem__')


def as_float(name: str, value: object) -> float:
    """Convert a parameter value to a finite float.

    Args:
        name: Parameter name, for the error message.
        value: The value; int and float are accepted, bool and str are not.

    Returns:
        The value as a float.

    Raises:
        ConfigError: If the value is not a real number or is NaN/inf.

    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f'{name}={_describe(value)}: must be a number')
    result = float(value)
    if not math.isfinite(result):
        raise ConfigError(f'{name}={_describe(value)}: must be finite')
    return result


def check_range(
    name: str,
    value: object,
    *,
    greater_than: float | None = None,
    at_least: float | None = None,
    less_than: float | None = None,
    at_most: float | None = None,
    reason: str = '',
) -> float:
    """Convert a value to float and check it against bounds.

    Args:
        name: Parameter name, for the error message.
        value: The value to check.
        greater_than: Exclusive lower bound.
        at_least: Inclusive lower bound.
        less_than: Exclusive upper bound.
        at_most: Inclusive upper bound.
        reason: Optional explanation appended to the message in parentheses.

    Returns:
        The value as a finite float.

    Raises:
        ConfigError: If the value is not a finite number or is out of range.

    """
    result = as_float(name, value)
    suffix = f' ({reason})' if reason else ''
    if greater_than is not None and not result > greater_than:
        raise ConfigError(f'{name}={_describe(value)}: must be > {greater_than}{suffix}')
    if at_least is not None and not result >= at_least:
        raise ConfigError(f'{name}={_describe(value)}: must be >= {at_least}{suffix}')
    if less_than is not None and not result < less_than:
        raise ConfigError(f'{name}={_describe(value)}: must be < {less_than}{suffix}')
    if at_most is not None and not result <= at_most:
        raise ConfigError(f'{name}={_describe(value)}: must be <= {at_most}{suffix}')
    return result


def check_nonzero(name: str, value: object) -> float:
    """Convert a value to a finite, non-zero float.

    Raises:
        ConfigError: If the value is not a finite number or is zero.

    """
    result = as_float(name, value)
    if result == 0.0:
        raise ConfigError(f'{name}={_describe(value)}: must be != 0')
    return result


def check_choice(name: str, value: object, choices: Iterable[str]) -> str:
    """Check that a value is one of a set of strings.

    Raises:
        ConfigError: If the value is not a string in ``choices``.

    """
    allowed = tuple(choices)
    if not isinstance(value, str) or value not in allowed:
        raise ConfigError(
            f'{name}={_describe(value)}: must be one of ' + ', '.join(repr(c) for c in allowed)
        )
    return value


def check_string(name: str, value: object) -> str:
    """Check that a value is a non-empty string.

    Raises:
        ConfigError: If the value is not a non-empty string.

    """
    if not isinstance(value, str) or not value:
        raise ConfigError(f'{name}={_describe(value)}: must be a non-empty string')
    return value


def as_float_pair(name: str, value: object) -> tuple[float, float]:
    """Convert a two-element list of numbers (a ROS double array) to a tuple of floats.

    Raises:
        ConfigError: If the value is not a sequence of exactly two finite numbers.

    """
    if not _is_array_like(value) or len(value) != 2:  # type: ignore[arg-type]
        raise ConfigError(f'{name}={_describe(value)}: must be a list of two numbers')
    items: Sequence[object] = value  # type: ignore[assignment]
    try:
        first, second = (as_float(name, item) for item in items)
    except ConfigError:
        raise ConfigError(
            f'{name}={_describe(value)}: must be a list of two finite numbers'
        ) from None
    return first, second


def check_hurwitz(name: str, value: object) -> tuple[float, float]:
    """Check observer gains ``[a1, a2]`` for a Hurwitz polynomial ``s^2 + a1 s + a2``.

    Raises:
        ConfigError: If the value is not two finite numbers, or a1 <= 0 or a2 <= 0.

    """
    a1, a2 = as_float_pair(name, value)
    for label, gain in (('a1', a1), ('a2', a2)):
        if not gain > 0.0:
            raise ConfigError(
                f'{name}={_describe(value)}: {label} must be > 0 '
                '(s^2 + a1 s + a2 must be Hurwitz)'
            )
    return a1, a2


def check_unknown(
    mapping: Mapping[str, object], known: Iterable[str], *, context: str = ''
) -> None:
    """Reject parameter names that are not in ``known`` (a typo would silently keep a default).

    The generic ROS names (``use_sim_time``, ``qos_overrides.*``) are always accepted.

    Raises:
        ConfigError: Naming the first unknown parameter and the accepted names.

    """
    known_set = set(known)
    for key in mapping:
        if key in known_set or key in ROS_PARAMETER_NAMES or key.startswith('qos_overrides.'):
            continue
        where = f' for {context}' if context else ''
        raise ConfigError(
            f'{key}={_describe(mapping[key])}: unknown parameter{where}; known: '
            + ', '.join(sorted(known_set))
        )


def _flatten(prefix: str, tree: Mapping[str, object], out: dict[str, object]) -> None:
    """Flatten nested parameter maps to dotted names, as ROS 2 does."""
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            _flatten(name, value, out)
        else:
            out[name] = value


def _matching_keys(document: Mapping[str, object], node_name: str) -> list[str]:
    """Keys of a parameter file that apply to a node, wildcards first (rcl's precedence).

    ``/**`` applies to every node; ``name``, ``/name``, ``/**/name`` and ``/any/ns/name`` to the
    node called ``name`` (offline there is no namespace to tell ``/a/name`` from ``/b/name``).
    """
    name = node_name.strip('/').rsplit('/', 1)[-1]
    wildcard = [key for key in document if str(key).strip() in ('/**', '**')]
    own = [key for key in document
           if key not in wildcard and str(key).strip('/').rsplit('/', 1)[-1] == name]
    return wildcard + own


def load_parameter_file(path: str | Path, node_name: str) -> dict[str, object]:
    """Read a ROS 2 parameter YAML file and return the parameters of one node.

    The file has the form ``{node_name: {ros__parameters: {...}}}``. The wildcard key ``/**`` is
    merged first, then the node's own entries (``node_name``, ``/node_name``, ``/**/node_name``,
    ``/ns/node_name``), so node entries override wildcard ones, as with ``--params-file``. Nested
    maps are flattened to dotted names. The suite's presets use ``/**/node_name`` so that they
    reach the node in any namespace (the nodes default to ``/needle``).

    Args:
        path: The YAML file.
        node_name: Node name, without namespace (e.g. ``'friction_estimator'``).

    Returns:
        Parameter name -> value.

    Raises:
        ConfigError: If the file cannot be read or parsed, or has no entry for the node.

    """
    file_path = Path(path)
    try:
        document = yaml.safe_load(file_path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(f'parameter file {file_path}: {error}') from error
    if not isinstance(document, Mapping):
        raise ConfigError(f'parameter file {file_path}: top level must be a map of node names')
    result: dict[str, object] = {}
    found = False
    for key in _matching_keys(document, node_name):
        entry = document[key]
        if not isinstance(entry, Mapping) or not isinstance(
            entry.get('ros__parameters'), Mapping
        ):
            raise ConfigError(
                f'parameter file {file_path}: entry {key!r} must hold a ros__parameters map'
            )
        _flatten('', entry['ros__parameters'], result)
        found = True
    if not found:
        raise ConfigError(
            f'parameter file {file_path}: no entry for node {node_name!r} or /** '
            f'(found {", ".join(repr(k) for k in document)})'
        )
    return result


def config_dir() -> Path:
    """Return the package's preset directory.

    The installed share directory (``share/needle_force_estimator/config``) when the package is
    installed in an ament index, else the source tree's ``config/`` next to the module package.
    """
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory(PACKAGE_NAME)) / 'config'
        if share.is_dir():
            return share
    except (ImportError, LookupError, ValueError, OSError):  # not installed / no ament env
        pass
    return Path(__file__).resolve().parent.parent / 'config'


#: needle_pipeline's parameter prefix of each separate node.
PIPELINE_PREFIXES = {'velocity_observer': 'observer', 'friction_estimator': 'friction',
                     'cutting_estimator': 'cutting'}


def pipeline_parameter_file(node_file: str | Path, out: str | Path) -> Path:
    """Write the separate nodes' parameter file as one for ``needle_pipeline``.

    Each node's parameters get the stage prefix (``observer.``, ``friction.``, ``cutting.``);
    ``qos_overrides.*`` entries stay as they are (they name topics, not stages).

    Returns:
        The written file.

    Raises:
        ConfigError: If the input cannot be read or has none of the three nodes.

    """
    merged: dict[str, object] = {}
    for node, prefix in PIPELINE_PREFIXES.items():
        try:
            values = load_parameter_file(node_file, node)
        except ConfigError as exc:
            if 'no entry' in str(exc):
                continue
            raise
        for name, value in values.items():
            merged[name if name.startswith('qos_overrides.') else f'{prefix}.{name}'] = value
    if not merged:
        raise ConfigError(f'parameter file {node_file}: no entry for '
                          + ', '.join(PIPELINE_PREFIXES))
    path = Path(out)
    path.write_text(yaml.safe_dump({'/**/needle_pipeline': {'ros__parameters': merged}}))
    return path
