"""The parameter schema the suite's configs share (no rclpy).

Every core's config dataclass builds itself from the ROS node parameter names with
``from_parameters(mapping)``; its fields carry unit, range and description (:func:`param`); the
helpers here read one value each and raise :class:`ConfigError` with a message that names the
parameter, the offending value and the allowed range, e.g. ``"epsilon=-1.0: must be > 0"``.
Parameter files in ROS 2 form are read by :mod:`.param_files`.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Self

#: Parameters every ROS 2 node carries that are not part of a core's configuration.
ROS_PARAMETER_NAMES = frozenset({'use_sim_time', 'start_type_description_service'})


class ParameterConfig:
    """Mixin for frozen dataclass configs whose fields carry their parameter schema.

    Each field is declared with :func:`param` (unit, range, description, the node parameter
    name when it differs from the field name); the class reads the schema for validation
    (:meth:`validate_schema`, called first in ``__post_init__``), the nodes for their parameter
    descriptors and ``--help``, and ``tools/gen_param_docs.py`` for ``docs/parameters.md``.
    """

    @classmethod
    def schema(cls) -> dict[str, ParamSpec]:
        """Return node parameter name -> :class:`ParamSpec`, in declaration order."""
        return config_schema(cls)

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """Return the node parameter names this config reads."""
        return tuple(cls.schema())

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
        return cls(**{spec.field: mapping[name] for name, spec in cls.schema().items()
                      if name in mapping})

    def to_parameters(self) -> dict[str, object]:
        """Return the node parameters (lists for pairs, as ROS holds them)."""
        out: dict[str, object] = {}
        for name, spec in self.schema().items():
            value = getattr(self, spec.field)
            out[name] = list(value) if isinstance(value, tuple) else value
        return out

    def validate_schema(self) -> None:
        """Check every field against its schema entry and store the normalised value."""
        for name, spec in self.schema().items():
            object.__setattr__(self, spec.field, spec.check(name, getattr(self, spec.field)))


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """One parameter: default, unit, range and description (the single source of each).

    Attributes:
        default: Default value (its type is the parameter's type; tuples are ROS arrays).
        unit: SI unit, e.g. ``'N/m'``; ``''`` for names and choices, ``'-'`` for ratios.
        description: One or two sentences for descriptors, ``--help`` and the docs.
        low: Lower bound, or None.
        high: Upper bound, or None.
        low_open: The lower bound itself is refused (``> low``).
        high_open: The upper bound itself is refused (``< high``).
        choices: Allowed strings of a string parameter.
        kind: ``'float'``, ``'int'``, ``'str'``, ``'bool'``, ``'pair'``, ``'hurwitz'``,
            ``'nonzero'`` or ``'list'`` (described only; checked by its owner); inferred from the
            default when empty.
        reason: Explanation added to an out-of-range message.
        advanced: A value a user rarely needs to touch (tolerances, buffer sizes, detector
            smoothing, numerical constants): ``--help`` and ``docs/parameters.md`` list it
            after the others, under "advanced".
        field: The dataclass field (set by :func:`config_schema`; differs from the parameter
            name for ``lambda``).

    """

    default: object
    unit: str = ''
    description: str = ''
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    kind: str = ''
    reason: str = ''
    advanced: bool = False
    field: str = ''

    @property
    def type(self) -> str:
        """The value kind (inferred from the default when not given)."""
        if self.kind:
            return self.kind
        if isinstance(self.default, bool):
            return 'bool'
        if isinstance(self.default, int):
            return 'int'
        if isinstance(self.default, float):
            return 'float'
        if isinstance(self.default, tuple):
            return 'pair'
        return 'str'

    def check(self, name: str, value: object) -> object:
        """Validate one value; return it normalised (float, int, tuple).

        Raises:
            ConfigError: Naming the parameter, the value and the allowed range.

        """
        kind = self.type
        if kind == 'str':
            if self.choices:
                return check_choice(name, value, self.choices)
            return check_string(name, value)
        if kind == 'bool':
            if not isinstance(value, bool):
                raise ConfigError(f'{name}={_describe(value)}: must be true or false')
            return value
        if kind == 'hurwitz':
            return check_hurwitz(name, value)
        if kind == 'pair':
            return as_float_pair(name, value)
        if kind == 'nonzero':
            return check_nonzero(name, value)
        if kind == 'list':
            return value
        if kind == 'int':
            return check_int(name, value, at_least=self.low, at_most=self.high)
        bounds: dict[str, float | None] = {
            ('greater_than' if self.low_open else 'at_least'): self.low,
            ('less_than' if self.high_open else 'at_most'): self.high}
        return check_range(name, value, reason=self.reason, **bounds)  # type: ignore[arg-type]

    def range_text(self) -> str:
        """The allowed values as text: ``'> 0'``, ``'[0, 1]'``, ``'one of I, II'``, ``'any'``."""
        kind = self.type
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if kind == 'list':
            return (f'each in [{self.low:g}, {self.high:g}]'
                    if self.low is not None and self.high is not None else 'list')
        if kind == 'hurwitz':
            return 'a1 > 0, a2 > 0'
        if kind == 'nonzero':
            return '!= 0'
        if kind == 'str' and self.default == '':
            return "text, '' = none"
        if kind in ('str', 'bool', 'pair'):
            return {'str': 'non-empty', 'bool': 'true/false', 'pair': 'two numbers'}[kind]
        if self.low is None and self.high is None:
            return 'any'

        def num(x: float) -> str:
            return str(int(x)) if kind == 'int' else f'{x:g}'

        if self.high is None:
            return f'{">" if self.low_open else ">="} {num(self.low)}'  # type: ignore[arg-type]
        if self.low is None:
            return f'{"<" if self.high_open else "<="} {num(self.high)}'
        return (f'{"(" if self.low_open else "["}{num(self.low)}, {num(self.high)}'
                f'{")" if self.high_open else "]"}')

    def ros_range(self) -> tuple[float, float] | None:
        """``(from, to)`` for a ROS descriptor range (closed), or None when not numeric."""
        kind = self.type
        if kind not in ('float', 'int') or (self.low is None and self.high is None):
            return None
        if kind == 'int':
            big = float(2 ** 62)
            return (self.low if self.low is not None else -big,
                    self.high if self.high is not None else big)
        return (self.low if self.low is not None else -math.inf,
                self.high if self.high is not None else math.inf)


def param(default: object, unit: str = '', description: str = '', **spec: Any) -> Any:
    """Declare a config field with its parameter schema (see :class:`ParamSpec`).

    ``name=`` gives the node parameter name when it differs from the field name.
    """
    name = spec.pop('name', '')
    entry = ParamSpec(default, unit, description, **spec)
    return dataclasses.field(default=default, metadata={'param': entry, 'param_name': name})


def config_schema(cls: type) -> dict[str, ParamSpec]:
    """Node parameter name -> :class:`ParamSpec` of a config dataclass (fields with metadata)."""
    cached = cls.__dict__.get('_schema_cache')
    if cached is not None:
        return cached  # type: ignore[no-any-return]
    out: dict[str, ParamSpec] = {}
    for item in dataclasses.fields(cls):
        entry = item.metadata.get('param')
        if entry is None:
            continue
        name = item.metadata.get('param_name') or item.name
        out[name] = dataclasses.replace(entry, field=item.name)
    type.__setattr__(cls, '_schema_cache', out)
    return out


def check_int(name: str, value: object, *, at_least: float | None = None,
              at_most: float | None = None) -> int:
    """Check an integer parameter (bool and non-integral floats are refused).

    Raises:
        ConfigError: Naming the parameter, the value and the allowed range.

    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ConfigError(f'{name}={_describe(value)}: must be an integer')
    result = int(value)
    if at_least is not None and result < at_least:
        raise ConfigError(f'{name}={value}: must be >= {int(at_least)}')
    if at_most is not None and result > at_most:
        raise ConfigError(f'{name}={value}: must be <= {int(at_most)}')
    return result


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


def closest_name(name: str, known: Iterable[str]) -> str | None:
    """The known name closest to ``name`` (difflib), or None when none is close.

    A prefixed name whose last part is ``name`` (or close to it) counts too: ``model`` ->
    ``friction.model`` (needle_pipeline's stages).
    """
    names = list(known)
    matches = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    if matches:
        return matches[0]
    tails = {n.rsplit('.', 1)[-1]: n for n in reversed(names) if '.' in n}
    matches = difflib.get_close_matches(name.rsplit('.', 1)[-1], list(tails), n=1, cutoff=0.8)
    return tails[matches[0]] if matches else None


def unknown_message(name: str, known: Iterable[str], *, what: str = 'parameter',
                    context: str = '') -> str:
    """``"modle: unknown parameter of friction_estimator; did you mean 'model'?"``."""
    known_list = sorted(set(known))
    where = f' of {context}' if context else ''
    guess = closest_name(name, known_list)
    hint = (f"; did you mean {guess!r}?" if guess is not None
            else '; known: ' + ', '.join(known_list))
    return f'{name}: unknown {what}{where}{hint}'


def is_generic_ros_parameter(name: str) -> bool:
    """True for the names every node accepts (``use_sim_time``, ``qos_overrides.*``)."""
    return name in ROS_PARAMETER_NAMES or name.startswith('qos_overrides.')


def check_unknown(
    mapping: Mapping[str, object], known: Iterable[str], *, context: str = ''
) -> None:
    """Reject parameter names that are not in ``known`` (a typo would silently keep a default).

    The generic ROS names (``use_sim_time``, ``qos_overrides.*``) are always accepted. The
    message names the closest known name.

    Raises:
        ConfigError: Naming the first unknown parameter and the closest known one.

    """
    known_set = set(known)
    for key in mapping:
        if key in known_set or is_generic_ros_parameter(key):
            continue
        where = f' for {context}' if context else ''
        guess = closest_name(key, known_set)
        hint = (f"did you mean {guess!r}?" if guess is not None
                else 'known: ' + ', '.join(sorted(known_set)))
        raise ConfigError(f'{key}={_describe(mapping[key])}: unknown parameter{where}; {hint}')
