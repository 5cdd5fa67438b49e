"""The belief input of the mission runtime: what p θ/τ may use, and when it expires.

A belief is accepted only as a distribution over exactly the bundle's candidate rooms (a
{room: prob} dict, or values with or without their labels; stored in the bundle's room
order).  It counts as absent once older than ``timeout`` s: τ then has no region and θ
keeps the active strategy (paper §IV-B).
"""
from __future__ import annotations

import numpy as np

from rsr_ros.core.simplex import validate_distribution
from rsr_ros.errors import UsageError

#: Default age (s) after which a belief counts as absent (0 = beliefs never expire).
BELIEF_TIMEOUT = 10.0


class BeliefGate:
    """Accepts or rejects beliefs over ``labels``; ``p`` is the last accepted one (or
    None), taken at ``stamp`` (s)."""

    def __init__(self, labels, timeout: float = BELIEF_TIMEOUT):
        self.labels = tuple(labels)
        self.timeout = float(timeout)
        self.p: np.ndarray | None = None
        self.stamp: float | None = None
        self._stale_noticed = False

    def offer(self, p, now: float, labels=None) -> tuple[str | None, str | None]:
        """Consider a belief received at ``now``: (why it is rejected or None, a notice
        when it is the first one or one back after expiring)."""
        if isinstance(p, dict):
            labels, p = list(p.keys()), list(p.values())
        try:
            values = np.asarray(p, dtype=float)
        except (TypeError, ValueError):
            return f'belief {str(p)[:60]} is not a vector of numbers', None
        if labels is not None:
            labels = [str(x) for x in labels]
            if sorted(labels) != sorted(self.labels) or len(labels) != values.size:
                return (f'belief labels {labels} do not match the '
                        f"bundle's rooms {list(self.labels)}"), None
            if values.ndim != 1:
                return f'belief {str(p)[:60]} is not a flat vector', None
            values = values[[labels.index(r) for r in self.labels]]
        try:
            values = validate_distribution(values, len(self.labels), 'belief')
        except UsageError as exc:
            return str(exc), None
        notice = None
        if self.p is None:
            notice = f'first belief p = {_fmt(values, self.labels)}'
        elif self.current(now) is None:
            notice = f'belief back: p = {_fmt(values, self.labels)}'
        self.p, self.stamp = values, now
        self._stale_noticed = False
        return None, notice

    def current(self, now: float) -> np.ndarray | None:
        """The belief θ/τ use at ``now``: None if there is none or it has expired."""
        if self.p is None:
            return None
        if self.timeout > 0 and now - self.stamp > self.timeout:
            return None
        return self.p

    def expired(self, now: float, active: int) -> str | None:
        """A notice, once, when the belief has just expired (θ keeps ρ ``active``)."""
        if self.p is None or self.current(now) is not None or self._stale_noticed:
            return None
        self._stale_noticed = True
        return (f'belief is {now - self.stamp:.1f} s old (> belief_timeout '
                f'{self.timeout:g} s): treated as absent, keeping ρ{active + 1}')


def _fmt(values, labels) -> str:
    return ', '.join(f'{r}={v:.3f}' for r, v in zip(labels, values))
