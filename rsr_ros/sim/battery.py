"""Battery model: drains with distance driven and with time, charges on the dock.

Per step of dt seconds with distance ds driven:
``level -= drain_per_metre * ds + drain_per_second * dt`` away from the dock, and
``level += charge_per_second * dt`` (net rate; the charger also powers the electronics)
while docked, i.e. within ``dock_radius`` of the dock and stopped.  The level is clamped
to [0, capacity]; reaching 0 is recorded as a mission violation (G battery > 0).
"""
from __future__ import annotations

from rsr_ros.sim.config import BatteryParams

#: The robot counts as stopped below this speed (m/s) for charging.
STOPPED_SPEED = 0.02


class Battery:
    """Battery level in percent of capacity; ``empty_at`` is the first time it hit 0."""

    def __init__(self, params: BatteryParams, level: float | None = None):
        self.params = params
        self.level = params.capacity if level is None else float(level)
        self.charging = False
        self.empty_at: float | None = None
        self.driven = 0.0       # m, total
        self.charged = 0.0      # percent, total

    @property
    def percent(self) -> float:
        return 100.0 * self.level / self.params.capacity

    @property
    def fraction(self) -> float:
        return self.level / self.params.capacity

    def update(self, dt: float, ds: float, docked: bool, now: float) -> None:
        """Advance dt seconds having driven ds metres; ``docked`` = on the dock and stopped."""
        self.driven += ds
        self.charging = docked and self.level < self.params.capacity
        if docked:
            gain = min(self.params.charge_per_second * dt, self.params.capacity - self.level)
            self.level += gain
            self.charged += gain
            return
        self.level -= self.params.drain_per_metre * ds + self.params.drain_per_second * dt
        if self.level <= 0.0:
            self.level = 0.0
            if self.empty_at is None:
                self.empty_at = now
