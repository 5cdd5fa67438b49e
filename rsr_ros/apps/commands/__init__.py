"""Subcommands of ``rsr``: one module each, with ``register(subparsers)``."""
import os

from rsr_ros.errors import UsageError


def check_output(path: str, option: str = '--out', create_parents: bool = False) -> str:
    """``path`` if a file can be written there, else a UsageError naming ``option``.

    Checked before the work that produces the file (synthesis takes minutes): the parent
    folder must exist (or, with ``create_parents``, its nearest existing ancestor must be a
    writable folder) and ``path`` must not be a folder.
    """
    if not path:
        raise UsageError(f'{option}: empty path')
    if os.path.isdir(path):
        raise UsageError(f'{option} {path}: is a directory')
    parent = os.path.dirname(os.path.abspath(path))
    if not create_parents and not os.path.isdir(parent):
        raise UsageError(f'{option} {path}: no such directory {parent}')
    ancestor = parent
    while not os.path.exists(ancestor):
        ancestor = os.path.dirname(ancestor)
    if not os.path.isdir(ancestor):
        raise UsageError(f'{option} {path}: {ancestor} is a file, not a directory')
    if not os.access(ancestor, os.W_OK):
        raise UsageError(f'{option} {path}: {ancestor} is not writable')
    return path


def add_domain_args(p, bundle: bool = False) -> None:
    """The arguments that select a domain (and, with ``bundle``, its strategy bundle)."""
    p.add_argument('--domain', default='service_robot', help='service_robot or uam')
    p.add_argument('--config', help='domain config YAML (default: the packaged one)')
    if bundle:
        p.add_argument('--bundle', help='bundle path (default strategies/<domain>/bundle.json)')
