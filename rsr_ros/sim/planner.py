"""Grid path planning through the floor plan's free space, as Nav2's NavFn does it.

Dijkstra (Nav2 NavFn's default, Dijkstra 1959) on the 8-connected grid of cells whose
clearance is at least the robot radius plus ``HARD_MARGIN``, with edge costs inflated near
walls like Nav2's inflation layer (cost ∝ exp(-(d - r)/``COST_DECAY``)), so paths keep to
the middle of doors and corridors.  The cell path is then shortened by line-of-sight
shortcuts ("string pulling", corner cutting) that never go closer to a wall than
``SOFT_CLEARANCE`` or the cell path itself did, whichever is less.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from rsr_ros.sim.mapgrid import OccupancyMap

#: Clearance beyond the robot radius (m) a cell needs to be traversable.
HARD_MARGIN = 0.03
#: Clearance (m) a shortcut keeps from walls where the cell path kept as much.
SOFT_CLEARANCE = 0.30
#: Inflation cost: weight (extra cost per metre at the hard limit) and decay length (m).
COST_WEIGHT, COST_DECAY = 4.0, 0.10
#: Start or goal cells off the traversable set snap to one within this distance (m).
SNAP_DISTANCE = 0.30
#: Segments are checked at this fraction of a cell.
SAMPLE_FRACTION = 0.5
#: Grid neighbour offsets (row, column) joined by an edge: E, N, NE, NW (undirected).
OFFSETS = ((0, 1), (1, 0), (1, 1), (1, -1))


class GridPlanner:
    """Plans polylines (lists of xy) on an :class:`OccupancyMap` for a round robot."""

    def __init__(self, grid: OccupancyMap, robot_radius: float):
        self.grid, self.radius = grid, float(robot_radius)
        self.hard = self.radius + HARD_MARGIN
        self._graph = None
        self._trees: dict = {}      # goal cell -> its shortest-path tree on this graph

    def _build(self) -> None:
        g = self.grid
        free = g.clearance >= self.hard
        cost = 1.0 + COST_WEIGHT * np.exp(-(g.clearance - self.hard) / COST_DECAY)
        h, w = free.shape
        index = np.arange(h * w).reshape(h, w)
        src, dst, weight = [], [], []
        for dr, dc in OFFSETS:
            r0, r1 = max(0, -dr), h - max(0, dr)
            c0, c1 = max(0, -dc), w - max(0, dc)
            a = (slice(r0, r1), slice(c0, c1))
            b = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
            ok = free[a] & free[b]
            length = g.resolution * np.hypot(dr, dc)
            src.append(index[a][ok])
            dst.append(index[b][ok])
            weight.append(length * 0.5 * (cost[a][ok] + cost[b][ok]))
        src, dst, weight = (np.concatenate(x) for x in (src, dst, weight))
        self._graph = csr_matrix((weight, (src, dst)), shape=(h * w, h * w))
        self._free = free
        self._trees = {}

    def invalidate(self) -> None:
        """Forget the graph (call after the map's clearance changed)."""
        self._graph = None
        self._trees = {}

    def _snap(self, xy) -> int | None:
        """Index of the traversable cell for point xy: its own, else the nearest within
        SNAP_DISTANCE; None when there is none."""
        g = self.grid
        row, col = g.cell(xy)
        if self._free[row, col]:
            return row * g.width + col
        k = int(np.ceil(SNAP_DISTANCE / g.resolution))
        r0, c0 = max(0, row - k), max(0, col - k)
        window = self._free[r0:row + k + 1, c0:col + k + 1]
        rows, cols = np.nonzero(window)
        if not len(rows):
            return None
        centres = g.centres[rows + r0, cols + c0]
        d = np.hypot(*(centres - np.asarray(xy, float)).T)
        best = int(np.argmin(d))
        if d[best] > SNAP_DISTANCE:
            return None
        return int((rows[best] + r0) * g.width + cols[best] + c0)

    def plan(self, start, goal) -> list[np.ndarray] | None:
        """A polyline from ``start`` to ``goal`` (both included), None when unreachable."""
        if self._graph is None:
            self._build()
        s, t = self._snap(start), self._snap(goal)
        if s is None or t is None:
            return None
        pred = self._trees.get(t)
        if pred is None:        # the goals are a few waypoints: one tree each per graph
            _, pred = dijkstra(self._graph, directed=False, indices=t,
                               return_predecessors=True)
            self._trees[t] = pred
        cells = [s]
        while cells[-1] != t:
            prev = int(pred[cells[-1]])
            if prev < 0:
                return None
            cells.append(prev)
        g = self.grid
        pts = [np.asarray(start, float)]
        pts += [g.centres.reshape(-1, 2)[c] for c in cells[1:-1]]
        pts.append(np.asarray(goal, float))
        return self.shortcut(pts)

    def segment_clearance(self, a, b) -> float:
        """Least clearance (m) along the segment a–b (sampled below cell size)."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(2, int(np.ceil(np.hypot(*(b - a)) / (SAMPLE_FRACTION * self.grid.resolution))))
        s = np.linspace(0.0, 1.0, n)[:, None]
        return float(self.grid.clearance_at(a + s * (b - a)).min())

    def shortcut(self, pts: list[np.ndarray]) -> list[np.ndarray]:
        """String pulling: from each kept vertex, jump to the farthest later vertex in line
        of sight that keeps min(SOFT_CLEARANCE, the cell path's least clearance between)."""
        if len(pts) <= 2:
            return pts
        own = self.grid.clearance_at(np.array(pts))
        out, i = [pts[0]], 0
        while i < len(pts) - 1:
            j = i + 1
            while j + 1 < len(pts):
                need = min(SOFT_CLEARANCE, float(own[i:j + 2].min()))
                if self.segment_clearance(pts[i], pts[j + 1]) < need - 1e-9:
                    break
                j += 1
            out.append(pts[j])
            i = j
        return out

    def blocked(self, xy, pts) -> bool:
        """True when the way from the robot at xy along the polyline ``pts`` crosses an
        untraversable spot (samples within the robot's radius of xy are not checked: the
        robot itself may stand closer to a wall than it would plan to)."""
        line = [np.asarray(xy, float)] + [np.asarray(q, float) for q in pts]
        for a, b in zip(line, line[1:]):
            n = max(2, int(np.ceil(np.hypot(*(b - a)) / (SAMPLE_FRACTION * self.grid.resolution))))
            s = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
            far = np.hypot(*(s - line[0]).T) > self.radius
            if far.any() and self.grid.clearance_at(s[far]).min() < self.hard - 1e-9:
                return True
        return False
