"""Exact cost-optimal synthesis for the service robot by a DP over knowledge states.

The explicit knowledge game (``game``) has one state per (waypoint, battery
level, K, phase, reveal) and grows ×2.8 per candidate room.  Its structure makes a dense
array unnecessary: within a round the knowledge n (per candidate room, the not-seen looks
so far; perfect sensing: K) only grows, and only at a reveal.  So problem (2) splits by n:

* for each n, from the most knowledge down, the search phase is a deterministic shortest
  path on the (waypoint, level) graph whose terminals are the looks into rooms n does not
  clear, each worth its reveal value P(not_here)·V(not_here state at n + e_r);
* the GR(1) winning region splits the same way: a reveal is winning iff the `here` branch
  can return to the dock (min-level path) and the `not_here` branch is winning, a search
  state iff it reaches a winning reveal (an attractor = a finite shortest path).

Every knowledge vector with the same number of looks is solved at once (one numpy array
per level of the lattice) by Jacobi Bellman–Ford sweeps: V(s) = min_a cost(s, a) +
V(δ(s, a)), the same float operations in the same order as ``core.optimal`` on the explicit
game, so C*(p) agrees bit for bit (tested on c = 3).  Memory is O(#knowledge × |graph|).
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np

from rsr_ros.core.optimal import TIE_TOL
from rsr_ros.core.simplex import validate_distribution
from rsr_ros.errors import Unrealizable

#: A Bellman–Ford pass gives up after this many sweeps per vertex of the graph (the
#: longest shortest path has at most |graph| steps; see core.optimal.SWEEPS_PER_STATE).
SWEEPS_PER_VERTEX = 1


@dataclass
class DPResult:
    """C*(p) and the optimal search policy, by knowledge vector."""

    value: float                  # C*(p) = V(round start)
    knowledge: list               # the knowledge vectors n, in the order of the tables
    values: np.ndarray            # float [#n, V]: V of the search state (waypoint, level)
    actions: np.ndarray           # int8 [#n, V]: the move (output index), -1 = none
    sweeps: int                   # Bellman–Ford sweeps in all
    vertices: int                 # |graph| = waypoints × usable levels


class KnowledgeDP:
    """The service robot's search game as a DP over knowledge (``ServiceRobot(build=False)``)."""

    def __init__(self, robot):
        """Take the floor plan, battery, sensing and candidates of a ServiceRobot."""
        self.robot = robot
        bat, fp = robot.battery, robot.floorplan
        self.c, self.k = len(robot.labels), robot.sensing.max_misses
        self.lo, self.B = bat.empty + 1, bat.B
        self.L = self.B - self.lo + 1                      # usable levels per waypoint
        self.N = len(fp.node_names)
        self.V = self.N * self.L
        D = robot.degree
        src, dst, cost, act = [], [], [], []
        for node in range(self.N):
            for b in range(self.lo, self.B + 1):
                v = self.vertex(node, b)
                for a, nb in enumerate(robot.nbrs[node]):
                    d = fp.edge_length(node, nb)
                    b2 = b - bat.edge_levels(d)
                    if b2 >= self.lo:
                        src.append(v), dst.append(self.vertex(nb, b2))
                        cost.append(d / robot.nav_speed), act.append(a)
                if node == robot.dock:
                    src.append(v), dst.append(self.vertex(node, min(b + bat.charge_levels,
                                                                    self.B)))
                    cost.append(bat.charge_step), act.append(D)
        sink = self.V                                       # V = ∞ there: no-move padding
        have = np.zeros(self.V, dtype=bool)
        have[src] = True
        for v in np.flatnonzero(~have):
            src.append(int(v)), dst.append(sink), cost.append(0.0), act.append(-1)
        order = np.lexsort((np.asarray(act), np.asarray(src)))     # by vertex, then output
        self.src = np.asarray(src, dtype=np.int64)[order]
        self.dst = np.asarray(dst, dtype=np.int64)[order]
        self.cost = np.asarray(cost, dtype=float)[order]
        self.act = np.asarray(act, dtype=np.int8)[order]
        self.starts = np.flatnonzero(np.r_[True, self.src[1:] != self.src[:-1]])
        self._out = {x: self._out_edges(x) for x in robot.look}
        # the `here` branch must reach the dock: level b at a look needs b - L(look, dock) ≥ lo
        lv = robot.level_distance()
        self.return_ok = np.array([[b - lv[x, robot.dock] >= self.lo
                                    for b in range(self.lo, self.B + 1)] for x in robot.look])
        self.knowledge = list(product(range(self.k + 2), repeat=self.c))
        self.index = {n: i for i, n in enumerate(self.knowledge)}

    def vertex(self, node: int, b: int) -> int:
        """The graph vertex of waypoint ``node`` at battery level ``b``."""
        return node * self.L + (b - self.lo)

    # -- the reveal probabilities, as ServiceRobot.env_probabilities --------------------
    def _p_not_here(self, q: np.ndarray, n: tuple, r: int) -> float:
        return 1.0 - self.robot.sensing.p_here(q, n, r)

    def _last(self, n: tuple, r: int) -> bool:
        return n[r] == self.k and all(x > self.k for i, x in enumerate(n) if i != r)

    # -- the DP -----------------------------------------------------------------------------
    def solve(self, p) -> DPResult:
        """C*(p) and the optimal search policy; Unrealizable if the round start loses."""
        res = self._solve(validate_distribution(p, self.c, 'p'))
        if not np.isfinite(res.value):
            raise Unrealizable('unrealizable: the environment wins from the round start '
                               '(knowledge DP)')
        return res

    def _solve(self, q: np.ndarray) -> DPResult:
        k, c = self.k, self.c
        vals = np.full((len(self.knowledge), self.V), np.inf)
        acts = np.full((len(self.knowledge), self.V), -1, dtype=np.int8)
        looks = np.asarray(self.robot.look)
        sweeps = 0
        by_level: dict[int, list] = {}
        for n in self.knowledge:
            if any(x <= k for x in n):                      # some room may hold the human
                by_level.setdefault(sum(n), []).append(n)
        for level in sorted(by_level, reverse=True):
            batch = by_level[level]
            rows = np.array([self.index[n] for n in batch])
            term = np.full((len(batch), self.V), np.nan)    # NaN: not a terminal
            for i, n in enumerate(batch):
                for r in range(c):
                    if n[r] > k:
                        continue
                    seg = slice(self.vertex(looks[r], self.lo),
                                self.vertex(looks[r], self.B) + 1)
                    val = np.where(self.return_ok[r], 0.0, np.inf)
                    if not self._last(n, r):
                        nxt = n[:r] + (n[r] + 1,) + n[r + 1:]
                        vnh = self._leave(vals[self.index[nxt]], looks[r])
                        pn = self._p_not_here(q, n, r)
                        val = np.where(np.isfinite(vnh) & self.return_ok[r],
                                       pn * vnh if pn > 0 else 0.0, np.inf)
                    term[i, seg] = val
            V, s = self._bellman_ford(term)
            sweeps += s
            vals[rows], acts[rows] = V, self._argmin(V)
            acts[rows] = np.where(np.isnan(term), acts[rows], -1)
        start = vals[self.index[(0,) * c], self.vertex(self.robot.dock, self.B)]
        return DPResult(float(start), self.knowledge, vals, acts, sweeps, self.V)

    def winning(self, keys) -> np.ndarray:
        """The GR(1) winning region of the explicit game, state by state (``keys``:
        ServiceRobot's (node, level, n, phase, reveal) per state).

        Winning does not depend on p: SEARCH states win iff their DP value is finite, a
        FOUND or RETURN state iff a min-level path reaches the dock above the reserve.
        """
        robot = self.robot
        res = self._solve(np.full(self.c, 1.0 / self.c))
        lv = robot.level_distance()[:, robot.dock]
        look_room = {x: r for r, x in enumerate(robot.look)}
        leave: dict = {}
        out = np.zeros(len(keys), dtype=bool)
        for s, (node, b, n, phase, reveal) in enumerate(keys):
            if phase != 'SEARCH':
                out[s] = b - lv[node] >= self.lo
            elif reveal == 'not_here':
                key = (n, node)
                if key not in leave:
                    leave[key] = np.isfinite(self._leave(res.values[self.index[n]], node))
                out[s] = leave[key][b - self.lo]
            else:
                out[s] = np.isfinite(res.values[self.index[n], self.vertex(node, b)])
            if phase == 'FOUND':
                out[s] = bool(self.return_ok[look_room[node], b - self.lo])
        return out

    def _leave(self, V_next: np.ndarray, look: int) -> np.ndarray:
        """Per level: min over the moves out of ``look`` of cost + V_next(successor)."""
        idx = self._out[look]
        Vx = np.r_[V_next, np.inf]
        return np.min(self.cost[idx] + Vx[self.dst[idx]], axis=1)

    def _out_edges(self, node: int) -> np.ndarray:
        """[L, max out-degree] edge indices of the waypoint's vertices (padded: a repeat)."""
        first = self.starts[self.vertex(node, self.lo):self.vertex(node, self.B) + 1]
        ends = np.r_[self.starts, len(self.src)][
            self.vertex(node, self.lo) + 1:self.vertex(node, self.B) + 2]
        width = int(np.max(ends - first))
        cols = np.minimum(first[:, None] + np.arange(width)[None, :], ends[:, None] - 1)
        return cols

    def _bellman_ford(self, term: np.ndarray) -> tuple[np.ndarray, int]:
        """Jacobi sweeps from ∞ with fixed terminal values; the exact float fixed point."""
        fixed = ~np.isnan(term)
        V = np.where(fixed, term, np.inf)
        limit = SWEEPS_PER_VERTEX * self.V + 10
        Vx = np.concatenate([V, np.full((V.shape[0], 1), np.inf)], axis=1)
        for sweep in range(1, limit + 1):
            U = np.minimum.reduceat(self.cost + Vx[:, self.dst], self.starts, axis=1)
            V_new = np.where(fixed, V, U)
            if np.array_equal(V_new, V):
                return V, sweep
            V = V_new
            Vx[:, :-1] = V
        raise RuntimeError(f'knowledge DP: no fixed point within {limit} sweeps')

    def _argmin(self, V: np.ndarray) -> np.ndarray:
        """The lowest output within TIE_TOL of the minimum (core.optimal's tie rule)."""
        Vx = np.concatenate([V, np.full((V.shape[0], 1), np.inf)], axis=1)
        Q = self.cost + Vx[:, self.dst]
        U = np.minimum.reduceat(Q, self.starts, axis=1)
        group = np.repeat(np.arange(len(self.starts)), np.diff(np.r_[self.starts, len(Q[0])]))
        ok = (Q <= U[:, group] + TIE_TOL * (1.0 + np.abs(U[:, group]))) & np.isfinite(Q)
        # first ok edge per vertex: edges are sorted by output within a vertex
        first = np.where(ok, np.arange(Q.shape[1]), Q.shape[1])
        best = np.minimum.reduceat(first, self.starts, axis=1)
        return np.where(best < Q.shape[1], self.act[np.minimum(best, Q.shape[1] - 1)], -1)


def optimum(robot, p) -> float:
    """C*(p) for a ServiceRobot (built or not) by the knowledge DP."""
    return KnowledgeDP(robot).solve(p).value
