"""Rounding an optimal min-max CMDP mixture to one deterministic policy, by exact evaluation.

Column generation (``rsr_ros.core.cmdp``) ends with a mixture of deterministic policies that
attains the LP value; a strategy must play one deterministic policy.  Both roundings start
from the mixture's most used action at each slot and take linearised switch steps: switching
slot (v, e) to action a changes E[cost] by μ(v) q(e|v) (h(s') − h(s)) to first order; a
small program picks a set of switches that minimises the predicted max_k within a trust
radius (moved probability mass), the result is evaluated exactly, the radius doubles on an
improvement and shrinks fourfold otherwise; the best policy evaluated is returned.

* ``round_mixture`` (the default) stays on the *face* of the LP's duals λ: a policy that plays,
  at every slot, an action greedy for the λ-weighted bias of a λ-optimal policy has the least
  λ-weighted gain, the LP value (unichain), and every policy of the optimal mixture plays
  such actions wherever it has mass.  On the face only the balance of the K costs is left to
  fix, so its
  switches (the most useful towards the mixture's cost vector, at most ``MILP_CANDIDATES``)
  are picked by a small mixed-integer program (HiGHS via ``scipy.optimize.milp``, stopped at
  a node limit and a gap, both deterministic), not by an LP whose fractional switches are
  dropped: those were what kept the previous rounding 1e-5 to 1e-4 above the value.
* ``round_mixture_lp`` (the method before, kept as the reference for comparisons): every
  allowed switch, the LP relaxation, fractional switches dropped.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, linprog, milp
from scipy.sparse import coo_matrix, hstack, vstack

from rsr_ros.core.cmdp import Evaluation, InputMDP, MultichainError, PI_TOL, row_min, Solution

#: Occupation below this (relative to the slot's mass) counts as "not played".
SUPPORT_TOL = 1e-10
#: An action is greedy (on the face) when its lookahead is within this (relative) of the
#: least: the tolerance below which policy iteration does not switch.
FACE_TOL = PI_TOL
#: Switches offered to one mixed-integer step: the most useful ones towards the target.
MILP_CANDIDATES = 1000
#: HiGHS stops a step after this many branch-and-bound nodes, or once its incumbent is
#: within this fraction of the current excess over the value (both deterministic); its
#: presolve costs more than it saves on these small programs.
MILP_OPTIONS = {'node_limit': 50, 'mip_rel_gap': 1e-3, 'presolve': False}
#: A trust radius below this (probability mass) moves nothing: the search stops.
RADIUS_MIN = 1e-15
#: The first trust radius, in units of the start's relative excess over the value.
RADIUS_START = 50.0


def occupation(mdp: InputMDP, sol: Solution) -> np.ndarray:
    """The optimal mixture's occupation measure x(v, e, a) [V, E, A]."""
    V, E, A = mdp.succ.shape
    x = np.zeros((V, E, A))
    for wj, pol, ev in zip(sol.weights, sol.policies, sol.evaluations):
        if wj > 0:
            np.add.at(x, (mdp.vv, mdp.ee, pol[mdp.vv, mdp.ee]), wj * ev.mass[mdp.vv] * mdp.w)
    return x


def _start(mdp: InputMDP, sol: Solution, greedy=None, base=None):
    """(start policy, slots where the mixture randomises): the mixture's most used action at
    each played slot (only where it is in ``greedy``), elsewhere ``base`` (default: the
    mixture's heaviest policy)."""
    x = occupation(mdp, sol)
    slot_x = x[mdp.vv, mdp.ee]                                         # [slots, A]
    tot = slot_x.sum(axis=1)
    mixed = int(((slot_x > SUPPORT_TOL * np.maximum(tot, 1e-300)[:, None]).sum(1) > 1)
                [tot > SUPPORT_TOL].sum())
    start = (sol.policies[int(np.argmax(sol.weights))] if base is None else base).copy()
    top = slot_x.argmax(axis=1)
    use = tot > SUPPORT_TOL
    if greedy is not None:
        use &= greedy[np.arange(len(top)), top]
    start[mdp.vv[use], mdp.ee[use]] = top[use]
    return start, mixed


def face(mdp: InputMDP, sol: Solution):
    """(greedy [slots, A], a λ-optimal policy): the actions greedy for the λ-weighted bias of
    the policy that policy iteration at the duals λ reaches from the mixture's heaviest one."""
    j = int(np.argmax(sol.weights))
    try:
        base, ev, _lb = mdp.price(sol.policies[j].copy(), sol.lam, sol.evaluations[j])
    except MultichainError:                 # then the heaviest policy's own bias
        base, ev = sol.policies[j].copy(), sol.evaluations[j]
    Q = mdp.lookahead(ev.bias @ sol.lam)                              # [slots, A]
    least = row_min(Q)[:, None]
    return Q <= least + FACE_TOL * (1.0 + np.abs(least)), base


def _switches(mdp: InputMDP, policy, ev: Evaluation, offered):
    """(slot index k, action, first-order cost change D [n, K], slot mass m) of every
    switch in ``offered`` [slots, A] away from ``policy`` at a slot of positive mass, ordered
    by action, then slot."""
    vv, ee = mdp.vv, mdp.ee
    m = ev.mass[vv] * mdp.w
    cur = policy[vv, ee]
    ok = offered & (np.arange(offered.shape[1])[None, :] != cur[:, None]) & (m > 0)[:, None]
    act, k = np.nonzero(ok.T)
    h_old = ev.bias[mdp.succ[vv[k], ee[k], cur[k]]]
    D = m[k, None] * (ev.bias[mdp.succ[vv[k], ee[k], act]] - h_old)
    return k, act, D, m


def _milp_step(mdp: InputMDP, policy, ev: Evaluation, radius: float, greedy, target, value):
    """The best set of greedy switches for the linearised max_k, as a mixed-integer program.

    Costs are in units of the current excess g = max_k c_k − value, so that HiGHS's
    tolerances and its gap apply to what is left to fix; an offset variable fixed at 1 makes
    ``mip_rel_gap`` a fraction of g.
    """
    k, act, D, m = _switches(mdp, policy, ev, greedy)
    score = (D @ (target - ev.cost)) / m[k]
    useful = np.flatnonzero(score > 0)
    useful = useful[np.argsort(-score[useful], kind='stable')[:MILP_CANDIDATES]]
    k, act, D = k[useful], act[useful], D[useful]
    g = ev.cost.max() - value
    if not len(k) or g <= 0:
        return policy
    slots, slot = np.unique(k, return_inverse=True)
    n, K = len(k), D.shape[1]
    A = vstack([coo_matrix(np.c_[D.T / g, -np.ones(K)]),
                coo_matrix((np.ones(n), (slot, np.arange(n))), shape=(len(slots), n + 1)),
                coo_matrix(np.r_[m[k], 0.0][None, :])])
    A = hstack([A, coo_matrix((A.shape[0], 1))]).tocsr()          # the offset's column
    res = milp(np.r_[np.zeros(n), 1.0, 1.0], integrality=np.r_[np.ones(n), 0, 0],
               bounds=Bounds(np.r_[np.zeros(n), -np.inf, 1.0], np.r_[np.ones(n), np.inf, 1.0]),
               constraints=LinearConstraint(A, -np.inf,
                                            np.r_[(value - ev.cost) / g, np.ones(len(slots)),
                                                  radius]),
               options=MILP_OPTIONS)
    if res.x is None:
        return policy
    take = res.x[:n] > 0.5
    new = policy.copy()
    new[mdp.vv[k[take]], mdp.ee[k[take]]] = act[take]
    return new


def _search(mdp: InputMDP, sol: Solution, start, steps: int, tol: float, step):
    """The trust-region search from ``start`` (and the mixture's own policies) with ``step``
    (policy, evaluation, radius) → policy; returns (best policy, its evaluation)."""
    best_pol, best_ev = start, mdp.evaluate(start)
    for wj, pol, ev in zip(sol.weights, sol.policies, sol.evaluations):
        if wj > 0 and ev.cost.max() < best_ev.cost.max():
            best_pol, best_ev = pol, ev
    target = sol.value
    radius = max(best_ev.cost.max() - target, 0.0) * RADIUS_START / max(target, 1e-300)
    pol, ev = best_pol, best_ev
    for _ in range(steps):
        if best_ev.cost.max() <= target * (1 + tol) or radius <= RADIUS_MIN:
            break
        new = step(pol, ev, radius)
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
    return best_pol, best_ev


def round_mixture(mdp: InputMDP, sol: Solution, steps: int, tol: float):
    """A deterministic policy on the LP's face near the optimal mixture, by exact cost.

    Up to ``steps`` mixed-integer switch steps (``_milp_step``) from the mixture's most used
    greedy action at each slot; stop once within ``tol`` (relative) of the LP value.
    Returns (policy, its evaluation, the number of slots where the mixture randomises).
    """
    greedy, base = face(mdp, sol)
    start, mixed = _start(mdp, sol, greedy, base)
    target = sum(w * e.cost for w, e in zip(sol.weights, sol.evaluations))
    pol, ev = _search(mdp, sol, start, steps, tol, lambda p, e, r: _milp_step(
        mdp, p, e, r, greedy, target, sol.value))
    return pol, ev, mixed


def _lp_step(mdp: InputMDP, policy, ev: Evaluation, radius: float):
    """The linearised best set of single-slot switches (a multiple-choice LP), rounded:
    every allowed switch; its few fractional switches are dropped."""
    k, act, D, m = _switches(mdp, policy, ev, mdp.allowed[mdp.vv, mdp.ee])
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
    new[mdp.vv[k[take]], mdp.ee[k[take]]] = act[take]
    return new


def round_mixture_lp(mdp: InputMDP, sol: Solution, steps: int, tol: float):
    """The previous rounding (reference): LP switch steps over every allowed switch.

    Returns (policy, its evaluation, the number of slots where the mixture randomises).
    """
    start, mixed = _start(mdp, sol)
    pol, ev = _search(mdp, sol, start, steps, tol, lambda p, e, r: _lp_step(mdp, p, e, r))
    return pol, ev, mixed
