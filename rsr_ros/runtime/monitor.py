"""The abstraction monitor: at every completed move, is the robot still where the game says?

The guarantees of the strategies are theorems about the game (paper §II, §IV); they hold on
the robot while the measured state refines the game state: battery ≥ the game's level of g'
(the game is conservative, real ≥ game), the move g → g' completed in about the game's
edge time, along the edge.  The monitor checks exactly that and reports a :class:`Breach`:

* ``battery``: at a completed move, the measured battery is more than ``tolerance`` percent
  below the game's level of g' (``tolerance`` < one level, so a game level ≥ 1 still means a
  real battery > 0 within the tolerance); and during a move, when the measured battery minus
  what the rest of the move takes is below the goal's level (a detour, an unmodelled drain:
  caught while the robot can still turn back, not on arrival);
* ``progress``: a move not completed within ``factor`` × the game's time for it + ``slack``
  s (the runtime passes its wait limits, ``WAIT_FACTOR`` and ``WAIT_SLACK``);
* ``path``: the robot is farther than ``path_tolerance`` m from the floor-plan path of its
  move (the waypoints from where it started to its goal);
* ``stuck``: the active strategy has no action at g (g outside its winning region).

It counts every breach and runs *episodes*: a breach of a kind opens an episode (one
warning); further breaches of that kind in the open episode are counted, not re-announced;
the episode closes when a check of that kind passes.  What the runtime does on a breach
(re-anchor, recovery switch, safety alarm) is :mod:`rsr_ros.runtime.anchoring`'s business.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
import math

import numpy as np

#: Percent the measured battery may be below the game's level of g' at a completed move
#: (float32 readings, an arrival counted ``arrival_tolerance`` early).  Below one level.
BREACH_TOLERANCE = 0.5
#: A move is late after PROGRESS_FACTOR × the game's time for it + PROGRESS_SLACK s.
PROGRESS_FACTOR = 1.5
PROGRESS_SLACK = 10.0
#: Metres the robot may be from the floor-plan path of its move (navigator detours).
PATH_TOLERANCE = 1.0
#: The counters the runtime exposes (``MissionRuntime.counts``, summary.json, /diagnostics).
COUNTERS = ('breaches', 'battery_breaches', 'progress_breaches', 'path_breaches',
            'stuck_breaches', 'reanchors', 'recovery_switches', 'alarms', 'recoveries',
            'restores', 'rejected_readings')


@dataclass(frozen=True)
class Breach:
    """One detected breach of the abstraction: its kind, when, where, why."""

    kind: str           # 'battery', 'progress', 'path' or 'stuck'
    time: float
    state: str          # the game state's name
    reason: str
    new_episode: bool   # the first breach of this kind since its last passing check


@dataclass
class _Move:
    start: float
    path: np.ndarray        # [K, 2] waypoint positions, start to goal
    expected: float
    late: bool = False
    off: bool = False
    points: list = field(default_factory=list)     # path as [x, y] floats (every pose's check)


def path_distance(p, path) -> float:
    """Distance (m) from point p to a polyline of waypoints ([K, 2], K >= 1)."""
    return distance_to(float(p[0]), float(p[1]),
                       np.asarray(path, dtype=float).reshape(-1, 2).tolist())


def distance_to(px: float, py: float, pts: list) -> float:
    """:func:`path_distance` from (px, py) to ``pts``, a polyline as [x, y] floats."""
    if len(pts) == 1:
        return math.hypot(px - pts[0][0], py - pts[0][1])
    return min(_segment(px, py, a, b) for a, b in zip(pts[:-1], pts[1:]))


def remaining_distance(p, path) -> float:
    """Metres still to drive from point p along a polyline of waypoints to its end: onto
    the nearest point of some segment, then along the path (the shortest such way)."""
    return remaining_along(float(p[0]), float(p[1]),
                           np.asarray(path, dtype=float).reshape(-1, 2).tolist())


def remaining_along(px: float, py: float, pts: list) -> float:
    """:func:`remaining_distance` from (px, py) along ``pts``, the polyline as a list of
    [x, y] floats (a caller that checks every pose against one path converts it once)."""
    best, after = math.hypot(px - pts[-1][0], py - pts[-1][1]), 0.0     # K = 1: to it
    for k in range(len(pts) - 2, -1, -1):       # segment k = pts[k] → pts[k + 1]
        (ax, ay), (bx, by) = pts[k], pts[k + 1]
        dx, dy = bx - ax, by - ay
        den = dx * dx + dy * dy
        t = 0.0 if den == 0 else min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / den))
        qx, qy = ax + t * dx, ay + t * dy
        way = math.hypot(px - qx, py - qy) + math.hypot(bx - qx, by - qy) + after
        best = way if k == len(pts) - 2 else min(best, way)
        after += math.sqrt(den)
    return best


def segment_distance(p, a, b) -> float:
    """Distance (m) from point p to the segment a–b."""
    return _segment(float(p[0]), float(p[1]), [float(v) for v in a], [float(v) for v in b])


def _segment(px: float, py: float, a, b) -> float:
    # plain floats: the monitor checks every pose, and numpy's per-call cost dominates here
    (ax, ay), (bx, by) = a, b
    dx, dy = bx - ax, by - ay
    den = dx * dx + dy * dy
    t = 0.0 if den == 0 else min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / den))
    return math.hypot(px - (ax + t * dx), py - (ay + t * dy))


class AbstractionMonitor:
    """Checks completed moves, move progress and path against the game; counts breaches."""

    def __init__(self, *, tolerance: float = BREACH_TOLERANCE,
                 factor: float = PROGRESS_FACTOR, slack: float = PROGRESS_SLACK,
                 path_tolerance: float = PATH_TOLERANCE):
        self.tolerance, self.factor, self.slack = float(tolerance), float(factor), float(slack)
        self.path_tolerance = float(path_tolerance)
        self.counts: Counter[str] = Counter(dict.fromkeys(COUNTERS, 0))
        self.open: dict[str, Breach] = {}       # kind -> the breach that opened its episode
        self.last: Breach | None = None
        self.move: _Move | None = None

    def _breach(self, kind: str, time: float, state: str, reason: str) -> Breach:
        b = Breach(kind, float(time), state, reason, kind not in self.open)
        if b.new_episode:
            self.open[kind] = b
        self.counts['breaches'] += 1
        self.counts[f'{kind}_breaches'] += 1
        self.last = b
        return b

    def _pass(self, kind: str) -> None:
        self.open.pop(kind, None)

    # -- checks ----------------------------------------------------------------------------
    def arrival(self, time: float, state: str, game_percent: float,
                measured_percent: float | None) -> Breach | None:
        """A move completed into a state whose game battery is ``game_percent``."""
        self.move = None
        self._pass('progress')
        self._pass('path')
        if measured_percent is None:
            return None             # no fresh reading: nothing to compare (see the gate)
        if measured_percent < game_percent - self.tolerance:
            return self._breach('battery', time, state, (
                f"measured battery {measured_percent:.2f} % is below the game's "
                f'{game_percent:g} % at {state} (tolerance {self.tolerance:g} %)'))
        self._pass('battery')
        return None

    def projected(self, time: float, state: str, goal_percent: float,
                  measured_percent: float, remaining: float) -> Breach | None:
        """Mid-move: will the robot arrive at or above the game's level of the goal?

        ``remaining`` is the percent the rest of the move takes at the game's rates; a
        detour or a drain the game does not model shows here before the arrival does.
        """
        if measured_percent - remaining < goal_percent - self.tolerance:
            return self._breach('battery', time, state, (
                f'measured battery {measured_percent:.2f} % minus the {remaining:.2f} % the '
                f"rest of the move takes is below the game's {goal_percent:g} % at the goal "
                f'({state}; tolerance {self.tolerance:g} %)'))
        return None

    def begin_move(self, time: float, path, expected: float) -> None:
        """A move along ``path`` (waypoint positions, [K, 2]) with the game's time
        ``expected`` s for it starts."""
        path = np.asarray(path, float).reshape(-1, 2)
        self.move = _Move(float(time), path, float(expected), points=path.tolist())

    def end_move(self) -> None:
        """No move is under way (charging, waiting for an observation, recovery at rest)."""
        self.move = None

    def stuck(self, time: float, state: str, reason: str) -> Breach:
        """The active strategy has no action at the state."""
        return self._breach('stuck', time, state, reason)

    def unstuck(self) -> None:
        """The runtime left a stuck state (re-anchored or recovering)."""
        self._pass('stuck')

    def progress(self, time: float, pose, state: str) -> list[Breach]:
        """Check the move under way against the clock and the pose (once per move each)."""
        m, out = self.move, []
        if m is None:
            return out
        limit = self.factor * m.expected + self.slack
        if not m.late and time - m.start > limit:
            m.late = True
            out.append(self._breach('progress', time, state, (
                f'move to ({m.path[-1][0]:.2f}, {m.path[-1][1]:.2f}) not completed after '
                f'{time - m.start:.1f} s (game edge time {m.expected:.1f} s × '
                f'{self.factor:g} + {self.slack:g} s)')))
        if pose is not None and not m.off:
            d = distance_to(float(pose[0]), float(pose[1]), m.points)
            if d > self.path_tolerance:
                m.off = True
                out.append(self._breach('path', time, state, (
                    f"robot at ({pose[0]:.2f}, {pose[1]:.2f}) is {d:.2f} m from its move's "
                    f'path (> {self.path_tolerance:g} m)')))
        return out

    def status(self) -> tuple[str, str]:
        """('OK' | 'WARN', the reason): WARN while an episode is open."""
        if not self.open:
            return 'OK', 'the measured state refines the game state'
        return 'WARN', '; '.join(b.reason for b in self.open.values())
