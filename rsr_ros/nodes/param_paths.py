"""Paths in node parameters (``bundle``, ``config``, the recorder's ``output``): resolved one
way and checked before a node uses them, with one line naming the parameter (exit 2).

Resolution (docs/ros.md "Paths in parameters"): an empty value means the packaged default
(the bundle and config under the package's share directory, or the source tree), which
the loaders find themselves; ``~`` is expanded; a relative path is relative to the
**current directory** of the node's process (what ``ros2 run`` and a launch file's
``cwd`` give it), never to the params file it came from.  The result is absolute, so what
the node logs is what it opened.
"""
from __future__ import annotations

import os

from rsr_ros.errors import ConfigError


def resolve(value: str) -> str:
    """The absolute path a parameter value names ('' stays '': the packaged default)."""
    if not value:
        return ''
    return os.path.abspath(os.path.expanduser(value))


def _named(name: str, value: str, path: str) -> str:
    """How an error names the parameter and its path (both, when they differ)."""
    return f'parameter {name!r}: {value!r}' + ('' if value == path else f' ({path})')


def input_file(name: str, value: str, error=ConfigError, missing: str = 'no such file') -> str:
    """``value`` resolved, checked to be an existing readable regular file (``error``
    naming ``name`` otherwise, ``missing`` what it says of a file that is not there); ''
    (the packaged default) passes unchecked."""
    path = resolve(value)
    if not path:
        return path
    where = _named(name, value, path)
    if not os.path.exists(path):
        raise error(f'{where}: {missing}')
    if os.path.isdir(path):
        raise error(f'{where}: is a directory, not a file')
    if not os.path.isfile(path):
        raise error(f'{where}: is not a regular file')
    if not os.access(path, os.R_OK):
        raise error(f'{where}: not readable')
    return path


def output_path(name: str, value: str) -> str:
    """``value`` resolved, checked to be creatable: its nearest existing folder is a
    writable directory ('' passes: the writer picks a new default name)."""
    path = resolve(value)
    if not path:
        return path
    where = _named(name, value, path)
    folder = path if value.endswith(os.sep) or os.path.isdir(path) \
        else os.path.dirname(path)
    while folder and not os.path.lexists(folder):
        folder = os.path.dirname(folder)
    if not os.path.isdir(folder):
        raise ConfigError(f'{where}: {folder} is not a directory')
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ConfigError(f'{where}: {folder} is not writable')
    return path + (os.sep if value.endswith(os.sep) else '')
