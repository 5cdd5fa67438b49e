"""The fault classes of ``rsr campaign``: what each injects, where, and how often.

A fault sits between the world and the switcher, where a real robot's faults sit: in the
battery driver (noise, spikes, stalls, spoofed full readings), the look sensor (missed
detections beyond the game's assumption), the navigator (detours, slow-downs, corner
cutting), the belief publisher (spikes, NaNs) and the switcher process itself (a restart
mid-round).  Each class injects one kind, at the rates below, on the otherwise nominal loop
(``none``), so a table row says what that kind does to the guarantees.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rsr_ros.errors import UsageError

#: Battery noise: standard deviation of a reading (percent).
NOISE_STD = 0.3
#: P(a reading is a spike), and the spike's size range (percent, up or down).
SPIKE_RATE, SPIKE_SIZE = 0.01, (20.0, 50.0)
#: P(the battery driver stalls) per reading, and how long it stays silent (s).
STALL_RATE, STALL_SECONDS = 0.002, (20.0, 120.0)
#: P(a reading is a spoofed 100 %) per reading.
SPOOF_RATE = 0.002
#: Miss probability of a look under the ``missed_detection`` fault (the game assumes ≤ k).
HEAVY_MISS = 0.5
#: P(a trip detours over a neighbouring waypoint), P(a trip is slowed) and by how much.
DETOUR_RATE, SLOW_RATE, SLOW_FACTOR = 0.25, 0.25, (0.25, 0.6)
#: Metres a corner-cutting navigator shortcuts each corner of the waypoint route by.
CORNER_CUT = 0.3
#: The nominal navigator's speed per trip, relative to nav_speed (the pybullet robot drives
#: 0.92–1.06 × the floor plan's travel times, docs/sim.md).
NOMINAL_SPEED = (0.92, 1.06)
#: P(a belief message is a spike e_j), P(it carries NaNs).
BELIEF_SPIKE_RATE = BELIEF_NAN_RATE = 0.05
#: P(the switcher restarts during a round).
RESTART_RATE = 0.3


@dataclass(frozen=True)
class FaultClass:
    """One row of the campaign: a name and what it injects."""

    name: str
    what: str


CLASSES = {c.name: c for c in (
    FaultClass('none', 'nominal loop: misses at the game rate, no injected faults'),
    FaultClass('battery_noise', f'Gaussian reading noise, σ = {NOISE_STD:g} %'),
    FaultClass('battery_spike', f'{SPIKE_RATE:.0%} of readings off by ±{SPIKE_SIZE[0]:g}–'
                                f'{SPIKE_SIZE[1]:g} %'),
    FaultClass('battery_stall', f'driver silent for {STALL_SECONDS[0]:g}–{STALL_SECONDS[1]:g} '
                                f's (P {STALL_RATE:g} per reading)'),
    FaultClass('battery_spoof', f'spoofed 100 % readings (P {SPOOF_RATE:g} per reading)'),
    FaultClass('missed_detection', f"looks miss w.p. {HEAVY_MISS:g}, beyond the game's "
                                   f'max_misses'),
    FaultClass('nav_detour', f'{DETOUR_RATE:.0%} of trips detour over a neighbour waypoint'),
    FaultClass('nav_slow', f'{SLOW_RATE:.0%} of trips at {SLOW_FACTOR[0]:g}–'
                           f'{SLOW_FACTOR[1]:g} × speed'),
    FaultClass('nav_corner', f'every corner of a route cut by {CORNER_CUT:g} m'),
    FaultClass('belief_spike', f'{BELIEF_SPIKE_RATE:.0%} of beliefs replaced by a one-hot p'),
    FaultClass('belief_nan', f'{BELIEF_NAN_RATE:.0%} of beliefs carry NaN'),
    FaultClass('restart', f'the switcher restarts mid-round ({RESTART_RATE:.0%} of rounds); '
                          f'it restores its state from the measurements'),
)}


def parse(text: str | None) -> list[str]:
    """``--faults`` (comma-separated class names, or ``all``) as a list of class names."""
    if not text or text.strip() == 'all':
        return list(CLASSES)
    names = [t.strip() for t in text.split(',') if t.strip()]
    unknown = [n for n in names if n not in CLASSES]
    if unknown or not names:
        raise UsageError(f'--faults: unknown fault class {unknown[0] if unknown else text!r} '
                         f'(known: {", ".join(CLASSES)}, or all)')
    return list(dict.fromkeys(names))


class Injector:
    """The faults of one class, drawn from one generator (a seed fixes the campaign)."""

    def __init__(self, name: str, rng: np.random.Generator, labels):
        self.name, self.rng, self.labels = name, rng, tuple(labels)
        self.stalled_until = -1.0
        self.injected = 0           # faults injected (readings, trips, beliefs, restarts)

    # -- battery driver --------------------------------------------------------------------
    def reading(self, true_percent: float, t: float) -> float | None:
        """What the battery driver publishes for the true level (None: nothing)."""
        r, name = self.rng, self.name
        if name == 'battery_stall':
            if t < self.stalled_until:
                return None
            if r.random() < STALL_RATE:
                self.injected += 1
                self.stalled_until = t + r.uniform(*STALL_SECONDS)
                return None
        value = float(true_percent)
        if name == 'battery_noise':
            self.injected += 1
            value += r.normal(0.0, NOISE_STD)
        elif name == 'battery_spike' and r.random() < SPIKE_RATE:
            self.injected += 1
            value += r.choice((-1.0, 1.0)) * r.uniform(*SPIKE_SIZE)
        elif name == 'battery_spoof' and r.random() < SPOOF_RATE:
            self.injected += 1
            value = 100.0
        return float(min(max(value, 0.0), 100.0))

    # -- navigator -------------------------------------------------------------------------
    def speed_factor(self, replan: bool = False) -> float:
        """The trip's speed relative to nav_speed (a replan is never slowed)."""
        f = self.rng.uniform(*NOMINAL_SPEED)
        if self.name == 'nav_slow' and not replan and self.rng.random() < SLOW_RATE:
            self.injected += 1
            f *= self.rng.uniform(*SLOW_FACTOR)
        return float(f)

    def route(self, fp, nodes: list[int], replan: bool = False) -> list:
        """The points the navigator drives for the waypoint route ``nodes``; a ``replan``
        (the goal re-sent after a breach) never detours: a fault is one plan's, and a
        replan from the pose drops it, as Nav2's does."""
        pts = [np.asarray(fp.positions[n], float) for n in nodes]
        if self.name == 'nav_detour' and not replan and self.rng.random() < DETOUR_RATE:
            off = [(k, w) for k, n in enumerate(nodes[:-1]) for w in fp.neighbours(n)
                   if w not in nodes]
            if off:
                self.injected += 1
                k, w = off[int(self.rng.integers(len(off)))]
                pts = pts[:k + 1] + [np.asarray(fp.positions[w], float), pts[k]] + pts[k + 1:]
        elif self.name == 'nav_corner' and len(pts) > 2:
            self.injected += 1
            pts = _cut_corners(pts, CORNER_CUT)
        return pts

    # -- looks, beliefs, the switcher process ------------------------------------------------
    def miss_rate(self, nominal: float) -> float:
        return HEAVY_MISS if self.name == 'missed_detection' else nominal

    def belief(self, p) -> list[float]:
        """The belief message for the filter's p."""
        r = self.rng
        if self.name == 'belief_spike' and r.random() < BELIEF_SPIKE_RATE:
            self.injected += 1
            return np.eye(len(p))[int(r.integers(len(p)))].tolist()
        if self.name == 'belief_nan' and r.random() < BELIEF_NAN_RATE:
            self.injected += 1
            q = [float(v) for v in p]
            q[int(r.integers(len(q)))] = float('nan')
            return q
        return [float(v) for v in p]

    def restart_in(self, expected: float) -> float | None:
        """Seconds into a round at which the switcher restarts (None: it does not)."""
        if self.name == 'restart' and self.rng.random() < RESTART_RATE:
            self.injected += 1
            return float(self.rng.uniform(0.0, expected))
        return None


def _cut_corners(pts: list, cut: float) -> list:
    """Replace each interior corner by the chord between the points ``cut`` m before and
    after it (at most half of each segment): a navigator that smooths its path."""
    out = [pts[0]]
    for a, b, c in zip(pts, pts[1:], pts[2:]):
        u, v = a - b, c - b
        lu, lv = float(np.hypot(*u)), float(np.hypot(*v))
        if lu == 0 or lv == 0:
            out.append(b)
            continue
        out.append(b + u / lu * min(cut, 0.5 * lu))
        out.append(b + v / lv * min(cut, 0.5 * lv))
    out.append(pts[-1])
    return out
