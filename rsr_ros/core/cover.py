"""Does ∪S_i cover the simplex P, and how to make it (paper §IV-C, beyond the paper).

* ``coverage_gap``: one LP certifies P ⊆ ∪S_i (or returns the worst uncovered point);
* ``expand``: the Discussion's candidate expansion, with the worst point instead of a
  random one, and a termination argument (docs/polytopes.md);
* ``epsilon_min``: the smallest ε any finite candidate set can ever cover P with;
* ``ConcaveEnvelopeBound`` (and the weaker ``TriangulationBound``): a lower bound on C*(p)
  everywhere on P, from concavity.

An *oracle* is a function ``p -> c`` returning the cost vector c_j = C(ρ*, e_j) of a
strategy ρ* optimal at p, so that C*(p) = c·p (by Assumption 2), e.g. re-synthesis.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import Delaunay

from rsr_ros.core.polytopes import cost_matrix
from rsr_ros.errors import UsageError, VerificationError

#: Absolute tolerance (cost units) on LP optima and on "the oracle is no better here".
COVER_TOL = 1e-7
#: Rounds after which ``expand`` / ``epsilon_min`` give up (each round is one oracle call).
MAX_ROUNDS = 200
#: Barycentric weights above −BARY_TOL count as inside a triangulation cell.
BARY_TOL = 1e-9


def _envelope_lp(rows: np.ndarray, ell: np.ndarray) -> tuple[float, np.ndarray]:
    """Max over p ∈ P of min_k rows[k]·p − ℓ·p, as max t s.t. t <= (rows[k] − ℓ)·p."""
    K, n = rows.shape
    c = np.zeros(n + 1)
    c[-1] = -1.0                                          # minimise −t
    A_ub = np.hstack([-(rows - ell), np.ones((K, 1))])    # t − (c_k − ℓ)·p <= 0
    A_eq = np.append(np.ones(n), 0.0)[None, :]
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(K), A_eq=A_eq, b_eq=[1.0],
                  bounds=[(0, None)] * n + [(None, None)], method='highs')
    if res.status != 0:
        raise VerificationError(f'coverage LP failed: {res.message}')
    p = np.clip(res.x[:n], 0.0, None)
    p /= p.sum()
    return float(np.min(rows @ p) - ell @ p), p


def coverage_gap(C, ell) -> tuple[float, np.ndarray]:
    """(gap, worst_p): gap = max_{p∈P} min_i (C[i] − ℓ)·p; P ⊆ ∪S_i(ε) iff gap <= ε.

    Proof.  (⇒) p ∈ S_i gives (C[i] − ℓ)p <= ε by the last row of (6)–(7), so the min
    over i is <= ε.  (⇐) Let i* = argmin_i C[i]p (a dominating strategy).  Then
    (C[i*] − C[k])p <= 0 for every k, so the first N rows of H_{i*} hold, and, since ℓ·p
    does not depend on i, (C[i*] − ℓ)p = min_i (C[i] − ℓ)p <= ε, the last row.  So
    p ∈ S_{i*}.  Hence P ⊆ ∪S_i iff max_p min_i (C[i] − ℓ)p <= ε, a concave piecewise-
    linear maximisation over P: one LP.  The gap does not depend on ε at all.
    """
    C, ell = cost_matrix(C, ell)
    return _envelope_lp(C, ell)


def covered(C, ell, eps: float, tol: float = COVER_TOL) -> bool:
    """P ⊆ ∪S_i(ε), up to ``tol``."""
    return coverage_gap(C, ell)[0] <= eps + tol


@dataclass
class ExpansionReport:
    """What ``expand`` did: the new candidates and rows, why it stopped, the final gap."""

    candidates: np.ndarray           # all candidates, the given ones first (M×n)
    costs: np.ndarray                # their cost rows (M×n)
    added: list = field(default_factory=list)   # indices (into candidates) of new ones
    reason: str = ''                 # 'covered' | 'no new strategy' | 'max rounds'
    gap: float = float('nan')        # final coverage gap
    worst_p: np.ndarray | None = None
    rounds: int = 0

    @property
    def covered(self) -> bool:
        return self.reason == 'covered'

    def to_dict(self) -> dict:
        return {'reason': self.reason, 'gap': self.gap, 'rounds': self.rounds,
                'worst_p': None if self.worst_p is None else self.worst_p.tolist(),
                'added': [self.candidates[k].tolist() for k in self.added],
                'num_candidates': int(len(self.candidates))}


def expand(C, ell, candidates, eps: float, oracle, max_rounds: int = MAX_ROUNDS,
           tol: float = COVER_TOL) -> ExpansionReport:
    """Add candidates at the worst uncovered point until P ⊆ ∪S_i(ε) or no strategy helps.

    Each round: (gap, p) from the coverage LP; stop 'covered' if gap <= ε + tol.  Else
    c = oracle(p); if c·p >= min_i C[i]·p − tol the optimal strategy at p is no better
    than one we have (in particular c equals an existing row), so the gap at p is
    C*(p) − ℓ·p: intrinsic, ε < ε_min; stop 'no new strategy'.  Otherwise c is a new
    supporting plane of C* (strictly below every row at p): add p and c.  Terminates
    because an oracle over finitely many strategies has finitely many cost vectors and
    none is added twice; for ε >= ε_min it stops 'covered' (docs/polytopes.md).
    """
    C, ell = cost_matrix(C, ell)
    P = np.asarray(candidates, dtype=float).reshape(C.shape)
    rep = ExpansionReport(candidates=P.copy(), costs=C.copy())
    for rep.rounds in range(1, max_rounds + 1):
        rep.gap, rep.worst_p = _envelope_lp(rep.costs, ell)
        if rep.gap <= eps + tol:
            rep.reason = 'covered'
            return rep
        c = np.asarray(oracle(rep.worst_p), dtype=float).reshape(-1)
        if c.shape != ell.shape:
            raise UsageError(f'oracle returned {c.size} costs, expected {ell.size}')
        if c @ rep.worst_p >= np.min(rep.costs @ rep.worst_p) - tol:
            rep.reason = 'no new strategy'
            return rep
        rep.added.append(len(rep.candidates))
        rep.candidates = np.vstack([rep.candidates, rep.worst_p])
        rep.costs = np.vstack([rep.costs, c])
    rep.gap, rep.worst_p = _envelope_lp(rep.costs, ell)
    rep.reason = 'covered' if rep.gap <= eps + tol else 'max rounds'
    return rep


def epsilon_min(ell, oracle, initial_rows=None, max_rounds: int = MAX_ROUNDS,
                tol: float = COVER_TOL) -> tuple[float, np.ndarray, np.ndarray]:
    """(ε_min, p*, rows): ε_min = max_{p∈P} (C*(p) − ℓ·p), by Kelley's cutting planes.

    Every optimal cost vector c_k is a supporting plane of the concave C*, so
    min_k c_k·p >= C*(p): the LP max of min_k c_k·p − ℓ·p is an upper bound, and the
    oracle at its argmax p* gives the lower bound C*(p*) − ℓ·p*.  Stop when they agree
    within ``tol``; otherwise the oracle's vector is strictly below all rows at p*, so
    it is new, and there are finitely many.  No candidate set covers P with ε < ε_min.
    """
    ell = np.asarray(ell, dtype=float).reshape(-1)
    n = ell.size
    rows = (np.empty((0, n)) if initial_rows is None
            else np.asarray(initial_rows, dtype=float).reshape(-1, n))
    if rows.shape[0] == 0:
        rows = np.asarray(oracle(np.full(n, 1.0 / n)), dtype=float).reshape(1, n)
    best, best_p = -np.inf, None
    for _ in range(max_rounds):
        upper, p = _envelope_lp(rows, ell)
        c = np.asarray(oracle(p), dtype=float).reshape(n)
        lower = float(c @ p - ell @ p)
        if lower > best:
            best, best_p = lower, p
        if upper - best <= tol:
            return best, best_p, rows
        rows = np.vstack([rows, c])
    raise VerificationError(f'epsilon_min: no convergence in {max_rounds} rounds '
                            f'(bounds {best:.6g} .. {upper:.6g})')


def _reduced(points: np.ndarray) -> np.ndarray:
    """Simplex points in R^n → R^{n−1} (drop the last coordinate): an affine bijection."""
    return points[..., :-1]


class TriangulationBound:
    """C*(p) >= Σ_k λ_k(p) C*(v_k) for a triangulation of P with exact vertex values.

    C* is concave (a minimum of linear functions), so on each cell it lies above the
    linear interpolant of its vertex values (Jensen).  With only the n corners this is
    ℓ·p, the bound behind Theorem 1; with the corners among the vertices it is always
    >= ℓ·p, since C*(v) >= ℓ·v at every vertex and the interpolant of ℓ·v is ℓ·p.
    """

    def __init__(self, vertices, values):
        V = np.asarray(vertices, dtype=float)
        y = np.asarray(values, dtype=float).reshape(-1)
        if V.ndim != 2 or V.shape[0] != y.size:
            raise UsageError('TriangulationBound: vertices (K×n) and values (K) disagree')
        self.n = V.shape[1]
        corners = np.eye(self.n)
        if not all(np.any(np.all(np.abs(V - e) < BARY_TOL, axis=1)) for e in corners):
            raise UsageError('TriangulationBound: the simplex corners must be vertices')
        # merge duplicates (a candidate at a corner); keep the larger (exact) value
        keep: dict = {}
        for v, val in zip(np.round(V, 12), y):
            key = tuple(v)
            keep[key] = max(keep.get(key, -np.inf), val)
        self.vertices = np.array(list(keep), dtype=float)
        self.values = np.array(list(keep.values()), dtype=float)
        X = _reduced(self.vertices)
        if self.n == 2:
            order = np.argsort(X[:, 0])
            self._x, self._y = X[order, 0], self.values[order]
            self._tri = None
        elif self.n >= 3:
            self._tri = Delaunay(X)
        else:
            self._tri = None

    @classmethod
    def from_candidates(cls, C, ell, candidates) -> 'TriangulationBound':
        """Corners (values ℓ) and candidates (values C[i]·p_i = C*(p_i), ρ*_i optimal there)."""
        C, ell = cost_matrix(C, ell)
        P = np.asarray(candidates, dtype=float).reshape(C.shape)
        V = np.vstack([np.eye(C.shape[1]), P])
        return cls(V, np.concatenate([ell, np.einsum('ij,ij->i', C, P)]))

    def lower(self, p) -> float:
        """The interpolated lower bound on C*(p) at one p ∈ P."""
        p = np.asarray(p, dtype=float).reshape(-1)
        if self.n == 1:
            return float(self.values[0])
        if self._tri is None:
            return float(np.interp(p[0], self._x, self._y))
        x = _reduced(p)
        s = int(self._tri.find_simplex(x, bruteforce=True, tol=BARY_TOL))
        if s < 0:
            raise UsageError(f'p={p.tolist()} is outside the triangulated simplex')
        T = self._tri.transform[s]
        lam = T[:-1] @ (x - T[-1])
        lam = np.append(lam, 1.0 - lam.sum())
        return float(lam @ self.values[self._tri.simplices[s]])


class ConcaveEnvelopeBound:
    """C*(p) >= max{Σ_k λ_k C*(v_k) : Σ_k λ_k v_k = p, λ >= 0}: the concave envelope.

    C* is concave, so every convex combination of known points bounds it from below
    (Jensen); the LP picks the best one (HiGHS).  It is >= any triangulation's interpolant
    of the same values (a triangulation fixes one combination), with no re-synthesis.
    """

    def __init__(self, vertices, values):
        V = np.asarray(vertices, dtype=float)
        y = np.asarray(values, dtype=float).reshape(-1)
        if V.ndim != 2 or V.shape[0] != y.size or not np.all(np.isfinite(y)):
            raise UsageError('ConcaveEnvelopeBound: vertices (K×n) and finite values (K) '
                             'disagree')
        self.n = V.shape[1]
        if not all(np.any(np.all(np.abs(V - e) < BARY_TOL, axis=1)) for e in np.eye(self.n)):
            raise UsageError('ConcaveEnvelopeBound: the simplex corners must be vertices')
        self.vertices, self.values = V, y

    @classmethod
    def from_candidates(cls, C, ell, candidates) -> 'ConcaveEnvelopeBound':
        """Corners (values ℓ) and candidates (values C[i]·p_i = C*(p_i))."""
        C, ell = cost_matrix(C, ell)
        P = np.asarray(candidates, dtype=float).reshape(C.shape)
        return cls(np.vstack([np.eye(C.shape[1]), P]),
                   np.concatenate([ell, np.einsum('ij,ij->i', C, P)]))

    def with_points(self, vertices, values) -> 'ConcaveEnvelopeBound':
        """The bound with more known points (e.g. exact C* at edge midpoints)."""
        return ConcaveEnvelopeBound(np.vstack([self.vertices, vertices]),
                                    np.concatenate([self.values, values]))

    def lower(self, p) -> float:
        """The envelope's value at one p ∈ P (one LP over the K weights)."""
        p = np.asarray(p, dtype=float).reshape(-1)
        if p.shape != (self.n,):
            raise UsageError(f'p={p.tolist()} must have {self.n} entries')
        res = linprog(-self.values, A_eq=self.vertices.T, b_eq=p,
                      bounds=[(0, None)] * len(self.values), method='highs')
        if res.status != 0:
            raise UsageError(f'p={p.tolist()} is outside the simplex of the known points')
        return float(-res.fun)
