"""The service robot's battery model (paper §V-A, Table I), discretised to game levels.

Percent of capacity drains with distance and with time driven, and charges on the dock in
steps of ``charge_step`` seconds; the game counts whole levels of ``resolution`` percent,
rounded so that it never over-reports the charge.  See docs/service_robot.md, "Battery
discretisation".
"""
from __future__ import annotations

import math

from rsr_ros.domains.config import nonnegative, optional_nonnegative, positive
from rsr_ros.errors import ConfigError

#: Slack for float rounding in ceil/floor of battery levels (levels, not percent).
LEVEL_TOL = 1e-9


class Battery:
    """The config's battery model, discretised to levels of ``resolution`` percent."""

    def __init__(self, cfg: dict, nav_speed: float, where: str = 'battery'):
        """Read and validate ``cfg`` (the config's ``battery`` mapping)."""
        self.capacity = positive(cfg, 'capacity', where)                  # percent
        self.drain_per_metre = nonnegative(cfg, 'drain_per_metre', where)  # percent / m
        self.drain_per_second = nonnegative(cfg, 'drain_per_second', where)
        self.charge_per_second = positive(cfg, 'charge_per_second', where)
        self.resolution = positive(cfg, 'resolution', where)
        self.charge_step = positive(cfg, 'charge_step', where)            # s
        # optional: 0 keeps the paper's model (Table I)
        self.reserve = optional_nonnegative(cfg, 'reserve', where)
        self.idle_drain = optional_nonnegative(cfg, 'idle_drain', where)
        self.nav_speed = nav_speed
        levels = self.capacity / self.resolution
        if abs(levels - round(levels)) > LEVEL_TOL * max(1.0, levels):
            raise ConfigError(f'config key {where}.resolution {self.resolution} must divide '
                              f'capacity {self.capacity}')
        self.B = int(round(levels))
        #: The game's empty level: a move may not end at or below it (G(battery > reserve)).
        self.empty = math.ceil(self.reserve / self.resolution - LEVEL_TOL)
        if self.empty >= self.B - 1:
            raise ConfigError(f'config key {where}.reserve {self.reserve} % leaves no usable '
                              f'battery of {self.capacity} %')
        # A charging step gains charge_per_second minus the electronics' idle drain.
        self.charge_levels = math.floor(self.charge_step
                                        * (self.charge_per_second - self.idle_drain)
                                        / self.resolution + LEVEL_TOL)
        if self.charge_levels < 1:
            raise ConfigError(f'config key {where}.charge_step {self.charge_step} s charges less '
                              f'than one level of {self.resolution} %')

    def drain(self, d: float) -> float:
        """Percent that driving d metres at nav_speed takes (distance and electronics)."""
        return d * self.drain_per_metre + d / self.nav_speed * self.drain_per_second

    def edge_levels(self, d: float) -> int:
        """Levels an edge of d metres costs: rounded up, so the game never over-reports."""
        return max(1, math.ceil(self.drain(d) / self.resolution - LEVEL_TOL)) if d > 0 else 0

    def level(self, percent: float) -> int:
        """The game level of a real reading: floor, so the game is conservative (0..B)."""
        lv = math.floor(float(percent) / self.resolution + LEVEL_TOL)
        return int(min(max(lv, 0), self.B))
