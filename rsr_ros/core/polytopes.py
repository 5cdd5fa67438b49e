"""Polytopes S_i = {p : H_i p <= b_i}, ε, Theorem 1 bounds and the choice τ (paper §IV-A).

Notation (domain-agnostic, all plain arrays): N candidates p_i in the simplex P ⊂ R^n,
the cost matrix ``C[i, j] = C(ρ*_i, e_j)`` (N×n) and ``ell[j] = C*(e_j)`` (n).  Under
Assumption 2 (eq. (5)) ``C(ρ*_i, p) = C[i] @ p``, so every test here is linear in p.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from rsr_ros.errors import UsageError

#: Slack allowed on each row of H_i p <= b_i when testing membership (cost units).
MEMBERSHIP_TOL = 1e-9


def cost_matrix(C, ell=None):
    """C (N×n, finite) and, if given, ℓ (n, finite) as float arrays; UsageError otherwise."""
    C = np.asarray(C, dtype=float)
    if C.ndim != 2 or C.shape[0] == 0 or C.shape[1] == 0:
        raise UsageError(f'cost matrix must be N×n with N, n >= 1, got shape {C.shape}')
    if not np.all(np.isfinite(C)):
        raise UsageError('cost matrix has a non-finite entry')
    if ell is None:
        return C
    ell = np.asarray(ell, dtype=float)
    if ell.shape != (C.shape[1],) or not np.all(np.isfinite(ell)):
        raise UsageError(f'vertex optimum ℓ must be {C.shape[1]} finite numbers, got {ell}')
    return C, ell


def halfspaces(C, ell, eps: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The paper's (H_i, b_i) for i = 1..N, eqs. (6)–(7); H_i is (N+1)×n.

    Row k < N is C[i] − C[k] (row i is the zero row, kept for the paper's shape); the
    last row is C[i] − ℓ.  b_i = [0, …, 0, ε].
    """
    C, ell = cost_matrix(C, ell)
    N = C.shape[0]
    b = np.zeros(N + 1)
    b[-1] = float(eps)                                  # eq. (7)
    return [(np.vstack([C[i] - C, C[i] - ell]), b.copy()) for i in range(N)]  # eq. (6)


def proposition1_epsilon(C, ell, candidates) -> float:
    """Proposition 1's sufficient ε: max_i (C[i]·p_i − ℓ·p_i)."""
    C, ell = cost_matrix(C, ell)
    P = np.asarray(candidates, dtype=float)
    if P.shape != C.shape:
        raise UsageError(f'candidates must be {C.shape[0]}×{C.shape[1]}, got {P.shape}')
    return float(np.max(np.einsum('ij,ij->i', C - ell, P)))


def is_empty(H, b) -> bool:
    """True iff S ∩ P = {p : H p <= b, p >= 0, Σp = 1} is empty (one HiGHS LP)."""
    H = np.asarray(H, dtype=float)
    n = H.shape[1]
    res = linprog(np.zeros(n), A_ub=H, b_ub=np.asarray(b, dtype=float) + MEMBERSHIP_TOL,
                  A_eq=np.ones((1, n)), b_eq=[1.0], bounds=[(0, None)] * n, method='highs')
    return res.status == 2  # 2 = infeasible


def check_epsilon(C, ell, candidates, eps: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The polytopes for ``eps`` after checking that each S_i ∩ P is non-empty.

    Raises UsageError if ``eps`` is below Proposition 1's value (naming the candidate
    whose S_i would miss p_i and the minimum ε) or if an LP finds some S_i ∩ P empty.
    """
    C, ell = cost_matrix(C, ell)
    P = np.asarray(candidates, dtype=float)
    need = proposition1_epsilon(C, ell, P)
    if not np.isfinite(eps) or eps < need - MEMBERSHIP_TOL:
        gaps = np.einsum('ij,ij->i', C - ell, P)
        bad = [f'S_{i + 1}' for i in np.flatnonzero(gaps > eps + MEMBERSHIP_TOL)]
        raise UsageError(f"epsilon={eps} is below Proposition 1's minimum {need:.6g}: "
                         f'{", ".join(bad) or "some S_i"} would not contain its candidate '
                         f'and may be empty')
    polys = halfspaces(C, ell, eps)
    empty = [f'S_{i + 1}' for i, (H, b) in enumerate(polys) if is_empty(H, b)]
    if empty:
        raise UsageError(f'epsilon={eps}: {", ".join(empty)} ∩ P is empty (LP); a candidate '
                         f'strategy is not optimal at its own candidate p_i')
    return polys


def contains(H, b, p, tol: float = MEMBERSHIP_TOL) -> bool:
    """Test p ∈ S = {H p <= b}, each row with slack ``tol``."""
    return bool(np.all(np.asarray(H) @ np.asarray(p, dtype=float) <= np.asarray(b) + tol))


def region_of(polys, p, tol: float = MEMBERSHIP_TOL) -> list[int]:
    """All i (0-based) with p ∈ S_i."""
    return [i for i, (H, b) in enumerate(polys) if contains(H, b, p, tol)]


def bounds(C, i: int, p, eps: float) -> tuple[float, float]:
    """Theorem 1 for p ∈ S_i: C[i]·p − ε <= C*(p) <= C[i]·p (eq. (8) gives the upper)."""
    upper = float(np.asarray(C, dtype=float)[i] @ np.asarray(p, dtype=float))
    return upper - float(eps), upper


def dominating(C, p, allowed=None) -> int:
    """argmin_i C[i]·p over ``allowed`` (bool mask or index list; ties → lowest index)."""
    costs = np.asarray(C, dtype=float) @ np.asarray(p, dtype=float)
    if allowed is not None:
        mask = np.zeros(costs.size, dtype=bool)
        mask[np.asarray(allowed)] = True
        if not mask.any():
            raise UsageError('dominating: no strategy is allowed')
        costs = np.where(mask, costs, np.inf)
    return int(np.argmin(costs))  # argmin returns the first minimiser


class Chooser:
    """τ's polytope test, vectorised: ``first(p) = min{i | p ∈ S_i}`` in one matmul.

    Built from any polytopes (H_i, b_i): all H_i are stacked into one (N·m)×n array, so
    a query is ``H_all @ p <= b_all`` reshaped to N×m.  ``from_costs`` uses the
    structure of (6)–(7) instead (c = C p once; O(N·n) per query) and gives the same
    answer up to rounding.
    """

    def __init__(self, polys, tol: float = MEMBERSHIP_TOL):
        Hs = [np.asarray(H, dtype=float) for H, _ in polys]
        if not Hs or len({H.shape for H in Hs}) != 1:
            raise UsageError('Chooser needs at least one polytope, all H_i of one shape')
        self.N, (self.m, self.n) = len(Hs), Hs[0].shape
        self._H = np.ascontiguousarray(np.vstack(Hs))
        self._b = np.concatenate([np.asarray(b, dtype=float) for _, b in polys]) + tol
        self._C = None

    @classmethod
    def from_costs(cls, C, ell, eps: float, tol: float = MEMBERSHIP_TOL) -> 'Chooser':
        """Chooser for the paper's polytopes without forming them.

        p ∈ S_i iff C[i]p <= min_k C[k]p + tol and (C[i] − ℓ)p <= ε + tol, by (6)–(7).
        """
        C, ell = cost_matrix(C, ell)
        self = cls.__new__(cls)
        self.N, self.n = C.shape
        self.m = self.N + 1
        self._C = np.ascontiguousarray(np.vstack([C, ell]))
        self._eps, self._tol = float(eps), float(tol)
        return self

    def members(self, p) -> np.ndarray:
        """Bool mask of length N: p ∈ S_i."""
        p = np.asarray(p, dtype=float)
        if self._C is not None:
            c = self._C @ p
            cost, lp = c[:-1], c[-1]
            return (cost <= cost.min() + self._tol) & (cost - lp <= self._eps + self._tol)
        return (self._H @ p <= self._b).reshape(self.N, self.m).all(axis=1)

    def first(self, p, allowed=None) -> int | None:
        """min{i | p ∈ S_i (and allowed[i])}, or None if there is none."""
        mask = self.members(p)
        if allowed is not None:
            mask &= np.asarray(allowed, dtype=bool)
        i = int(np.argmax(mask))
        return i if mask[i] else None

    def choose(self, p, allowed=None) -> int:
        """The paper's τ choice min({i | p ∈ S_i} ∪ {N}), 0-based: N−1 when p is in no S_i."""
        i = self.first(p, allowed)
        return self.N - 1 if i is None else i
