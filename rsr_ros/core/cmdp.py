"""min over stationary policies of max_k E[cost_k]: exact column generation.

The MDP has the game's shape: at node v an input e arrives with probability q(e | v), then
an allowed action a moves to succ(v, e, a).  The occupation-measure LP min t, c_k·x ≤ t over
stationary measures x (Puterman 1994 §8.8; Altman 1999 for the max of expectations) is solved
by Dantzig–Wolfe column generation: its feasible set is the convex hull of the deterministic
policies' measures, so the master is an LP over policies' cost vectors (K rows), and its
pricing problem, min over policies of λ·c at the master's duals λ, is an average-cost MDP
solved exactly by policy iteration (one sparse LU per step, on the policy's recurrent class,
its acyclic transient rest by a triangular solve).  Both sides are certified: the master
value is the cost of a mixture of evaluated policies (an upper bound), and any bias h gives
the lower bound min_v (λ·C(v) + Σ_e q(e|v) min_a h(succ) − h(v)) (LP duality), so the
loop stops when they meet.  The master can be seeded with policies known to be good (the
optimal mixture of a related problem, ``warm``): they change where the search starts, never
what it certifies.  The optimal mixture is rounded to one deterministic policy by
``rsr_ros.core.rounding``.  Unichain policies are assumed (every allowed policy reaches
``start`` from every node); a singular or inconsistent chain raises :class:`MultichainError`
so that a caller can fall back to a general LP solver.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import reduce

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import csc_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu, spsolve_triangular

#: Column generation stops when the certified upper and lower bounds agree to this (relative).
CG_TOL = 1e-11
#: ... or when pricing returns no new column (a policy already in the master, or none below
#: the master value at its duals: the master's and the bias's rounding, on long chains, keep
#: the bounds a little apart), provided they agree to this (relative); else it is an error.
CG_STALL_TOL = 1e-6
#: Policy iteration switches an action only when it lowers the bias by more than this
#: (relative), so that it stops on ties instead of cycling.
PI_TOL = 1e-12
#: A stationary solve whose balance residual or negative mass exceeds this is rejected.
CHAIN_TOL = 1e-9
#: Most columns (policies) the master may collect, and policy-iteration steps per pricing.
MAX_COLUMNS, MAX_PI_STEPS = 200, 500
#: Dual smoothing (Wentges 1997): pricing runs at this mix of the duals with the best lower
#: bound so far and the master's duals, which damps their oscillation between iterations.
CG_SMOOTHING = 0.5
#: HiGHS's tightest feasibility tolerances for the (tiny) master LP.
MASTER_OPTIONS = {'primal_feasibility_tolerance': 1e-10, 'dual_feasibility_tolerance': 1e-10}


def row_min(Q) -> np.ndarray:
    """Q.min(axis=1) of a [slots, A] array, column by column: the same numbers, several times
    faster than numpy's reduction along a short last axis."""
    return reduce(np.minimum, Q.T)


class MultichainError(ValueError):
    """A policy's chain has no single recurrent class through ``start`` (solve is singular)."""


@dataclass
class Evaluation:
    """The exact stationary cost of one deterministic policy."""

    cost: np.ndarray        # [K]: E_π[cost_k]
    bias: np.ndarray        # [V, K]: h_k with h_k(start) = 0, (I − P) h_k + g_k = cost_k
    mass: np.ndarray        # [V]: the stationary distribution (0 off ``nodes``)


@dataclass
class Solution:
    """The LP optimum: value, certified lower bound, duals and the optimal mixture."""

    value: float
    lower: float
    lam: np.ndarray                       # [K]: the master's duals (weights of the costs)
    weights: np.ndarray                   # [J]: the mixture over ``policies``
    policies: list = field(default_factory=list)
    evaluations: list = field(default_factory=list)


class InputMDP:
    """The MDP on ``nodes`` (bool [V]): q [V, E], succ/allowed [V, E, A], cost [V, K]."""

    def __init__(self, succ, allowed, q, cost, nodes, start: int):
        self.succ, self.q, self.cost = succ, q, np.asarray(cost, dtype=float)
        self.allowed = allowed & (q > 0)[:, :, None] & nodes[:, None, None]
        self.start = int(start)
        self.nodes = np.flatnonzero(nodes)
        V, E, _ = succ.shape
        N = len(self.nodes)
        self.index = np.full(V, -1, dtype=np.int64)
        self.index[self.nodes] = np.arange(N)
        vv, ee = np.repeat(self.nodes, E), np.tile(np.arange(E), N)
        w = q[vv, ee]
        keep = w > 0
        self.vv, self.ee, self.w = vv[keep], ee[keep], w[keep]      # the random slots
        self._succ = np.maximum(succ[self.vv, self.ee], 0)          # [slots, A]
        self._allowed = self.allowed[self.vv, self.ee]
        if not self.allowed[self.vv, self.ee].any(axis=1).all():
            raise ValueError('internal: a live node has an input without an allowed action')
        if self.index[self.start] < 0:
            raise ValueError('internal: the start node is not live')

    def evaluate(self, policy) -> Evaluation:
        """Gain, biases and stationary distribution of a deterministic policy [V, E].

        Solved block-triangularly where the chain allows it (``_chain_blocks``): one sparse LU
        on the recurrent class of ``start``, then the transient nodes, an acyclic rest, by a
        triangular solve; otherwise one sparse LU on the whole chain.  The same equations
        either way (direct solves, no iteration).
        """
        N, j0 = len(self.nodes), self.index[self.start]
        dst = self.index[self.succ[self.vv, self.ee, policy[self.vv, self.ee]]]
        src = self.index[self.vv]
        blocks = _chain_blocks(N, src, dst, self.w, j0)
        rec, order = blocks if blocks is not None else (np.arange(N), np.zeros(0, np.int64))
        n = len(rec)
        pos = np.empty(N, dtype=np.int64)                            # node -> block position
        pos[np.r_[rec, order]] = np.arange(N)
        s, t = pos[src], pos[dst]
        cost = self.cost[self.nodes]
        inner = s < n                                                # slots of the recurrent class
        sol, pi_r = _bordered_solve(n, s[inner], t[inner], self.w[inner], pos[j0], cost[rec])
        gain = sol[pos[j0]].copy()
        h_rec = sol.copy()
        h_rec[pos[j0]] = 0.0
        bias = np.zeros((len(self.succ), self.cost.shape[1]))
        bias[self.nodes[rec]] = h_rec
        if len(order):      # (I − P_TT) h_T = c_T − g + P_TR h_R, lower triangular in ``order``
            s2, t2, w2 = s[~inner] - n, t[~inner], self.w[~inner]
            out = t2 < n
            rhs = cost[order] - gain + csr_matrix(
                (w2[out], (s2[out], t2[out])), shape=(len(order), n)) @ h_rec
            m = len(order)
            tri = csr_matrix((np.r_[np.ones(m), -w2[~out]],
                              (np.r_[np.arange(m), s2[~out]], np.r_[np.arange(m), t2[~out] - n])),
                             shape=(m, m))
            bias[self.nodes[order]] = spsolve_triangular(tri, rhs, lower=True)
        pi = np.zeros(N)
        pi[rec] = pi_r
        if (not np.all(np.isfinite(pi)) or pi.min() < -CHAIN_TOL
                or np.abs(np.bincount(dst, self.w * pi[src], N) - pi).max() > CHAIN_TOL):
            raise MultichainError('policy chain is not unichain (inconsistent stationary '
                                  'distribution)')
        pi = np.maximum(pi, 0.0)
        bias[self.start] = 0.0
        mass = np.zeros(len(self.succ))
        mass[self.nodes] = pi / pi.sum()
        cost = mass[self.nodes] @ self.cost[self.nodes]
        if np.abs(cost - gain).max() > CHAIN_TOL * max(1.0, np.abs(gain).max()):
            raise MultichainError('policy chain is not unichain (gain and stationary cost '
                                  'disagree)')
        return Evaluation(cost, bias, mass)

    def lookahead(self, h) -> np.ndarray:
        """h(succ(v, e, a)) at every random slot where a is allowed, +inf elsewhere [slots, A]."""
        return np.where(self._allowed, h[self._succ], np.inf)

    def improve(self, policy, h, Q=None) -> tuple[np.ndarray, int]:
        """One policy-iteration improvement on bias h (``Q``: its ``lookahead`` if known);
        returns (policy, number of changes)."""
        Q = self.lookahead(h) if Q is None else Q
        vv, ee = self.vv, self.ee
        cur = Q[np.arange(len(vv)), policy[vv, ee]]
        best = row_min(Q)
        better = best < cur - PI_TOL * (1.0 + np.abs(cur))
        new = policy.copy()
        new[vv[better], ee[better]] = Q[better].argmin(axis=1)
        return new, int(better.sum())

    def lower_bound(self, h, lam, Q=None) -> float:
        """min_v (λ·C(v) + Σ_e q(e|v) min_a h(succ) − h(v)): a dual-feasible gain (LP duality).

        ``Q``: the ``lookahead`` of h if known."""
        Q = row_min(self.lookahead(h) if Q is None else Q)
        Th = self.cost @ lam
        np.add.at(Th, self.vv, self.w * Q)
        return float((Th - h)[self.nodes].min())

    def price(self, policy, lam, ev: Evaluation | None = None):
        """Policy iteration on λ·cost from ``policy``: (policy, evaluation, lower bound).

        ``ev``: the evaluation of ``policy`` if known (its biases do not depend on λ), which
        saves the first solve.
        """
        for _ in range(MAX_PI_STEPS):
            ev = self.evaluate(policy) if ev is None else ev
            h = ev.bias @ lam
            policy, changes = self.improve(policy, h)
            if changes == 0:
                return policy, ev, self.lower_bound(h, lam)
            ev = None
        raise ValueError(f'internal: policy iteration did not stop in {MAX_PI_STEPS} steps')

    def valid(self, policy) -> bool:
        """Every random slot plays an allowed action."""
        return bool(self.allowed[self.vv, self.ee, policy[self.vv, self.ee]].all())


def _bordered_solve(n, src, dst, w, j0, cost):
    """Solve (I − P) h + g = cost with h(j0) = 0 on a chain of n nodes (slots src → dst of
    probability w) by one sparse LU: (I − P) with column j0 replaced by ones; returns
    ([h without h(j0), with g at j0] [n, K], π [n] with π (I − P) = 0, π(j0) scaled 1)."""
    rows = np.concatenate([np.arange(n), src])
    cols = np.concatenate([np.arange(n), dst])
    vals = np.concatenate([np.ones(n), -w])
    keep = cols != j0
    M = csc_matrix((np.concatenate([vals[keep], np.ones(n)]),
                    (np.concatenate([rows[keep], np.arange(n)]),
                     np.concatenate([cols[keep], np.full(n, j0)]))), shape=(n, n))
    try:
        lu = splu(M)
    except RuntimeError as exc:                                      # exactly singular
        raise MultichainError(f'policy chain is not unichain ({exc})') from None
    e0 = np.zeros(n)
    e0[j0] = 1.0
    return lu.solve(cost), lu.solve(e0, trans='T')                    # π M = e_start


def _chain_blocks(N, src, dst, w, j0):
    """(recurrent nodes, transient nodes with successors first) where the class of ``j0``
    is closed and every other strongly connected component is one node that leaves itself
    (the rest is acyclic: a triangular solve); None where not (then one solve on all).

    A deterministic policy of a large product game visits a fraction of its nodes from
    ``start``; the LU then factorises only those, the sparse LU's fill being the cost.  The
    order is that of the components' labels (scipy's Pearce algorithm numbers them as they
    complete, successors first), checked on every edge (else None as well).
    """
    graph = csr_matrix((np.ones(len(src)), (src, dst)), shape=(N, N))
    n_comp, label = connected_components(graph, directed=True, connection='strong')
    rec = label == label[j0]
    n_rec = int(rec.sum())
    loop = src == dst
    stay = np.bincount(src[loop], w[loop], N)                       # self-loop probability
    inner = ~rec[src] & ~loop                                       # out of transient nodes
    if (n_comp != N - n_rec + 1 or (rec[src] & ~rec[dst]).any()
            or (stay[~rec] >= 1.0 - CHAIN_TOL).any()
            or (label[dst[inner]] >= label[src[inner]]).any()):
        return None
    rest = np.flatnonzero(~rec)
    return np.flatnonzero(rec), rest[np.argsort(label[rest], kind='stable')]


def _master(columns):
    """Solve the master LP min t, Σ_j w_j c_j ≤ t·1, Σ w = 1: (value, weights, duals λ).

    Solved on the costs shifted by their least entry and scaled by their spread (the same
    optimum and duals, as Σ w = 1), so that the solver's tolerances apply to the differences
    between columns, not to the costs themselves; the value is the mixture's own max_k.
    """
    Cm = np.array(columns)                                            # [J, K]
    J, K = Cm.shape
    lo, spread = Cm.min(), Cm.max() - Cm.min()
    Cs = (Cm - lo) / spread if spread > 0 else Cm - lo
    res = linprog(np.r_[np.zeros(J), 1.0], A_ub=np.c_[Cs.T, -np.ones(K)], b_ub=np.zeros(K),
                  A_eq=np.r_[np.ones(J), 0.0][None, :], b_eq=[1.0], bounds=(0, None),
                  method='highs', options=MASTER_OPTIONS)
    if res.status != 0:
        raise ValueError(f'internal: column-generation master failed ({res.message})')
    lam = np.maximum(-res.ineqlin.marginals, 0.0)
    lam = lam / lam.sum() if lam.sum() > 0 else np.full(K, 1.0 / K)
    w = np.maximum(res.x[:J], 0.0)
    w = w / w.sum()
    return float((w @ Cm).max()), w, lam


class _Columns:
    """The master's columns: distinct deterministic policies (by their random slots) and
    their exact evaluations."""

    def __init__(self, mdp: InputMDP):
        self.mdp, self.policies, self.evals, self._index = mdp, [], [], {}

    def find(self, policy) -> int:
        """The column index of ``policy``, -1 if it is not one."""
        return self._index.get(policy[self.mdp.vv, self.mdp.ee].tobytes(), -1)

    def add(self, policy, ev: Evaluation) -> bool:
        """Add a column unless it is one already; True if added."""
        key = policy[self.mdp.vv, self.mdp.ee].tobytes()
        if key in self._index:
            return False
        self._index[key] = len(self.policies)
        self.policies.append(policy.copy())
        self.evals.append(ev)
        return True

    def master(self):
        """(value, weights, duals) of the master over these columns."""
        return _master([e.cost for e in self.evals])

    def solution(self, value, lower, lam, weights) -> Solution:
        """The certified optimum over these columns."""
        return Solution(value, lower, lam, weights, self.policies, self.evals)


def _close(value: float, lower: float, tol: float) -> bool:
    """The bounds agree to ``tol`` (relative)."""
    return value - lower <= tol * max(abs(value), 1e-300)


def _seed(mdp: InputMDP, cols: _Columns, warm) -> None:
    """Add the ``warm`` policies that are allowed and unichain here, each evaluated."""
    for pol in warm:
        pol = np.asarray(pol)
        if (pol.shape != mdp.q.shape or (pol[mdp.vv, mdp.ee] < 0).any() or not mdp.valid(pol)
                or cols.find(pol) >= 0):
            continue
        try:
            ev = mdp.evaluate(pol)
        except MultichainError:             # a hint only: a multichain seed is dropped
            continue
        cols.add(pol, ev)


def _solve_cold(mdp: InputMDP, policy) -> Solution:
    """The method before (for comparisons): full policy iteration from the last priced
    policy at the master's duals, its start evaluated again, its last policy the column."""
    K = mdp.cost.shape[1]
    lam = np.full(K, 1.0 / K)
    cols = _Columns(mdp)
    lower, value, weights = -np.inf, np.inf, None
    for _ in range(MAX_COLUMNS):
        policy, ev, lb = mdp.price(policy, lam)
        lower = max(lower, lb)
        if cols.evals and (lam @ ev.cost >= value - CG_TOL * max(abs(value), 1e-300)
                           or cols.find(policy) >= 0):
            if _close(value, lower, CG_STALL_TOL):
                return cols.solution(value, lower, lam, weights)
            raise ValueError(f'internal: column generation stalled {value - lower:.3g} above '
                             'its lower bound')
        cols.add(policy, ev)
        value, weights, lam = cols.master()
        if _close(value, lower, CG_TOL):
            return cols.solution(value, lower, lam, weights)
    raise ValueError(f'internal: column generation did not converge in {MAX_COLUMNS} columns')


def solve_minmax(mdp: InputMDP, policy, warm=(), cold: bool = False) -> Solution:
    """The occupation LP's optimum by column generation, starting from an allowed ``policy``.

    ``warm``: deterministic policies [V, E] that seed the master (those not allowed here, not
    unichain, or repeated are skipped).  Each pricing step is one policy-iteration step at the
    smoothed duals (``CG_SMOOTHING``) from the column cheapest there, whose evaluation is
    known (its biases do not depend on λ): its bias gives a lower bound (valid for any bias),
    its improvement a new column, evaluated once.  Policy iteration continues through
    columns already known; where it has converged at smoothed duals the step is repeated at
    the master's, and where it has converged there the bounds have met.  The value and its
    certificate do not depend on the seeds or the path.  ``cold``: the method before
    (``_solve_cold``), for comparisons.
    """
    if cold:
        return _solve_cold(mdp, policy)
    cols = _Columns(mdp)
    _seed(mdp, cols, warm)
    if not cols.evals:
        cols.add(policy, mdp.evaluate(policy))
    value, weights, lam = cols.master()
    lower, center, smooth = -np.inf, None, CG_SMOOTHING
    for _ in range(2 * MAX_COLUMNS):            # each step adds a column or goes unsmoothed
        if _close(value, lower, CG_TOL):
            return cols.solution(value, lower, lam, weights)
        if len(cols.evals) >= MAX_COLUMNS:
            break
        at = lam if center is None or smooth == 0 else smooth * center + (1 - smooth) * lam
        j = int(np.argmin([at @ e.cost for e in cols.evals]))
        pol, ev = cols.policies[j], cols.evals[j]      # the column cheapest at ``at``
        for _ in range(MAX_PI_STEPS):
            h = ev.bias @ at
            Q = mdp.lookahead(h)
            lb = mdp.lower_bound(h, at, Q)
            if lb > lower:
                lower, center = lb, at
            new, changes = mdp.improve(pol, h, Q)
            if changes == 0 or cols.find(new) < 0:
                break
            pol, ev = cols.policies[cols.find(new)], cols.evals[cols.find(new)]  # known: go on
        else:
            raise ValueError(f'internal: policy iteration did not stop in {MAX_PI_STEPS} steps')
        if changes == 0:                            # converged at ``at``
            if at is not lam:
                smooth = 0.0                        # mis-priced: the next step at the duals
                continue
            if _close(value, lower, CG_STALL_TOL):
                return cols.solution(value, lower, lam, weights)
            raise ValueError(f'internal: column generation stalled {value - lower:.3g} above '
                             'its lower bound')
        ev = mdp.evaluate(new)
        cols.add(new, ev)
        lb = mdp.lower_bound(ev.bias @ at, at)
        if lb > lower:
            lower, center = lb, at
        value, weights, lam = cols.master()
        smooth = CG_SMOOTHING
    raise ValueError(f'internal: column generation did not converge in {MAX_COLUMNS} columns')
