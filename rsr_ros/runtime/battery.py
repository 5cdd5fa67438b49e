"""Battery readings that cannot lie alone: expiry, physics consistency, docked certification.

The game's battery is an abstraction (paper §V-A: levels of ``resolution`` percent, real ≥
game); the runtime maps readings onto it, so one bad reading must not move the game.  The
:class:`BatteryGate` keeps the readings it accepted and answers two questions:

* ``measured(now)`` — the latest accepted reading younger than ``timeout`` s (else None):
  what the abstraction monitor compares with the game.
* ``certified_level(now)`` — the level a ``charge`` step may claim: the lowest level of the
  last :data:`CONFIRMATIONS` accepted readings, all received while docked and all fresh,
  each no higher than the physics ceiling the receiver saw (below).  A single reading (a
  spoof, a stalled driver's last message) never certifies a charge.

Time is the **receiver's**: ``received`` (the node's clock: /clock sim time in simulation)
and, for intervals, ``clock`` (a steady clock on a robot, default ``received``).  The
reading's header stamp is only checked against it: a stamp more than ``stamp_tolerance``
s ahead of the receiver's clock is rejected (a sender's stamps prove nothing, issue 19).

A reading is rejected (with the reason) when it rises above the last accepted one by more
than the physics allows: more than ``charge_per_second`` × Δt while docked, any rise beyond
:data:`NOISE_TOL` while not docked.  A fall is always accepted: a lower reading can only make
the runtime more careful (the monitor then re-anchors, :mod:`rsr_ros.runtime.monitor`).  A
fall faster than the robot can drain (``drain_rate`` × Δt + :data:`NOISE_TOL`) may be a
spike, so for ``timeout`` s the reading before it stays a second reference away from the
dock: a reading back at or below it is not a "rise" (else one spike down would make every
true reading after it a rise, and the robot would have no fresh reading until it docks).
The reference is dropped once a reading uses it, or after :data:`CONFIRMATIONS` readings
confirm the fall.

The **ceiling** bounds what a run of readings can claim, however many arrive: after each
accepted reading it is min(the last ceiling + ``charge_per_second`` × the receiver's Δt
when docked, the reading + :data:`NOISE_TOL`), i.e. the lowest accepted reading plus the
noise plus the charge physics allows since, on the receiver's clock (a fall that may be a
spike lowers it only once a later reading confirms it).  Noise is allowed once, not per
reading: a burst of N readings each a little higher certifies no more than the first.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Callable

#: Default age (s, receive time) after which a reading counts as absent.
BATTERY_TIMEOUT = 2.0
#: ``BatteryState.percentage`` is a float32: 0.95 arrives as 94.99999761581421 %.  Levels
#: and the ``full_reading`` threshold are compared with this slack (percent); float32 is
#: exact to ~6e-6 % on 0..100 %, so the slack never lifts a reading by a real level.
READING_TOL = 1e-3
#: A rise of at most this much (percent) is sensor noise or the last sample before the
#: charger connected, not charge: accepted anywhere, never certifying more than it shows.
NOISE_TOL = 0.5
#: A reading may exceed the capacity by this much (percent) before it is rejected.
BATTERY_SLACK = 1.0
#: Accepted docked readings that must agree before a charge is certified.
CONFIRMATIONS = 2
#: The fastest drain (percent/s) the battery gate believes without confirmation: this factor
#: × the drain of driving at nav_speed (a robot may drive faster, a motor may stall).
DRAIN_RATE_MARGIN = 2.0
#: Default seconds a reading's header stamp may be ahead of the receiver's clock (clock
#: skew, /clock delivered after the reading it stamps); beyond it the reading is rejected.
STAMP_TOLERANCE = 1.0


@dataclass(frozen=True)
class Reading:
    """One accepted reading: raw percent, percent of capacity after ``full_reading``, its
    header stamp (None: unstamped), the receive time, the receiver's interval clock, docked
    or not, and the ceiling (percent) the physics allowed when it arrived."""

    raw: float
    percent: float
    stamp: float | None
    received: float
    clock: float
    docked: bool
    ceiling: float


class BatteryGate:
    """Accepts or rejects battery readings; certifies charge only by consistent docked ones.

    ``level_of(percent)`` maps a percent of capacity to the game's level (the domain's
    ``battery_level``); the gate adds :data:`READING_TOL` before it.  ``full_reading``
    (percent, default the capacity): a robot whose battery never reports more than this
    when full; readings at or above it count as the full capacity.
    """

    def __init__(self, capacity: float, charge_per_second: float,
                 level_of: Callable[[float], int], *, timeout: float = BATTERY_TIMEOUT,
                 full_reading: float | None = None, noise: float = NOISE_TOL,
                 drain_rate: float = math.inf, stamp_tolerance: float = STAMP_TOLERANCE):
        self.capacity = float(capacity)
        self.charge_per_second = float(charge_per_second)
        self.level_of = level_of
        self.timeout = float(timeout)
        self.full_reading = self.capacity if full_reading is None else float(full_reading)
        self.noise = float(noise)
        self.drain_rate = float(drain_rate)     # percent/s the robot can drain at most
        self.stamp_tolerance = float(stamp_tolerance)
        self.history: deque[Reading] = deque(maxlen=CONFIRMATIONS)
        self._before_drop: Reading | None = None    # the last reading before a fast fall
        self._after_drop = 0                         # readings accepted since that fall
        self.accepted = 0
        self.rejected = 0
        self.last_rejection: tuple[float, str] | None = None    # (receive time, reason)
        self._expiry_warned = False     # the last accepted reading's expiry was announced

    @classmethod
    def for_domain(cls, domain, *, timeout: float = BATTERY_TIMEOUT,
                   full_reading: float | None = None) -> 'BatteryGate':
        """The gate of a service-robot domain's battery (its levels, charge and drain)."""
        bat = domain.battery
        return cls(float(bat.capacity), bat.charge_per_second, domain.battery_level,
                   timeout=timeout, full_reading=full_reading,
                   drain_rate=DRAIN_RATE_MARGIN * bat.drain(domain.nav_speed))

    @property
    def last(self) -> Reading | None:
        """The last accepted reading (fresh or not)."""
        return self.history[-1] if self.history else None

    def normalise(self, raw: float) -> float:
        """Percent of capacity: a reading at ``full_reading`` (within READING_TOL) is full."""
        if raw >= self.full_reading - READING_TOL:
            return self.capacity
        return min(raw, self.capacity)

    def level(self, percent: float) -> int:
        """The game level of a percent of capacity, float32 rounding forgiven."""
        return int(self.level_of(percent + READING_TOL))

    def offer(self, raw, received: float, stamp: float | None = None,
              docked: bool = False, clock: float | None = None) -> str | None:
        """Consider one reading received at ``received`` (the receiver's clock); ``stamp``:
        its header stamp; ``clock``: the receiver's steady clock for intervals (default
        ``received``).  Return why it is rejected, or None when accepted."""
        try:
            raw = float(raw)
        except (TypeError, ValueError):
            return self._reject(received, f'battery {raw!r} is not a number')
        if not math.isfinite(raw) or not 0.0 <= raw <= self.capacity + BATTERY_SLACK:
            return self._reject(received, f'battery {raw} % is not in 0..{self.capacity:g} %')
        why = self._stamp_problem(stamp, received)
        if why is not None:
            return self._reject(received, why)
        t = float(received) if clock is None or not math.isfinite(clock) else float(clock)
        last = self.last
        fast_fall = False
        if last is not None:
            why = self._rise(raw, t, last, docked)
            if why is not None and not self._back(raw, t, docked):
                return self._reject(received, why)
            fast_fall = self._track_drop(raw, t, last, why is not None)
        percent = self.normalise(raw)
        ceiling = self._ceiling(percent, t, docked, fast_fall)
        if not docked:
            self.history.clear()        # a docked certification needs an unbroken run
        self.history.append(Reading(raw, percent, stamp, float(received), t, bool(docked),
                                    ceiling))
        self.accepted += 1
        self._expiry_warned = False
        return None

    def _stamp_problem(self, stamp: float | None, received: float) -> str | None:
        """Why a header stamp cannot be this reading's (not a time, ahead of the receiver's
        clock by more than ``stamp_tolerance``), or None."""
        if stamp is None:
            return None
        if not math.isfinite(stamp) or stamp < 0.0:
            return f'battery stamp {stamp!r} s is not a time'
        ahead = stamp - float(received)
        if ahead > self.stamp_tolerance:
            return (f"battery stamp {stamp:.3f} s is {ahead:.2f} s ahead of the receiver's "
                    f'clock {float(received):.3f} s (stamp_tolerance {self.stamp_tolerance:g} s)')
        return None

    def _ceiling(self, percent: float, t: float, docked: bool, fast_fall: bool) -> float:
        """The physics ceiling after a reading at receiver time t (module docstring)."""
        last = self.last
        if last is None:
            return percent + self.noise
        grown = last.ceiling + (self.charge_per_second * max(t - last.clock, 0.0)
                                if docked else 0.0)
        return grown if fast_fall else min(grown, percent + self.noise)

    def _rise(self, raw: float, t: float, ref: Reading, docked: bool) -> str | None:
        """Why ``raw`` at t rises above ``ref`` more than the physics allows, or None."""
        rise = raw - ref.raw
        if rise > self.noise and not docked:
            return (f'battery {raw:.2f} % rose {rise:.2f} % above the last accepted '
                    f'{ref.raw:.2f} % while not docked')
        dt = t - ref.clock
        if rise > self.charge_per_second * max(dt, 0.0) + self.noise:
            return (f"battery {raw:.2f} % rose {rise:.2f} % in {dt:.2f} s (receiver's "
                    f'clock): more than charge_per_second {self.charge_per_second:g} %/s '
                    f'allows')
        return None

    def _back(self, raw: float, t: float, docked: bool) -> bool:
        """Away from the dock and soon after a fast fall, ``raw`` is back at or below the
        reading before it (within the noise): the fall was a spike.  Docked, a rise is only
        ever judged by the charge rate from the last reading (a spoof must not pass)."""
        ref = self._before_drop
        return (ref is not None and not docked and t - ref.clock <= self.timeout
                and raw - ref.raw <= self.noise)

    def _track_drop(self, raw: float, t: float, last: Reading, used_before: bool) -> bool:
        """Keep (or drop) the reference from before a fall faster than the drain rate;
        True when ``raw`` is such a fall (a spike until a later reading confirms it)."""
        if used_before:                 # back at the level before the fall: it was a spike
            self._before_drop = None
            return False
        if last.raw - raw > self.drain_rate * max(t - last.clock, 0.0) + self.noise:
            if self._before_drop is None:
                self._before_drop = last
            self._after_drop = 0
            return True
        if self._before_drop is not None:
            self._after_drop += 1
            if self._after_drop >= CONFIRMATIONS:
                self._before_drop = None    # the fall persisted: it was real
        return False

    def _reject(self, received: float, reason: str) -> str:
        self.rejected += 1
        self.last_rejection = (float(received), reason)
        return reason

    def _fresh(self, r: Reading, now: float) -> bool:
        return self.timeout <= 0 or now - r.received <= self.timeout

    def measured(self, now: float) -> Reading | None:
        """The latest accepted reading if it is fresh, else None (expired or none yet)."""
        r = self.last
        return r if r is not None and self._fresh(r, now) else None

    def measured_level(self, now: float) -> int | None:
        """The game level of :meth:`measured`, or None."""
        r = self.measured(now)
        return None if r is None else self.level(r.percent)

    def certified_level(self, now: float) -> int | None:
        """The level a charge step may claim now: the lowest of the last CONFIRMATIONS
        accepted readings, each capped at its ceiling, all docked and fresh; None if there
        are not that many."""
        if len(self.history) < CONFIRMATIONS:
            return None
        if not all(r.docked and self._fresh(r, now) for r in self.history):
            return None
        return min(self.level(min(r.percent, r.ceiling)) for r in self.history)

    def status(self, now: float) -> tuple[str, str]:
        """('OK' | 'WARN', why) for /diagnostics: WARN without a fresh reading or after a
        rejection within the last ``timeout`` s."""
        r = self.last
        if r is None:
            return 'WARN', 'no battery reading yet'
        if not self._fresh(r, now):
            return 'WARN', (f'battery reading {now - r.received:.1f} s old (> battery_timeout '
                            f'{self.timeout:g} s): no charge certified')
        if self.last_rejection and now - self.last_rejection[0] <= max(self.timeout, 0.0):
            return 'WARN', f'rejected: {self.last_rejection[1]}'
        return 'OK', f'{r.percent:.1f} % ({self.accepted} accepted, {self.rejected} rejected)'

    def stale_for(self, now: float) -> float | None:
        """Seconds since the last accepted reading expired, None while fresh or never read."""
        r = self.last
        if r is None or self._fresh(r, now):
            return None
        return now - r.received - self.timeout

    def expiry_warning(self, now: float) -> str | None:
        """A warning, once per accepted reading, when it has expired."""
        if self.stale_for(now) is None or self._expiry_warned:
            return None
        self._expiry_warned = True
        return (f'battery reading expired ({self.timeout:g} s battery_timeout): no charge is '
                f'certified and no move checked until fresh readings arrive')
