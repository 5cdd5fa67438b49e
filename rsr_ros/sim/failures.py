"""Injected navigation failures: per goal, a seeded draw of abort, detour, stall or none.

Each goal draws exactly three uniforms (kind, where along the plan, which detour point),
whatever the outcome, so a seed fixes every failure of a run and changing one probability
does not shift the draws of later goals.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rsr_ros.errors import ConfigError

KINDS = ('abort', 'detour', 'stall')
#: A failure happens between these fractions of the planned path length.
EARLIEST, LATEST = 0.2, 0.8


@dataclass(frozen=True)
class FailureRates:
    """Probabilities per goal of each injected failure, and how long a stall lasts (s)."""

    abort: float = 0.0
    detour: float = 0.0
    stall: float = 0.0
    stall_duration: float = 5.0

    def validate(self) -> 'FailureRates':
        for name in KINDS:
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f'fail_{name} must be a probability in [0, 1], got {value!r}')
        if self.abort + self.detour + self.stall > 1.0 + 1e-12:
            raise ConfigError('fail_abort + fail_detour + fail_stall must be <= 1, got '
                              f'{self.abort + self.detour + self.stall!r}')
        if not 0.0 <= self.stall_duration < float('inf'):
            raise ConfigError(f'stall_duration must be >= 0 s, got {self.stall_duration!r}')
        return self

    @property
    def enabled(self) -> bool:
        return self.abort + self.detour + self.stall > 0.0


@dataclass(frozen=True)
class Failure:
    """What happens on the way to one goal: ``kind`` ('none' or one of KINDS) once the
    robot has covered fraction ``at`` of the plan; ``pick`` in [0, 1) chooses a detour."""

    kind: str
    at: float
    pick: float


def draw(rates: FailureRates, rng: np.random.Generator) -> Failure:
    """One goal's failure (three draws, always)."""
    u, at, pick = rng.random(3)
    kind = 'none'
    edge = 0.0
    for name in KINDS:
        edge += getattr(rates, name)
        if u < edge:
            kind = name
            break
    return Failure(kind, EARLIEST + (LATEST - EARLIEST) * float(at), float(pick))
