"""Domains: each builds a game, a GR(1) spec and costs from its config file.

``get(name)`` returns the domain object; the registry maps names to lazily imported
factories so that ``rsr --help`` does not build games.
"""
from __future__ import annotations

import importlib

from rsr_ros.errors import UsageError

#: domain name -> (module, factory attribute)
REGISTRY = {
    'service_robot': ('rsr_ros.domains.service_robot', 'ServiceRobot'),
    'uam': ('rsr_ros.domains.uam', 'UAM'),
}

_cache: dict = {}


def names() -> list[str]:
    return sorted(REGISTRY)


def get(name: str, config: str | None = None):
    """The domain object for ``name`` (built from ``config`` or the packaged config)."""
    if name not in REGISTRY:
        raise UsageError(f'unknown domain {name!r} (known: {", ".join(names())})')
    key = (name, config)
    if key not in _cache:
        module, attr = REGISTRY[name]
        _cache[key] = getattr(importlib.import_module(module), attr).from_config(config)
    return _cache[key]
