"""min over stationary policies of max_k E[cost_k]: exact column generation, then rounding.

The MDP has the game's shape: at node v an input e arrives with probability q(e | v), then
an allowed action a moves to succ(v, e, a).  The occupation-measure LP min t, c_k·x ≤ t over
stationary measures x (Puterman 1994 §8.8; Altman 1999 for the max of expectations) is solved
by Dantzig–Wolfe column generation: its feasible set is the convex hull of the deterministic
policies' measures, so the master is an LP over policies' cost vectors (K rows), and its
pricing problem, min over policies of λ·c at the master's duals λ, is an average-cost MDP
solved exactly by policy iteration (one sparse LU per step).  Both sides are certified: the
master value is the cost of a mixture of evaluated policies (an upper bound), and any bias h
gives the lower bound min_v (λ·C(v) + Σ_e q(e|v) min_a h(succ) − h(v)) (LP duality), so the
loop stops when they meet.  The optimal mixture is then rounded to one deterministic policy by
an exact-evaluation local search (``round_mixture``).  Unichain policies are assumed (every
allowed policy reaches ``start`` from every node); a singular or inconsistent chain raises
:class:`MultichainError` so that a caller can fall back to a general LP solver.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix, csc_matrix, vstack
from scipy.sparse.linalg import splu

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
#: Occupation below this (relative to the slot's mass) counts as "not played".
SUPPORT_TOL = 1e-10
#: Most columns (policies) the master may collect, and policy-iteration steps per pricing.
MAX_COLUMNS, MAX_PI_STEPS = 200, 500
#: HiGHS's tightest feasibility tolerances for the (tiny) master LP.
MASTER_OPTIONS = {'primal_feasibility_tolerance': 1e-10, 'dual_feasibility_tolerance': 1e-10}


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
        if not self.allowed[self.vv, self.ee].any(axis=1).all():
            raise ValueError('internal: a live node has an input without an allowed action')
        if self.index[self.start] < 0:
            raise ValueError('internal: the start node is not live')

    def evaluate(self, policy) -> Evaluation:
        """Gain, biases and stationary distribution of a deterministic policy [V, E]."""
        N, j0 = len(self.nodes), self.index[self.start]
        dst = self.index[self.succ[self.vv, self.ee, policy[self.vv, self.ee]]]
        src = self.index[self.vv]
        # (I − P) with the start's column replaced by ones: [h without h(start), g] solves it
        rows = np.concatenate([np.arange(N), src])
        cols = np.concatenate([np.arange(N), dst])
        vals = np.concatenate([np.ones(N), -self.w])
        keep = cols != j0
        M = csc_matrix((np.concatenate([vals[keep], np.ones(N)]),
                        (np.concatenate([rows[keep], np.arange(N)]),
                         np.concatenate([cols[keep], np.full(N, j0)]))), shape=(N, N))
        try:
            lu = splu(M)
        except RuntimeError as exc:                                  # exactly singular
            raise MultichainError(f'policy chain is not unichain ({exc})') from None
        sol = lu.solve(self.cost[self.nodes])
        gain = sol[j0].copy()
        e0 = np.zeros(N)
        e0[j0] = 1.0
        pi = lu.solve(e0, trans='T')                                  # π M = e_start
        P = coo_matrix((self.w, (src, dst)), shape=(N, N)).tocsr()
        if (not np.all(np.isfinite(pi)) or pi.min() < -CHAIN_TOL
                or np.abs(P.T @ pi - pi).max() > CHAIN_TOL):
            raise MultichainError('policy chain is not unichain (inconsistent stationary '
                                  'distribution)')
        pi = np.maximum(pi, 0.0)
        bias = np.zeros((len(self.succ), self.cost.shape[1]))
        bias[self.nodes] = sol
        bias[self.start] = 0.0
        mass = np.zeros(len(self.succ))
        mass[self.nodes] = pi / pi.sum()
        cost = mass[self.nodes] @ self.cost[self.nodes]
        if np.abs(cost - gain).max() > CHAIN_TOL * max(1.0, np.abs(gain).max()):
            raise MultichainError('policy chain is not unichain (gain and stationary cost '
                                  'disagree)')
        return Evaluation(cost, bias, mass)

    def _lookahead(self, h) -> np.ndarray:
        """h(succ(v, e, a)) where allowed, +inf elsewhere [V, E, A]."""
        return np.where(self.allowed, h[np.maximum(self.succ, 0)], np.inf)

    def improve(self, policy, h) -> tuple[np.ndarray, int]:
        """One policy-iteration improvement on bias h; returns (policy, number of changes)."""
        Q = self._lookahead(h)
        vv, ee = self.vv, self.ee
        cur = Q[vv, ee, policy[vv, ee]]
        best = Q[vv, ee].min(axis=1)
        better = best < cur - PI_TOL * (1.0 + np.abs(cur))
        new = policy.copy()
        new[vv[better], ee[better]] = Q[vv[better], ee[better]].argmin(axis=1)
        return new, int(better.sum())

    def lower_bound(self, h, lam) -> float:
        """min_v (λ·C(v) + Σ_e q(e|v) min_a h(succ) − h(v)): a dual-feasible gain (LP duality)."""
        Q = self._lookahead(h)[self.vv, self.ee].min(axis=1)
        Th = self.cost @ lam
        np.add.at(Th, self.vv, self.w * Q)
        return float((Th - h)[self.nodes].min())

    def price(self, policy, lam):
        """Policy iteration on λ·cost from ``policy``: (policy, evaluation, lower bound)."""
        for _ in range(MAX_PI_STEPS):
            ev = self.evaluate(policy)
            h = ev.bias @ lam
            policy, changes = self.improve(policy, h)
            if changes == 0:
                return policy, ev, self.lower_bound(h, lam)
        raise ValueError(f'internal: policy iteration did not stop in {MAX_PI_STEPS} steps')

    def valid(self, policy) -> bool:
        """Every random slot plays an allowed action."""
        return bool(self.allowed[self.vv, self.ee, policy[self.vv, self.ee]].all())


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


def solve_minmax(mdp: InputMDP, policy) -> Solution:
    """The occupation LP's optimum by column generation, starting from an allowed ``policy``."""
    K = mdp.cost.shape[1]
    lam = np.full(K, 1.0 / K)
    policies, evals, lower, value, weights = [], [], -np.inf, np.inf, None
    for _ in range(MAX_COLUMNS):
        policy, ev, lb = mdp.price(policy, lam)
        lower = max(lower, lb)
        slots = policy[mdp.vv, mdp.ee]
        if evals and (lam @ ev.cost >= value - CG_TOL * max(abs(value), 1e-300)
                      or any((q[mdp.vv, mdp.ee] == slots).all() for q in policies)):
            if value - lower <= CG_STALL_TOL * max(abs(value), 1e-300):
                return Solution(value, lower, lam, weights, policies, evals)
            raise ValueError(f'internal: column generation stalled {value - lower:.3g} above '
                             'its lower bound')
        policies.append(policy.copy())
        evals.append(ev)
        value, weights, lam = _master([e.cost for e in evals])
        if value - lower <= CG_TOL * max(abs(value), 1e-300):
            return Solution(value, lower, lam, weights, policies, evals)
    raise ValueError(f'internal: column generation did not converge in {MAX_COLUMNS} columns')


def occupation(mdp: InputMDP, sol: Solution) -> np.ndarray:
    """The optimal mixture's occupation measure x(v, e, a) [V, E, A]."""
    V, E, A = mdp.succ.shape
    x = np.zeros((V, E, A))
    for wj, pol, ev in zip(sol.weights, sol.policies, sol.evaluations):
        if wj > 0:
            np.add.at(x, (mdp.vv, mdp.ee, pol[mdp.vv, mdp.ee]), wj * ev.mass[mdp.vv] * mdp.w)
    return x


def _switch_step(mdp: InputMDP, policy, ev: Evaluation, radius: float):
    """The linearised best set of single-slot switches (a multiple-choice LP), rounded.

    Switching slot (v, e) to action a changes E[cost] by ≈ μ(v) q(e|v) (h(s') − h(s)) (exact
    to first order in the moved mass); the LP picks switches that minimise the max of the
    predicted costs, moving at most ``radius`` probability mass; its few fractional switches
    are dropped.
    """
    vv, ee = mdp.vv, mdp.ee
    m = ev.mass[vv] * mdp.w
    cur = policy[vv, ee]
    h_old = ev.bias[mdp.succ[vv, ee, cur]]
    cand = [np.flatnonzero(mdp.allowed[vv, ee, a] & (cur != a) & (m > 0))
            for a in range(mdp.succ.shape[2])]
    k = np.concatenate(cand)
    act = np.concatenate([np.full(len(c), a) for a, c in enumerate(cand)])
    D = m[k, None] * (ev.bias[mdp.succ[vv[k], ee[k], act]] - h_old[k])   # [n, K]
    live = np.abs(D).max(axis=1) > 0
    k, act, D = k[live], act[live], D[live]
    if not len(k):
        return policy
    slots, slot = np.unique(k, return_inverse=True)
    n, K = len(k), D.shape[1]
    A_ub = vstack([coo_matrix(np.c_[D.T, -np.ones(K)]),
                   coo_matrix((np.ones(n), (slot, np.arange(n))), shape=(len(slots), n + 1)),
                   coo_matrix(np.r_[m[k], 0.0][None, :])])
    res = linprog(np.r_[np.zeros(n), 1.0], A_ub=A_ub,
                  b_ub=np.r_[-ev.cost, np.ones(len(slots)), radius], bounds=(0, None),
                  method='highs')
    if res.status != 0:
        return policy
    take = res.x[:n] > 0.5
    new = policy.copy()
    new[vv[k[take]], ee[k[take]]] = act[take]
    return new


def round_mixture(mdp: InputMDP, sol: Solution, steps: int, tol: float):
    """A deterministic policy near the optimal mixture, by exact cost (max_k E[cost_k]).

    Start: the mixture's most used action at every slot (its heaviest policy where it puts no
    mass); candidates: that and every policy in the mixture.  Then up to ``steps`` linearised
    switch steps (``_switch_step``) with a trust radius that doubles on an exact improvement
    and shrinks fourfold otherwise; stop once within ``tol`` (relative) of the LP value.

    Returns (policy, its evaluation, the number of slots where the mixture randomises).
    """
    x = occupation(mdp, sol)
    vv, ee = mdp.vv, mdp.ee
    slot_x = x[vv, ee]                                                 # [slots, A]
    tot = slot_x.sum(axis=1)
    mixed = int(((slot_x > SUPPORT_TOL * np.maximum(tot, 1e-300)[:, None]).sum(1) > 1)
                [tot > SUPPORT_TOL].sum())
    heavy = sol.policies[int(np.argmax(sol.weights))]
    start = heavy.copy()
    played = tot > SUPPORT_TOL
    start[vv[played], ee[played]] = slot_x[played].argmax(axis=1)
    best_pol, best_ev = start, mdp.evaluate(start)
    for wj, pol, ev in zip(sol.weights, sol.policies, sol.evaluations):
        if wj > 0 and ev.cost.max() < best_ev.cost.max():
            best_pol, best_ev = pol, ev
    target = sol.value
    radius = max(best_ev.cost.max() - target, 0.0) * 50.0 / max(target, 1e-300)
    pol, ev = best_pol, best_ev
    for _ in range(steps):
        if best_ev.cost.max() <= target * (1 + tol) or radius <= 1e-15:
            break
        new = _switch_step(mdp, pol, ev, radius)
        if (new == pol).all():
            radius /= 4.0
            continue
        new_ev = mdp.evaluate(new)
        if new_ev.cost.max() < best_ev.cost.max():
            best_pol, best_ev = new, new_ev
            radius *= 2.0
        else:
            radius /= 4.0
        pol, ev = new, new_ev                   # explore on from the new policy either way
    return best_pol, best_ev, mixed
