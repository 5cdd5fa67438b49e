"""The game-state index of a service-robot domain: what each game state decodes to, and
which state holds a given waypoint, knowledge and battery level (for re-anchoring).

Decoding 10⁵ states takes seconds, so the index is built once per domain object and shared
(a runtime restarted on the same domain, as the fault campaign's switcher restarts, reuses
it): :meth:`StateIndex.of`.
"""
from __future__ import annotations

import weakref

import numpy as np

#: The decoded fields that are not the "rest" of a state: where it is and how full.
_PLACE_FIELDS = ('node', 'node_index', 'battery_level')


class StateIndex:
    """Per state s: ``node[s]`` (waypoint index), ``level[s]`` (battery level),
    ``phase[s]``, ``searched[s]``; and the state with a given rest at a given level."""

    def __init__(self, domain):
        info = domain.decode_all()
        self._anchor: dict = {}     # (node, rest of the state) -> {level: s}
        rests: dict = {}            # the states of one rest differ in their level only:
        for s, d in enumerate(info):    # rest() once per rest, on a cheap key of its fields
            key = tuple(tuple(v.items()) if isinstance(v, dict) else v for k, v in d.items()
                        if k != 'battery_level')
            rest = rests.get(key)
            if rest is None:
                rest = rests[key] = self.rest(d, d['node_index'])
            self._anchor.setdefault(rest, {})[d['battery_level']] = s
        self.node = np.array([d['node_index'] for d in info])
        self.level = np.array([d['battery_level'] for d in info])
        self.phase = [d['phase'] for d in info]
        self.searched = [d['searched'] for d in info]

    @classmethod
    def of(cls, domain) -> 'StateIndex':
        """The index of ``domain``, built on first use."""
        index = _INDEX.get(domain)
        if index is None:
            index = _INDEX[domain] = cls(domain)
        return index

    @staticmethod
    def rest(d: dict, node: int) -> tuple:
        """A decoded state ``d`` without its battery level, placed at waypoint ``node``."""
        return (int(node),) + tuple(sorted((k, _hashable(v)) for k, v in d.items()
                                           if k not in _PLACE_FIELDS))

    def anchored(self, rest: tuple, level: int) -> int | None:
        """The state with ``rest`` at the highest level ≤ ``level`` (real ≥ game), or None."""
        levels = self._anchor.get(rest, {})
        below = [lv for lv in levels if lv <= level]
        return levels[max(below)] if below else None


#: The index of each domain object (dropped with the domain).
_INDEX: 'weakref.WeakKeyDictionary' = weakref.WeakKeyDictionary()


def _hashable(v):
    """A decoded state field as a hashable value (dicts and lists become sorted tuples)."""
    if isinstance(v, dict):
        return tuple(sorted((k, _hashable(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)):
        return tuple(_hashable(x) for x in v)
    if isinstance(v, set):
        return frozenset(v)
    return v
