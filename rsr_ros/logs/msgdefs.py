"""ROS 2 message definitions for MCAP schemas, concatenated the way rosbag2 (Jazzy) does it.

rosbag2_storage_mcap stores, for a type ``pkg/msg/T``, the text of ``share/pkg/msg/T.msg``
followed by every message type it depends on (recursively, each once), each preceded by a
line of 80 ``=`` and ``MSG: <name as written in the field>``.  Dependencies of one file are
visited in sorted order, depth first — the same traversal as rosbag2's
``MessageDefinitionCache::get_full_text``, so the schema bytes match a real bag's.
The ``.msg`` files come from the ament share folders (``$AMENT_PREFIX_PATH/share``, and the
virtual environment's ``share`` where the ROS wheels install them).

A type name read from a log or the graph is data: :func:`allowed_type` accepts only
``pkg/msg/Type`` with ``pkg`` in :data:`MESSAGE_PACKAGES` (the message packages this package
declares), so no code ever imports a module that a schema name says.
"""
from __future__ import annotations

import functools
import json
import os
import re
import sys

from rsr_ros.errors import UsageError

#: Line rosbag2 puts between concatenated definitions (80 '=' characters).
DELIMITER = '=' * 80 + '\n'
#: Deepest dependency chain followed before giving up (rosbag2 uses the same limit).
MAX_DEPTH = 50
#: Built-in field types that have no .msg file.
PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})

#: Message packages whose Python modules may be imported for a type named in a log or the
#: graph: exactly the message packages package.xml declares (test_package checks it).
MESSAGE_PACKAGES = frozenset({
    'builtin_interfaces', 'diagnostic_msgs', 'geometry_msgs', 'lifecycle_msgs', 'nav_msgs',
    'rcl_interfaces', 'rosgraph_msgs', 'sensor_msgs', 'std_msgs', 'tf2_msgs',
    'visualization_msgs'})

_TYPE_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$')


class DefinitionNotFound(UsageError):
    """No ``.msg`` file for a type in any ament share folder (exit 2)."""


def split_type(type_name: str) -> tuple[str, str]:
    """``'pkg/msg/T'`` or ``'pkg/T'`` → ``('pkg', 'T')``; raises for anything else."""
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise DefinitionNotFound(
            f'message type {type_name!r} is not of the form pkg/msg/Type')
    return match.group(1), match.group(3)


class TypeNotAllowed(UsageError):
    """A message type outside :data:`MESSAGE_PACKAGES` (exit 2)."""


def allowed_type(type_name: str) -> tuple[str, str]:
    """(package, Type) of ``pkg/msg/Type`` if ``pkg`` is a declared message package."""
    if not isinstance(type_name, str) or len(type_name) > 256:
        raise TypeNotAllowed(f'message type {str(type_name)[:80]!r} is not a type name')
    package, name = split_type(type_name)
    if package not in MESSAGE_PACKAGES:
        raise TypeNotAllowed(
            f'message type {type_name!r}: package {package!r} is not one of the declared '
            f'message packages ({", ".join(sorted(MESSAGE_PACKAGES))})')
    return package, name


def full_type_name(type_name: str) -> str:
    """Canonical ROS 2 name, ``'std_msgs/String'`` → ``'std_msgs/msg/String'``."""
    package, name = split_type(type_name)
    return f'{package}/msg/{name}'


def share_dirs() -> list[str]:
    """Folders searched for ``<pkg>/msg/<Type>.msg``, in order, without duplicates."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    dirs = []
    for prefix in prefixes:
        share = os.path.join(prefix, 'share')
        if os.path.isdir(share) and share not in dirs:
            dirs.append(share)
    return dirs


def _find(package: str, name: str, extension: str) -> str | None:
    for share in share_dirs():
        path = os.path.join(share, package, 'msg', name + extension)
        if os.path.isfile(path):
            return path
    return None


@functools.lru_cache(maxsize=None)
def msg_text(type_name: str) -> str:
    """Return the verbatim text of the ``.msg`` file for ``type_name``."""
    package, name = split_type(type_name)
    path = _find(package, name, '.msg')
    if path is None:
        raise DefinitionNotFound(
            f'no definition for message type {type_name!r}: {package}/msg/{name}.msg is in '
            f'none of {share_dirs()} (install the package or set AMENT_PREFIX_PATH)')
    with open(path, encoding='utf-8') as handle:
        return handle.read()


def field_type_names(text: str, package: str) -> list[str]:
    """Sorted, distinct non-primitive field types of a ``.msg`` text, as rosbag2 resolves them.

    Comments, blank lines and constants are skipped; ``T[]``, ``T[3]``, ``T[<=3]`` and
    ``string<=5`` reduce to their element type; a type without a package is in ``package``.
    """
    found = set()
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith('#'):
            continue
        token = line.split()[0]
        base = token.split('[', 1)[0].split('<=', 1)[0]
        if base in PRIMITIVES:
            continue
        found.add(base if '/' in base else f'{package}/{base}')
    return sorted(found)


@functools.lru_cache(maxsize=None)
def full_definition(type_name: str) -> str:
    """Return the ``ros2msg`` schema text rosbag2 writes for ``type_name`` (module doc)."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise DefinitionNotFound(
                f'dependencies of {type_name!r} nest deeper than {MAX_DEPTH} levels')
        package, _ = split_type(name)
        text = msg_text(name)
        result = text
        for dep in field_type_names(text, package):
            if dep not in seen:
                seen.add(dep)
                result += '\n' + DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1)
        return result

    return append(type_name, MAX_DEPTH)


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """Return the ``RIHS01_…`` type hash from the package's ``.json`` ('' if absent)."""
    package, name = split_type(type_name)
    path = _find(package, name, '.json')
    if path is None:
        return ''
    try:
        with open(path, encoding='utf-8') as handle:
            hashes = json.load(handle).get('type_hashes', [])
    except (OSError, ValueError):
        return ''
    wanted = full_type_name(type_name)
    for entry in hashes:
        if entry.get('type_name') == wanted:
            return str(entry.get('hash_string', ''))
    return ''
