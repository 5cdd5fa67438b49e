"""Domains: each builds a game, a GR(1) spec and costs from its config file.

``get(name)`` returns the :class:`~rsr_ros.domains.protocol.Domain` (public API); the
registry maps names to domain modules imported on first use, so that ``rsr --help`` does
not import the domains' scipy machinery.
"""
from __future__ import annotations

import importlib

from rsr_ros.domains.protocol import Domain
from rsr_ros.errors import UsageError

#: domain name -> (module, Domain class)
REGISTRY = {
    'service_robot': ('rsr_ros.domains.service_robot', 'ServiceRobot'),
    'service_robot_robust': ('rsr_ros.domains.service_robot', 'ServiceRobotRobust'),
    'uam': ('rsr_ros.domains.uam', 'UAM'),
}

_cache: dict = {}


def names() -> list[str]:
    """The registered domain names, sorted."""
    return sorted(REGISTRY)


def get(name: str, config: str | None = None) -> Domain:
    """The domain ``name`` built from ``config`` (default: the packaged config), cached."""
    if name not in REGISTRY:
        raise UsageError(f'unknown domain {name!r} (known: {", ".join(names())})')
    key = (name, config)
    if key not in _cache:
        module, cls = REGISTRY[name]
        _cache[key] = getattr(importlib.import_module(module), cls).from_config(config)
    return _cache[key]


def key_of(domain) -> tuple | None:
    """The ``(name, config)`` that :func:`get` built ``domain`` from, or None if it did not
    (worker processes forked from this one get the same instance from the cache)."""
    return next((key for key, held in _cache.items() if held is domain), None)
