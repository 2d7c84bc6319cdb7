"""Message types: the Jazzy + needle_msgs typestore, ros2msg definitions, RIHS01 hashes."""

from __future__ import annotations

import functools
import json
import os
import re
import sys
import warnings
from pathlib import Path
from typing import Any

from rosbags.typesys import (
    Stores,
    get_types_from_idl,
    get_types_from_msg,
    get_typestore,
)
from rosbags.typesys.store import Typestore

from .errors import BagError

NEEDLE_PACKAGE = 'needle_msgs'
_DELIMITER = '=' * 80
_PRIMITIVES = frozenset(
    {
        'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
        'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
    }
)
# Same expression rosbag2's LocalMessageDefinitionSource uses to find a .msg's dependencies.
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')


def _share_dirs() -> list[Path]:
    """Return the ``share`` directories to search for interface files, most specific first."""
    dirs: list[Path] = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share')
    dirs.append(Path(sys.prefix) / 'share')
    return [d for d in dict.fromkeys(dirs) if d.is_dir()]


def _needle_msg_dir() -> Path | None:
    """Locate the needle_msgs ``msg`` directory: installed share first, then the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        candidate = Path(get_package_share_directory(NEEDLE_PACKAGE)) / 'msg'
        if candidate.is_dir():
            return candidate
    except Exception:  # noqa: BLE001 - ament index absent or package not installed
        pass
    for share in _share_dirs():
        if (candidate := share / NEEDLE_PACKAGE / 'msg').is_dir():
            return candidate
    candidate = Path(__file__).resolve().parent.parent.parent / NEEDLE_PACKAGE / 'msg'
    return candidate if candidate.is_dir() else None


@functools.cache
def _needle_types() -> dict[str, Any]:
    """Parse the needle_msgs .msg files into a rosbags typesdict (empty if not found)."""
    msg_dir = _needle_msg_dir()
    if msg_dir is None:
        warnings.warn('needle_msgs definitions not found; needle types unavailable', stacklevel=2)
        return {}
    types: dict[str, Any] = {}
    for path in sorted(msg_dir.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'{NEEDLE_PACKAGE}/msg/{path.stem}'))
    return types


def new_typestore() -> Typestore:
    """Build a fresh Jazzy typestore with the needle_msgs types registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    if types := _needle_types():
        store.register(types)
    return store


@functools.cache
def typestore() -> Typestore:
    """Return the shared rosbags typestore: ROS 2 Jazzy plus the needle_msgs definitions.

    Returns:
        The cached typestore. Do not register bag-specific types in it (BagReader keeps its own).

    """
    return new_typestore()


def _split_typename(typename: str) -> tuple[str, str, str]:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into (package, namespace, type)."""
    parts = typename.split('/')
    if len(parts) == 2:
        return parts[0], 'msg', parts[1]
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    raise BagError(f'type name {typename!r} is not of the form pkg/msg/Type')


def full_typename(typename: str) -> str:
    """``pkg/msg/Type`` for ``pkg/msg/Type`` or ``pkg/Type`` (BagError otherwise)."""
    pkg, ns, name = _split_typename(typename)
    return f'{pkg}/{ns}/{name}'


def _interface_file(typename: str, suffix: str) -> Path | None:
    """Find the installed interface file (``.msg``/``.json``) of a type."""
    pkg, ns, name = _split_typename(typename)
    if pkg == NEEDLE_PACKAGE and ns == 'msg' and (msg_dir := _needle_msg_dir()):
        candidate = msg_dir / f'{name}{suffix}'
        if candidate.is_file():
            return candidate
    for share in _share_dirs():
        if (candidate := share / pkg / ns / f'{name}{suffix}').is_file():
            return candidate
    return None


def _single_msg_text(typename: str, store: Typestore | None) -> str:
    """Return the .msg text of one type: the installed file, else generated from the store."""
    if (path := _interface_file(typename, '.msg')) is not None:
        return path.read_text()
    store = store or typestore()  # built only when a file is missing (it takes ~0.2 s)
    full = full_typename(typename)
    if full not in store.fielddefs:
        raise BagError(f'no definition for message type {full!r}')
    text, _ = store.gendefhash(full, {}, ros_version=2)
    return text


def message_definition(typename: str, *, store: Typestore | None = None) -> str:
    """Return the full ``ros2msg`` schema text that rosbag2's MCAP writer embeds for a type.

    The top-level .msg text, then for each dependency (depth first, each once) a line of 80
    ``=``, ``MSG: pkg/Type`` and its text, exactly as rosbag2's LocalMessageDefinitionSource
    builds it. Installed .msg files are used where found (comments included); types without a
    file fall back to text generated from the typestore.

    Args:
        typename: Message type, ``pkg/msg/Type``.
        store: Typestore for the fallback; the shared one by default.

    Returns:
        The schema text.

    Raises:
        BagError: The type is unknown.

    """
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f'recursion too deep resolving the definition of {typename!r}')
        text = _single_msg_text(name, store)
        pkg = _split_typename(name)[0]
        deps = set()
        for match in _MSG_FIELD_TYPE.finditer(text):
            dep = match.group(1)
            if dep in _PRIMITIVES:
                continue
            deps.add(dep if '/' in dep else f'{pkg}/{dep}')
        result = text
        for dep in sorted(deps):
            if dep not in seen:
                seen.add(dep)
                result += f'\n{_DELIMITER}\nMSG: {dep}\n' + append(dep, depth - 1)
        return result

    return append(full_typename(typename), 50)


def type_hash(typename: str, *, store: Typestore | None = None) -> str:
    """Return the RIHS01 type description hash of a type.

    Taken from the installed ``.json`` type description where present (rosidl's own value),
    else computed by rosbags' ``hash_rihs01``.

    Args:
        typename: Message type, ``pkg/msg/Type``.
        store: Typestore for the computed hash; the shared one by default.

    Returns:
        ``RIHS01_<sha256 hex>``, or '' if the type is unknown.

    """
    full = full_typename(typename)
    if (path := _interface_file(full, '.json')) is not None:
        try:
            for entry in json.loads(path.read_text()).get('type_hashes', []):
                if entry.get('type_name') == full:
                    return str(entry['hash_string'])
        except (OSError, ValueError, KeyError):
            pass
    store = store or typestore()
    if full not in store.fielddefs:
        return ''
    return store.hash_rihs01(full)


def types_from_definition(encoding: str, text: str, typename: str) -> dict[str, Any]:
    """The types an embedded definition (``ros2msg`` or ``ros2idl`` text) defines."""
    if encoding == 'ros2idl':
        return dict(get_types_from_idl(text))
    return dict(get_types_from_msg(text, typename))


def same_fields(store: Typestore, name: str, fields: Any) -> bool:
    """Whether a store's definition of ``name`` has these fields (names compared case-blind)."""
    have = store.fielddefs[name][1]
    return [(n.lower(), d) for n, d in have] == [(n.lower(), d) for n, d in fields[1]]


def decodes(store: Typestore, data: bytes, typename: str) -> bool:
    """Whether CDR ``data`` decodes as ``typename`` with ``store``'s definitions."""
    try:
        store.deserialize_cdr(data, typename)
    except Exception:  # noqa: BLE001 - any failure means "does not decode"
        return False
    return True


def older_distro_hint(typename: str, data: bytes) -> str:
    """Which older distro's definition decodes ``data``, as a hint for an error message."""
    for name in ('ROS2_IRON', 'ROS2_HUMBLE', 'ROS2_FOXY'):
        older = get_typestore(getattr(Stores, name))
        if typename in older.fielddefs and decodes(older, data, typename):
            distro = name.split('_', 1)[1].capitalize()
            return f' (it decodes with {distro}\'s: the type changed between distros)'
    return ' (the type may have changed between distros)'
