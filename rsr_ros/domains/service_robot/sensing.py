"""The service robot's sensing model: a look may miss a present human, a bounded number of
times (docs/service_robot.md, "Sensing misses"; the robust config).

Perfect sensing (the paper's model, Table I and Fig. 3) is the empty ``sensing`` mapping.
The game counts the not-seen looks per candidate room, and the reveal probabilities of
``ServiceRobot.env_probabilities`` come from :meth:`Sensing.p_here`.
"""
from __future__ import annotations

import numpy as np

from rsr_ros.domains.config import optional_nonnegative
from rsr_ros.errors import ConfigError


class Sensing:
    """The look model: a look misses a present human with probability ``missed_detection``.

    Environment assumption (docs/service_robot.md, "Sensing misses"): at most
    ``max_misses`` = k misses per room and round, so the (k+1)-th look into the human's
    room sees them.  Misses are i.i.d. otherwise (a truncated geometric), which makes the
    per-room counts of not-seen looks an exact sufficient statistic of the search.
    """

    def __init__(self, cfg: dict, where: str = 'sensing'):
        """Read ``cfg`` (the config's optional ``sensing`` mapping; empty = perfect)."""
        self.missed = optional_nonnegative(cfg, 'missed_detection', where)
        k = cfg.get('max_misses', 0)
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise ConfigError(f'config key {where}.max_misses must be an integer >= 0, '
                              f'got {k!r}')
        if not self.missed < 1:
            raise ConfigError(f'config key {where}.missed_detection must be < 1, '
                              f'got {self.missed}')
        if self.missed > 0 and k < 1:
            raise ConfigError(f'config key {where}.max_misses must be >= 1 when '
                              f'missed_detection is {self.missed} > 0')
        #: k: misses allowed per room and round (0: perfect sensing, the paper's model).
        self.max_misses = k if self.missed > 0 else 0

    def assumption_text(self) -> str:
        """The miss assumption in words ('' for perfect sensing)."""
        if not self.max_misses:
            return ''
        return (f', a look misses a present human w.p. {self.missed:g}, at most '
                f'{self.max_misses} times per room and round')

    def see(self, misses: int) -> float:
        """P(seen | human present) at a look after ``misses`` earlier misses there."""
        return 1.0 if misses >= self.max_misses else 1.0 - self.missed

    def likelihood(self, misses: int) -> float:
        """P(``misses`` not-seen looks | human present): m^n for n ≤ k, 0 beyond."""
        return self.missed ** misses if misses <= self.max_misses else 0.0

    def p_here(self, q: np.ndarray, misses: tuple, r: int) -> float:
        """P(the look into candidate r sees the human | prior q, per-room miss counts).

        The Bayes posterior of room r given the not-seen looks so far (rooms whose count
        exceeds the bound are impossible; the last possible room is certain), times the
        chance this look sees a present human."""
        lik = np.array([self.likelihood(c) for c in misses])
        U = np.flatnonzero(lik > 0)
        w = q * lik
        mass = w[U].sum()
        post = w[r] / mass if mass > 0 else lik[r] / lik[U].sum()
        if len(U) == 1:
            post = 1.0
        return post * self.see(misses[r])
