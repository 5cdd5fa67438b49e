"""Bag directories and the YAML inside a log: ``metadata.yaml`` may only name a file inside
its bag, and YAML (channel QoS, the ``rosbag2`` metadata, ``metadata.yaml``) is parsed
without aliases (a 703-byte alias bomb once expanded to gigabytes) and under
:data:`MAX_YAML_BYTES`."""
from __future__ import annotations

import os

import yaml

from rsr_ros.logs.records import LogError

#: Largest YAML text the reader parses (QoS profiles, bag metadata: a few KiB in practice).
MAX_YAML_BYTES = 1024 * 1024


class _NoAliasLoader(yaml.SafeLoader):
    """yaml's safe loader without anchors/aliases (no exponential expansion)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(None, None, 'YAML aliases are not allowed',
                                              event.start_mark)
        return super().compose_node(parent, index)


def load_yaml_text(text, what: str):
    """Parse YAML found in a log (no aliases, at most :data:`MAX_YAML_BYTES`)."""
    if len(text) > MAX_YAML_BYTES:
        raise LogError(f'{what}: {len(text)} bytes of YAML, more than {MAX_YAML_BYTES}')
    try:
        return yaml.load(text, Loader=_NoAliasLoader)  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        raise LogError(f'{what}: not valid YAML ({type(exc).__name__})') from None


def bag_file_in(directory: str, relative) -> str:
    """The file a bag's ``metadata.yaml`` names, refused unless it lies inside the bag."""
    if (not isinstance(relative, str) or not relative or os.path.isabs(relative)
            or os.path.normpath(relative).split(os.sep)[0] in (os.pardir, '')):
        raise LogError(f'{directory}/metadata.yaml: relative_file_paths entry {relative!r} '
                       f'is not a file inside the bag directory')
    path = os.path.join(directory, relative)
    root = os.path.realpath(directory)
    if os.path.commonpath([root, os.path.realpath(path)]) != root:
        raise LogError(f'{directory}/metadata.yaml: {relative!r} leads outside the bag '
                       f'directory')
    return path


def resolve_log_path(path: str) -> str:
    """Return the ``.mcap`` file of ``path``: itself, or the one inside a bag directory."""
    if not os.path.exists(path):
        raise LogError(f'{path}: no such log file')
    if not os.path.isdir(path):
        return path
    meta = os.path.join(path, 'metadata.yaml')
    if os.path.isfile(meta):
        relative = None
        try:
            with open(meta, 'rb') as handle:
                text = handle.read(MAX_YAML_BYTES + 1)
            info = load_yaml_text(text, meta)['rosbag2_bagfile_information']
            relative = info['relative_file_paths'][0]
        except (OSError, LogError, KeyError, IndexError, TypeError):
            pass                    # unreadable metadata: fall back to the one .mcap file
        if relative is not None:
            return bag_file_in(path, relative)
    files = sorted(f for f in os.listdir(path) if f.endswith('.mcap'))
    if len(files) != 1:
        raise LogError(f'{path}: directory holds {len(files)} .mcap files, expected one')
    return os.path.join(path, files[0])
