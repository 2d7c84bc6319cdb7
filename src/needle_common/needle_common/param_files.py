"""ROS 2 parameter files (no rclpy): reading, merging per stage, ``/**`` sections, presets.

A parameter file is read with :func:`load_parameter_file` (one node's values) or merged for the
estimator's three stages with :func:`stage_parameters`; a section that misspells a suite node, or
a parameter no node declares, raises :class:`~.params.ConfigError` naming the closest valid name.
A package's presets live in :func:`config_dir`.
"""

from __future__ import annotations

import difflib
import importlib.util
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import yaml

from .params import ConfigError, closest_name, is_generic_ros_parameter, unknown_message

#: The package whose presets :func:`config_dir` finds by default (the estimator's).
PACKAGE_NAME = 'needle_force_estimator'


def _flatten(prefix: str, tree: Mapping[str, object], out: dict[str, object]) -> None:
    """Flatten nested parameter maps to dotted names, as ROS 2 does."""
    for key, value in tree.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, Mapping):
            _flatten(name, value, out)
        else:
            out[name] = value


def yaml_error(path: Path, error: Exception) -> str:
    """One line for an unreadable or malformed parameter file.

    ``FILE:LINE:COLUMN: problem`` where the YAML parser marks the place (1-based, as editors
    count).
    """
    mark = getattr(error, 'problem_mark', None) or getattr(error, 'context_mark', None)
    problem = getattr(error, 'problem', None) or getattr(error, 'strerror', None)
    if mark is not None:
        context = getattr(error, 'context', None)
        text = f'{problem}' + (f' ({context})' if context else '')
        return f'parameter file {path}:{mark.line + 1}:{mark.column + 1}: {text}'
    first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    return f'parameter file {path}: {problem or first}'


def _read_map(file_path: Path) -> Mapping[str, object]:
    """A parameter file's YAML document, which must be a map of node sections (ConfigError)."""
    try:
        document = yaml.safe_load(file_path.read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(yaml_error(file_path, error)) from error
    if not isinstance(document, Mapping):
        raise ConfigError(f'parameter file {file_path}: top level must be a map of node names')
    return document


def _is_wildcard(key: object) -> bool:
    return str(key).strip() in ('/**', '**')


def wildcard_parameters(paths: Sequence[str | Path]) -> dict[str, object]:
    """The ``/**`` sections' parameters of parameter files, merged in order (flattened)."""
    out: dict[str, object] = {}
    for path in paths:
        document = read_parameter_document(path)
        for key in document:
            entry = document[key]
            if _is_wildcard(key) and isinstance(entry, Mapping) and isinstance(
                    entry.get('ros__parameters'), Mapping):
                _flatten('', entry['ros__parameters'], out)
    return out


def wildcard_targets(name: str, known: Mapping[str, Iterable[str]]) -> list[str] | None:
    """The stages a ``/**`` parameter reaches (None: a misspelling).

    Each stage that declares it (a ``stage.key`` name: that stage); ``[]`` for another node's
    parameter (close to none of the suite's names); None for a misspelling (close to one of
    them, but none declares it exactly).

    ROS 2 gives a ``/**`` section to every node and each node takes the names it declares, so
    one file can serve a whole system; only a name no node of the suite declares is refused.
    """
    stage, _, key = name.partition('.')
    if key and stage in known and key in set(known[stage]):
        return [stage]
    targets = [stage for stage, names in known.items() if name in set(names)]
    if targets:
        return targets
    every = {n for names in known.values() for n in names}
    every |= {f'{stage}.{n}' for stage, names in known.items() for n in names}
    return None if closest_name(name, every) is not None else []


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


def load_parameter_file(path: str | Path, node_name: str, *,
                        wildcard: bool = True) -> dict[str, object]:
    """Read a ROS 2 parameter YAML file and return the parameters of one node.

    The file has the form ``{node_name: {ros__parameters: {...}}}``. The wildcard key ``/**`` is
    merged first, then the node's own entries (``node_name``, ``/node_name``, ``/**/node_name``,
    ``/ns/node_name``), so node entries override wildcard ones, as with ``--params-file``. Nested
    maps are flattened to dotted names. The suite's presets use ``/**/node_name`` so that they
    reach the node in any namespace (the nodes default to ``/needle``).

    Args:
        path: The YAML file.
        node_name: Node name, without namespace (e.g. ``'friction_estimator'``).
        wildcard: Include the ``/**`` sections (False: the node's own sections only).

    Returns:
        Parameter name -> value.

    Raises:
        ConfigError: If the file cannot be read or parsed, or has no entry for the node.

    """
    file_path = Path(path)
    document = _read_map(file_path)
    result: dict[str, object] = {}
    found = False
    for key in _matching_keys(document, node_name):
        if not wildcard and _is_wildcard(key):
            continue
        entry = document[key]
        if not isinstance(entry, Mapping) or not isinstance(
            entry.get('ros__parameters'), Mapping
        ):
            raise ConfigError(
                f'parameter file {file_path}: entry {key!r} must hold a ros__parameters map'
            )
        _flatten('', entry['ros__parameters'], result)
        found = True
    if not found and wildcard:
        raise ConfigError(
            f'parameter file {file_path}: no entry for node {node_name!r} or /** '
            f'(found {", ".join(repr(k) for k in document)})'
        )
    return result


def config_dir(package: str = PACKAGE_NAME) -> Path:
    """Return a package's preset directory (by default the estimator's).

    The installed share directory (``share/<package>/config``) when the package is installed in
    an ament index, else the source tree's ``config/`` next to the module package.
    """
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory(package)) / 'config'
        if share.is_dir():
            return share
    except (ImportError, LookupError, ValueError, OSError):  # not installed / no ament env
        pass
    spec = importlib.util.find_spec(package)
    origin = spec.origin if spec is not None and spec.origin else __file__
    return Path(origin).resolve().parent.parent / 'config'


#: needle_pipeline's parameter prefix of each separate node.
PIPELINE_PREFIXES = {'velocity_observer': 'observer', 'friction_estimator': 'friction',
                     'cutting_estimator': 'cutting'}


#: The suite's node names: a parameter-file section close to one of them is a typo.
SUITE_NODE_NAMES = ('velocity_observer', 'friction_estimator', 'cutting_estimator',
                    'needle_pipeline', 'robot_sim')


def read_parameter_document(path: str | Path) -> Mapping[str, object]:
    """Read a ROS 2 parameter file and refuse section names that misspell a suite node.

    A section such as ``/**/cuting_estimator`` would silently reach no node; sections of other
    nodes (not close to a suite node name) are left alone, since one file may serve a whole
    system, and so are renamed instances of a suite node (``<node>_<suffix>``, e.g. the
    ``friction_estimator_model_ii`` sections ``identify`` writes, one per fitted model).

    Raises:
        ConfigError: Missing or unparsable file, a top level that is not a map, or a section
            that misspells a suite node (naming the closest one).

    """
    file_path = Path(path)
    if not file_path.is_file():
        raise ConfigError(f'parameter file {file_path}: no such file')
    document = _read_map(file_path)
    for key in document:
        name = str(key).strip().strip('/').rsplit('/', 1)[-1]
        if name in ('**', '*') or name in SUITE_NODE_NAMES:
            continue
        if any(name.startswith(f'{node}_') for node in SUITE_NODE_NAMES):
            continue  # a renamed instance (-r __node:=friction_estimator_model_ii), identify's
        guess = difflib.get_close_matches(name, SUITE_NODE_NAMES, n=1, cutoff=0.8)
        if guess:
            raise ConfigError(f'parameter file {file_path}: section {key!r} names no node; '
                              f'did you mean {guess[0]!r}?')
    return document


def stage_parameters(paths: Sequence[str | Path],
                     known: Mapping[str, Iterable[str]] | None = None, *,
                     require_entry: bool = True) -> dict[str, dict[str, object]]:
    """Merge parameter files, in order, into per-stage values for the three estimators.

    Each file may hold the separate nodes' sections (``/**/velocity_observer``,
    ``/**/friction_estimator``, ``/**/cutting_estimator``) and/or ``needle_pipeline``'s prefixed
    form (``observer.``, ``friction.``, ``cutting.``); within one file the separate nodes'
    values come after the pipeline's, and a later file overrides an earlier one, as repeated
    ``--params-file`` does. Generic ROS names (``use_sim_time``, ``qos_overrides.*``) go to
    the stage ``''``.

    Args:
        paths: Parameter files, in the order given.
        known: Stage (``observer``, ``friction``, ``cutting``) -> its parameter names; a name
            not among them is refused, naming the closest one. None: no check.
        require_entry: Refuse a file with none of the nodes (``process_bag``); a node started
            with a file for other nodes (a launch file's) leaves it to rcl.

    Returns:
        Stage -> parameter name -> value (stages ``''``, ``observer``, ``friction``,
        ``cutting``, each present).

    Raises:
        ConfigError: An unreadable file, a misspelt section or parameter, or a file without
            any of the nodes.

    """
    out: dict[str, dict[str, object]] = {'': {}}
    out.update({stage: {} for stage in PIPELINE_PREFIXES.values()})
    for path in paths:
        document = read_parameter_document(path)
        found = False
        # the /** sections first (every node takes the names it declares), then the pipeline's
        # own, then the separate nodes' (rcl's precedence)
        for name, value in wildcard_parameters([path]).items():
            found = True
            if is_generic_ros_parameter(name):
                out[''][name] = value
                continue
            if known is None:
                continue
            targets = wildcard_targets(name, known)
            if targets is None:
                every = [n for names in known.values() for n in names]
                raise ConfigError(f'parameter file {path}: ' + unknown_message(
                    name, every, context='any node of the suite (section /**)'))
            for target in targets:
                out[target][name.partition('.')[2] if name.partition('.')[0] == target
                            and name.partition('.')[2] else name] = value
        sections: list[tuple[str, str, dict[str, object]]] = []
        if [k for k in _matching_keys(document, 'needle_pipeline') if not _is_wildcard(k)]:
            sections.append(('needle_pipeline', '',
                             load_parameter_file(path, 'needle_pipeline', wildcard=False)))
        for node, stage in PIPELINE_PREFIXES.items():
            own = [key for key in _matching_keys(document, node) if not _is_wildcard(key)]
            if own:
                sections.append((node, stage, load_parameter_file(path, node, wildcard=False)))
        for node, stage, values in sections:
            found = True
            for name, value in values.items():
                if is_generic_ros_parameter(name):
                    target, key = '', name
                elif stage:
                    target, key = stage, name
                else:
                    target, _, key = name.partition('.')
                    if target not in out or not target or not key:
                        prefixed = [f'{p}.{n}' for p, names in (known or {}).items()
                                    for n in names]
                        raise ConfigError(f'parameter file {path}: ' + unknown_message(
                            name, prefixed or [f'{p}.' for p in PIPELINE_PREFIXES.values()],
                            context=node))
                names = None if known is None else set(known.get(target, ()))
                if target and names is not None and key not in names:
                    raise ConfigError(f'parameter file {path}: ' + unknown_message(
                        key, names, context=node))
                out[target][key] = value
        if not found and require_entry:
            raise ConfigError(f'parameter file {path}: no entry for '
                              + ', '.join(['needle_pipeline', *PIPELINE_PREFIXES]))
    return out
