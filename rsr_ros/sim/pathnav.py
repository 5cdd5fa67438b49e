"""Free-space navigation like Nav2: plan on the grid, follow, replan when blocked, fail on purpose.

``PlannerNavigator.set_goal(xy)`` plans with :class:`~rsr_ros.sim.planner.GridPlanner` and
follows the polyline with the turn-then-drive controller of ``navigation.follow``; the
intermediate waypoints of the floor plan play no part.  It replans when the laser sees an
obstacle on the remaining path (``observe``) or when the robot makes no progress for
``PROGRESS_TIMEOUT``, and aborts when no plan exists or ``MAX_REPLANS`` replans in a row
made no progress.  Injected failures (``failures.draw``) abort, stall or detour a goal.
"""
from __future__ import annotations

import math

import numpy as np

from rsr_ros.sim.failures import draw, Failure, FailureRates
from rsr_ros.sim.mapgrid import OccupancyMap
from rsr_ros.sim.navigation import ARRIVAL_TOLERANCE, follow
from rsr_ros.sim.planner import GridPlanner, SOFT_CLEARANCE
from rsr_ros.sim.scan import Scan

IDLE, ACTIVE, SUCCEEDED, ABORTED = 'idle', 'active', 'succeeded', 'aborted'
#: Replan when the remaining distance has not shrunk by PROGRESS_EPS (m) for this long (s).
PROGRESS_TIMEOUT, PROGRESS_EPS = 5.0, 0.05
#: Consecutive replans without progress before the goal is aborted.
MAX_REPLANS = 3
#: A detour goes via a free point at least DETOUR_MIN (m) off the plan, at most DETOUR_MAX
#: from the plan's point where the failure happens.
DETOUR_MIN, DETOUR_MAX = 0.5, 1.2
#: Laser hits farther (m) than this from every wall are obstacles (walls are on the map).
MARK_MIN = 0.10
#: A marked cell is cleared when a ray passes this far (m) beyond it.
CLEAR_MARGIN = 0.10


def polyline_length(points) -> float:
    pts = np.asarray(points, float)
    return float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0


class PlannerNavigator:
    """Goal in, (v, w) out; ``status`` is IDLE, ACTIVE, SUCCEEDED or ABORTED."""

    def __init__(self, grid: OccupancyMap, robot_radius: float, max_speed: float,
                 rates: FailureRates, rng: np.random.Generator):
        self.grid, self.max_speed, self.rates, self.rng = grid, max_speed, rates, rng
        self.planner = GridPlanner(grid, robot_radius)
        self.goal: np.ndarray | None = None
        self.points: list[np.ndarray] = []
        self.status = IDLE
        self.reason = ''
        self.failure = Failure('none', 1.0, 0.0)
        self.replans = 0
        self.total_replans = 0      # over all goals (diagnostics, tests)
        self._next = 0
        self._marked: set[tuple[int, int]] = set()

    @property
    def arrived(self) -> bool:
        """Not driving toward a goal (idle or succeeded); an aborted goal is not arrived."""
        return self.status in (IDLE, SUCCEEDED)

    def set_goal(self, goal_xy, xy, t: float) -> str:
        """Plan from xy to goal_xy; returns the new status (ABORTED when no path)."""
        self.goal = np.asarray(goal_xy, float)
        self.failure = draw(self.rates, self.rng)
        self.replans, self._triggered, self._stall_until = 0, False, -1.0
        path = self.planner.plan(xy, self.goal)
        if path is not None and self.failure.kind == 'detour':
            path = self._detour(path) or path
        return self._start(path, t, 'no path to the goal')

    def cancel(self) -> None:
        self.goal, self.points, self.status = None, [], IDLE

    def _start(self, path, t: float, reason: str) -> str:
        if path is None:
            self.points, self.status, self.reason = [], ABORTED, reason
            return self.status
        self.points, self._next, self.status, self.reason = path, 0, ACTIVE, ''
        seg = [float(np.hypot(*(b - a))) for a, b in zip(path, path[1:])] + [0.0]
        self._suffix = np.cumsum(seg[::-1])[::-1].tolist()  # vertex i → goal along the plan
        self._length = self._suffix[0]
        self._best, self._best_t = self.remaining(path[0]), t
        return self.status

    def _detour(self, path) -> list | None:
        """The plan via a free point at most DETOUR_MAX from the failure's point and at
        least DETOUR_MIN off the plan."""
        at = self._point_at(path, self.failure.at * polyline_length(path))
        c = self.grid.centres.reshape(-1, 2)
        d = np.hypot(*(c - at).T)
        ok = ((d >= DETOUR_MIN) & (d <= DETOUR_MAX)
              & (self.grid.clearance.reshape(-1) >= SOFT_CLEARANCE))
        cands = np.nonzero(ok)[0]
        samples = np.concatenate([np.linspace(u, v, 20) for u, v in zip(path, path[1:])])
        off = np.hypot(*(c[cands][:, None, :] - samples[None]).transpose(2, 0, 1)).min(axis=1)
        cands = cands[off >= DETOUR_MIN]
        if not len(cands):
            return None
        via = c[cands[int(self.failure.pick * len(cands))]]
        first, second = self.planner.plan(path[0], via), self.planner.plan(via, self.goal)
        return None if first is None or second is None else first + second[1:]

    @staticmethod
    def _point_at(path, s: float) -> np.ndarray:
        for a, b in zip(path, path[1:]):
            seg = float(np.hypot(*(b - a)))
            if s <= seg:
                return a + (b - a) * (s / seg if seg else 0.0)
            s -= seg
        return np.asarray(path[-1], float)

    def remaining(self, xy) -> float:
        """Distance (m) still to drive along the plan, 0 when not active."""
        if self.status != ACTIVE:
            return 0.0
        q = self.points[self._next]
        return math.hypot(float(xy[0]) - q[0], float(xy[1]) - q[1]) + self._suffix[self._next]

    def replan(self, xy, t: float, why: str) -> str:
        """Plan again from xy; ABORTED after MAX_REPLANS in a row without progress."""
        self.replans += 1
        self.total_replans += 1
        if self.replans > MAX_REPLANS:
            self.status, self.reason = ABORTED, f'{why}: gave up after {MAX_REPLANS} replans'
            return self.status
        return self._start(self.planner.plan(xy, self.goal), t, f'{why}: no path')

    def control(self, xy, yaw: float, t: float) -> tuple[float, float]:
        """(v m/s, w rad/s) for this step; updates ``status``."""
        if self.status != ACTIVE:
            return 0.0, 0.0
        if t < self._stall_until:
            self._best_t = t
            return 0.0, 0.0
        rest = self.remaining(xy)
        if not self._triggered and self._length - rest >= self.failure.at * self._length:
            self._triggered = True
            if self.failure.kind == 'abort':
                self.status, self.reason = ABORTED, 'injected abort'
                return 0.0, 0.0
            if self.failure.kind == 'stall':
                self._stall_until, self._best_t = t + self.rates.stall_duration, t
                return 0.0, 0.0
        if rest < self._best - PROGRESS_EPS:
            self._best, self._best_t, self.replans = rest, t, 0
        elif t - self._best_t > PROGRESS_TIMEOUT:
            if self.replan(xy, t, 'no progress') != ACTIVE:
                return 0.0, 0.0
        v, w, self._next, done = follow(self.points, self._next, xy, yaw, self.max_speed,
                                        ARRIVAL_TOLERANCE)
        if done:
            self.status = SUCCEEDED
        return v, w

    def resume(self, t: float) -> None:
        """After external control: restart the progress clock."""
        self._best_t = t

    # -- obstacles from the laser -----------------------------------------------------
    def observe(self, scan: Scan, xy, t: float) -> bool:
        """Mark laser hits off the walls, clear marks that rays now pass; replan when the
        remaining path is blocked.  True when the marks changed."""
        g = self.grid
        x, y, _ = scan.pose
        marked = set(self._marked)
        if marked:
            cells = np.array(sorted(marked))
            centres = g.centres[cells[:, 0], cells[:, 1]]
            rel = centres - np.array([x, y])
            dist = np.hypot(*rel.T)
            bearing = np.arctan2(rel[:, 1], rel[:, 0]) - scan.pose[2]
            k = np.round((bearing - scan.angle_min) / scan.angle_increment).astype(int)
            r = scan.ranges[k % len(scan.ranges)]
            clear = ((dist < scan.range_max)
                     & (np.minimum(r, scan.range_max) > dist + CLEAR_MARGIN))
            marked -= {tuple(c) for c in cells[clear].tolist()}
        hits = scan.points()
        if len(hits):
            hits = hits[g.static_clearance_at(hits) > MARK_MIN]
            marked |= {g.cell(h) for h in hits}
        if marked == self._marked:
            return False
        self._marked = marked
        cells = np.array(sorted(marked), dtype=int).reshape(-1, 2)
        g.set_obstacles(g.centres[cells[:, 0], cells[:, 1]])
        self.planner.invalidate()
        if self.status == ACTIVE and self.planner.blocked(xy, self.points[self._next:]):
            self.replan(xy, t, 'path blocked')
        return True
