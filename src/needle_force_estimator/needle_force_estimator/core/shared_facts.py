"""The set-up's physical facts, each declared once and read by every stage (no rclpy).

A parameter file (or a command line) gives the estimator's stages their values per stage
(``observer``, ``friction``, ``cutting``). A few values are facts of the set-up rather than of a
stage: the tissue surface (``entry_position``, read by the friction stage for the contact length
and by the cutting stage for the tip depth and the F/T tare), the tissue thickness and the
needle mass. :func:`share` takes the values as given (only those given, not the defaults) and:

- gives a fact declared by several stages, given to one of them, to all of them (a ``/**``
  section does the same); two stages given different values are refused (:class:`ConfigError`:
  one surface, one value);
- derives the friction's ``contact_mode`` from what was given when it was not given itself: a
  surface position means the contact is tracked from it (``'tracked'``), else ``'fixed'``;
- lists the warnings of what the values mean together: a value the chosen contact mode ignores,
  friction values that are the built-in Gellan ones (``identify`` fits the user's own).

``needle_pipeline``, ``friction_estimator``, ``cutting_estimator`` and ``process_bag`` all call
:func:`share`, so a file behaves the same live and offline (``docs/parameters.md``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

from needle_common.params import ConfigError, ParameterConfig

from .cutting_config import CuttingConfig
from .friction_config import FrictionConfig
from .observer_config import ObserverConfig

__all__ = ['FACTS', 'FRICTION_VALUES', 'KEY_PARAMETERS', 'STAGES', 'Shared', 'describe',
           'merge', 'share', 'shared_names', 'spread', 'stage_names']

#: The estimator's stages in pipeline order: name (needle_pipeline's parameter prefix), config.
STAGES: tuple[tuple[str, type[ParameterConfig]], ...] = (('observer', ObserverConfig),
                                                          ('friction', FrictionConfig),
                                                          ('cutting', CuttingConfig))
#: The set-up's physical facts (docs/parameters.md, "The set-up"): name -> the stage(s) that
#: read it.
FACTS: dict[str, tuple[str, ...]] = {'entry_position': ('friction', 'cutting'),
                                     'tissue_thickness': ('friction',),
                                     'mass': ('cutting',)}
#: The friction values identify fits; none of them given: the built-in Gellan ones (002).
FRICTION_VALUES = ('sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'alpha')
#: What a start line shows per stage (the nodes and process_bag).
KEY_PARAMETERS: dict[str, tuple[str, ...]] = {
    'friction': ('model', 'contact_mode', 'sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c',
                 'alpha', 'entry_position', 'tissue_thickness', 'bristle_drive',
                 'tissue_damping'),
    'cutting': ('mass', 'entry_position', 'max_wait', 'tare_samples')}


def stage_names() -> dict[str, tuple[str, ...]]:
    """Stage -> the parameter names it declares (what a parameter file may give it)."""
    return {stage: cls.parameter_names() for stage, cls in STAGES}


def shared_names() -> dict[str, tuple[str, ...]]:
    """The parameters several stages declare -> those stages (one fact, several readers)."""
    names = stage_names()
    every = {name for declared in names.values() for name in declared}
    out = {name: tuple(stage for stage, declared in names.items() if name in declared)
           for name in sorted(every)}
    return {name: stages for name, stages in out.items() if len(stages) > 1}


class Shared(NamedTuple):
    """The given values with the shared facts spread (:func:`share`).

    Attributes:
        values: Stage -> parameter name -> value: the values given, each shared fact given to
            every stage that reads it, and the derived ``contact_mode``.
        derived: Stage -> parameter names :func:`share` set (not given as such).
        notes: What was derived: (stage, line), e.g. ``('friction', 'friction.contact_mode=
            tracked: ...')``.
        warnings: What the values mean together that the user may not expect: (stage, line).

    """

    values: dict[str, dict[str, object]]
    derived: dict[str, tuple[str, ...]]
    notes: list[tuple[str, str]]
    warnings: list[tuple[str, str]]


def _text(value: object) -> str:
    """A value as a parameter file writes it: ``0.02``, ``'II'``, ``[1.0, 2.0]``."""
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_text(item) for item in value) + ']'
    return repr(value) if isinstance(value, str) else str(value)


def _same(a: object, b: object) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(
            a, bool) and not isinstance(b, bool):
        return float(a) == float(b)
    return a == b


def spread(given: Mapping[str, Mapping[str, object]]
           ) -> tuple[dict[str, dict[str, object]], dict[str, list[str]]]:
    """Give each shared fact given to one stage to every stage that reads it.

    Args:
        given: Stage -> the parameters one source (a file, a command line) gives it.

    Returns:
        Stage -> the values with the facts spread; stage -> the names spread to it.

    Raises:
        ConfigError: A fact two stages are given different values of, naming both.

    """
    values = {stage: dict(given.get(stage, {})) for stage, _ in STAGES}
    derived: dict[str, list[str]] = {stage: [] for stage, _ in STAGES}
    for name, stages in shared_names().items():
        told = [(stage, values[stage][name]) for stage in stages if name in values[stage]]
        if not told:
            continue
        first_stage, first = told[0]
        for stage, value in told[1:]:
            if not _same(value, first):
                raise ConfigError(
                    f'{first_stage}.{name}={_text(first)} but {stage}.{name}={_text(value)}: '
                    f'one fact of the set-up, one value (give {name} once, e.g. in a /** '
                    'section)')
        for stage in stages:
            if name not in values[stage]:
                values[stage][name] = first
                derived[stage].append(name)
    return values, derived


def merge(sources: Sequence[Mapping[str, Mapping[str, object]]]) -> dict[str, dict[str, object]]:
    """Merge sources in order (files as repeated ``--params-file``), each spread first.

    A later source's fact replaces an earlier one's in every stage that reads it (a later file
    that moves the surface moves it for every stage).

    Raises:
        ConfigError: One source gives two values of one fact.

    """
    out: dict[str, dict[str, object]] = {stage: {} for stage, _ in STAGES}
    for source in sources:
        values, _ = spread(source)
        for stage, _cls in STAGES:
            out[stage].update(values[stage])
    return out


def share(given: Mapping[str, Mapping[str, object]]) -> Shared:
    """Spread the shared facts over the stages; derive the contact mode; list the warnings.

    Args:
        given: Stage -> the parameters given to it (not its defaults); stages missing are
            given nothing (several sources: :func:`merge` them first).

    Returns:
        The completed values, what was derived, and the warnings.

    Raises:
        ConfigError: A fact two stages are given different values of, naming both.

    """
    values, derived = spread(given)
    notes: list[tuple[str, str]] = []
    warnings: list[tuple[str, str]] = []
    friction = values['friction']
    surface = 'entry_position' in friction
    if 'contact_mode' not in friction and surface:
        friction['contact_mode'] = 'tracked'
        derived['friction'].append('contact_mode')
        notes.append(('friction', 'friction.contact_mode=tracked: the contact is tracked from '
                      'the given entry_position (contact_mode: fixed keeps contact_length)'))
    mode = friction.get('contact_mode', FrictionConfig.schema()['contact_mode'].default)
    if mode == 'fixed':
        if surface:
            warnings.append(('friction', 'friction.entry_position='
                             f'{_text(friction["entry_position"])} is not used by the '
                             'friction: contact_mode fixed takes contact_length (the cutting '
                             'stage still measures the tip depth from it); contact_mode: '
                             'tracked follows the contact from it'))
        if 'tissue_thickness' in friction:
            hint = ('' if surface else '; give entry_position (the tissue surface) to track '
                    'the contact from it, or contact_mode: detected')
            warnings.append(('friction', 'friction.tissue_thickness='
                             f'{_text(friction["tissue_thickness"])} is not used: '
                             f'contact_mode fixed takes contact_length{hint}'))
    if not any(name in friction for name in FRICTION_VALUES):
        warnings.append(('friction', 'the friction values are the built-in ones of a Gellan '
                         'phantom (002 Table 4 case 1; sigma0, mu_s, mu_c, ... not given): '
                         'for your tissue run identify on a calibration recording (ros2 run '
                         'needle_force_estimator identify --help), or take a preset '
                         '(porcine_liver.yaml, ...)'))
    return Shared(values, {stage: tuple(names) for stage, names in derived.items()}, notes,
                  warnings)


def describe(configs: Mapping[str, ParameterConfig], given: Mapping[str, Sequence[str]],
             keys: Mapping[str, Sequence[str]] | None = None) -> str:
    """``'friction.model=III-B, ..., cutting.mass=0.044058*'``: ``*`` marks given values.

    Args:
        configs: Stage -> its config.
        given: Stage -> the parameter names given (from a file, the command line or shared).
        keys: Stage -> the names to show (default :data:`KEY_PARAMETERS`).

    """
    parts = []
    for stage, names in (keys or KEY_PARAMETERS).items():
        if stage not in configs:
            continue
        values = configs[stage].to_parameters()  # type: ignore[attr-defined]
        for name in names:
            value = values[name]
            shown = f'{value:g}' if isinstance(value, float) else str(value)
            mark = '*' if name in given.get(stage, ()) else ''
            parts.append(f'{stage}.{name}={shown}{mark}')
    return ', '.join(parts)
