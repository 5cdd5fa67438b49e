"""Cost-optimal winning strategies for a given runtime-information vector (§III, problem (2)).

Problem (2) asks for the cheapest strategy among those that satisfy φ.  With a stochastic
environment ``env_prob[s, e]`` (a distribution over the allowed inputs of each state) and
transition costs ``cost[s, e, a]``, the expected cost to reach a target set F is a
stochastic shortest-path (SSP) problem.  Restricting the agent to moves that stay inside
the GR(1) winning region keeps every strategy it can pick correct; inside that region the
agent can force F, so the optimal expected cost is finite there.

The agent sees the input before it moves (§II), so the Bellman equation is

    V(s) = Σ_e P(s, e) · min_a [ cost(s, e, a) + W(δ(s, e, a)) ],   W(t) = 0 if t ∈ F else V(t),

for every state, F states included: at an F state the policy continues to the next visit
of F.  Value iteration from V = ∞ is Bellman–Ford: V_k(s) is the optimal cost within k
steps, it decreases monotonically, and over the finite set of floats it stops changing
after finitely many sweeps, where it is the exact fixed point.  For games whose random
branches never lie on a cycle that avoids F (the service robot: the environment only
branches when the set of searched rooms grows) the number of sweeps is at most the
longest shortest path, in steps.  The greedy policy is then evaluated exactly by one sparse
linear solve, which also proves it proper (the system is singular otherwise).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix, identity
from scipy.sparse.linalg import spsolve

from rsr_ros.core.game import Game, GR1, NO_ACTION, Strategy

#: Outputs whose Q-value is within this relative distance of the minimum count as ties
#: (broken by the lowest output index).  Far below the smallest cycle cost of any domain.
TIE_TOL = 1e-9
#: Value iteration and exact policy evaluation must agree to this relative tolerance.
VALUE_TOL = 1e-7
#: env_prob rows must sum to 1 within this tolerance.
PROB_TOL = 1e-9
#: Value iteration gives up after SWEEPS_PER_STATE · |S| + EXTRA_SWEEPS sweeps.  Sweep k is
#: exact at every state whose optimal play reaches F within k steps on every branch.  Under
#: the premise above (no random branch on a cycle that avoids F) an optimal path to the
#: next visit of F repeats no state, so it has at most |S| steps: |S| sweeps reach the fixed
#: point and one more sees no change (the service robot's 8411 states need at most 66,
#: bench/results.json).  Games outside the premise converge geometrically, until the float
#: iterates repeat; the factor and the extra sweeps (for tiny games) leave them room and
#: only bound the run time.
SWEEPS_PER_STATE = 4
EXTRA_SWEEPS = 10


def _legal_triples(game: Game, spec: GR1, win: np.ndarray):
    """(s, e, a) with e allowed, a allowed and δ(s, e, a) ∈ win, for s ∈ win; sorted."""
    legal = (spec.sys_safe & spec.env_safe[:, :, None] & win[:, None, None]
             & win[game.delta])
    s_i, e_i, a_i = np.nonzero(legal)                       # lexicographic (s, e, a)
    return s_i, e_i, a_i


def optimal_strategy(game: Game, spec: GR1, win: np.ndarray, cost: np.ndarray,
                     env_prob: np.ndarray, target: np.ndarray,
                     max_sweeps: int | None = None) -> tuple[Strategy, np.ndarray]:
    """Minimise the expected cost to the next visit of ``target`` inside ``win``.

    Returns (memoryless strategy, values V[S]); V is ∞ outside ``win``.  The strategy
    is defined at every state of ``win`` for every allowed input, including inputs of
    probability 0, and every move it makes stays in ``win``.
    """
    spec.validate(game)
    S, E, A = game.delta.shape
    win = np.asarray(win, dtype=bool)
    target = np.asarray(target, dtype=bool)
    cost = np.asarray(cost, dtype=float)
    env_prob = np.asarray(env_prob, dtype=float)
    if cost.shape != (S, E, A) or env_prob.shape != (S, E) or win.shape != (S,):
        raise ValueError(f'optimal_strategy: cost must be {(S, E, A)}, env_prob {(S, E)}, '
                         f'win {(S,)}; got {cost.shape}, {env_prob.shape}, {win.shape}')
    _check_probabilities(spec, env_prob, win)

    s_i, e_i, a_i = _legal_triples(game, spec, win)
    succ = game.delta[s_i, e_i, a_i].astype(np.int64)
    c = cost[s_i, e_i, a_i]
    if np.any(c < 0) or not np.all(np.isfinite(c)):
        raise ValueError('optimal_strategy: transition costs must be finite and non-negative')
    pair = s_i.astype(np.int64) * E + e_i                     # decision node (s, e)
    starts = np.flatnonzero(np.r_[True, pair[1:] != pair[:-1]])
    pairs = pair[starts]
    p_state, p_input = pairs // E, pairs % E
    missing = win[:, None] & spec.env_safe
    missing[p_state, p_input] = False
    if missing.any():
        s0, e0 = map(int, np.argwhere(missing)[0])
        raise ValueError(f'optimal_strategy: state {game.state_name(s0)} is in win but has no '
                         f'output into win after input {e0} (win is not a winning region)')
    prob = env_prob[p_state, p_input]
    live = prob > 0

    limit = max_sweeps if max_sweeps is not None else SWEEPS_PER_STATE * S + EXTRA_SWEEPS
    V = np.full(S, np.inf)
    has_input = spec.env_safe.any(axis=1)
    V[win & ~has_input] = 0.0                                 # G S_E already violated
    sweep = _Sweep(S, E, win, target, succ, c, starts, p_state, p_input, prob, live)
    V_new = sweep(V)                # the first sweep in full, then only where it can change
    sweeps = 1
    while (changed := np.flatnonzero(V_new != V)).size:
        V = V_new
        if sweeps > limit:
            raise RuntimeError(f'value iteration did not converge within {limit} sweeps')
        sweeps += 1
        V_new = sweep.update(V, changed)
    bad = np.flatnonzero(win & ~np.isfinite(V))
    if bad.size:
        raise ValueError(f'optimal_strategy: target unreachable from winning state '
                         f'{game.state_name(int(bad[0]))} under env_prob')

    # greedy policy, lowest output index among (near-)ties
    q = c + np.where(target[succ], 0.0, V[succ])
    U = np.minimum.reduceat(q, starts)
    group = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(q)]))
    is_min = q <= U[group] + TIE_TOL * (1.0 + np.abs(U[group]))
    first = np.flatnonzero(is_min)
    _, idx = np.unique(group[first], return_index=True)
    chosen = first[idx]                                       # one triple per decision node
    action = np.full((S, E), NO_ACTION, dtype=np.int32)
    action[s_i[chosen], e_i[chosen]] = a_i[chosen]

    V_exact = _evaluate(S, win, target, s_i[chosen], prob, c[chosen], succ[chosen])
    ok = np.isclose(V_exact[win], V[win], rtol=VALUE_TOL, atol=VALUE_TOL)
    if not ok.all():
        s0 = int(np.flatnonzero(win)[np.argmin(ok)])
        raise RuntimeError(f'greedy policy value {V_exact[s0]} differs from the Bellman '
                           f'value {V[s0]} at {game.state_name(s0)}')
    init = np.flatnonzero(game.init)
    meta = {'kind': 'ssp-optimal', 'sweeps': sweeps,
            'value': float(V[init[0]]) if init.size else float('nan')}
    return Strategy.memoryless(action, meta=meta), V


class _Sweep:
    """One Bellman sweep V -> V_new on fixed arrays, laid out for speed: the decision nodes'
    outputs as columns (the k-th legal output of every node; a node with fewer points at a
    state of value ∞) and the nodes' contributions as a dense [E, S] table.  The floats are
    those of the plain form — min over the outputs of cost + W(successor), then
    V_new(s) = ((0 + P·U(s, e_0)) + P·U(s, e_1)) + … in input order — as min is exact and
    adding an absent input's 0.0 changes no sum.

    :meth:`update` is the same sweep where only the states ``changed`` since the last one
    can make a difference: it recomputes the nodes with such a successor (a reverse index)
    and the states of those nodes, with the same floats, and copies every other value
    (Bellman–Ford's frontier: late sweeps touch a few states, not all of S)."""

    def __init__(self, S, E, win, target, succ, c, starts, p_state, p_input, prob, live):
        counts = np.diff(np.r_[starts, len(succ)])
        self.S = S
        self.targets = np.flatnonzero(target)
        self.losing = np.flatnonzero(~win)
        self.cols = []              # (successor or S, cost or 0.0) of each node's k-th output
        for k in range(int(counts.max()) if counts.size else 0):
            has = counts > k
            at = np.where(has, starts + k, 0)
            self.cols.append((np.where(has, succ[at], S), np.where(has, c[at], 0.0)))
        self.nodes, self.p_state, self.p_input = len(starts), p_state, p_input
        # prob · U where the input is live, 0 elsewhere (prob = 0 there: no 0 · ∞)
        self.prob, self.dead = prob, (None if live.all() else ~live)
        self.table = np.zeros((E, S))        # contributions by input: rows contiguous
        self.W = np.empty(S + 1)
        self.W[S] = np.inf          # the padding's successor: never the minimum
        # reverse index: the nodes with an output into state t are
        # rev_nodes[rev_ptr[t]:rev_ptr[t + 1]] (a node once per output: marked, not summed)
        to = np.concatenate([col for col, _ in self.cols]) if self.cols else \
            np.zeros(0, dtype=np.int64)
        node = np.tile(np.arange(self.nodes), len(self.cols))
        order = np.argsort(to, kind='stable')
        self.rev_nodes = node[order]
        self.rev_ptr = np.searchsorted(to[order], np.arange(S + 2))
        self.is_target = np.asarray(target, dtype=bool)
        self._mark = np.zeros(self.nodes, dtype=bool)

    def __call__(self, V: np.ndarray) -> np.ndarray:
        W = self.W
        W[:self.S] = V
        W[self.targets] = 0.0       # W(t) = 0 at the target, V(t) elsewhere
        U = np.full(self.nodes, np.inf) if not self.cols else None
        for succ, cost in self.cols:
            q = cost + W[succ]
            U = q if U is None else np.minimum(U, q, out=U)
        if self.dead is not None:
            U[self.dead] = 0.0
        U *= self.prob
        self.table[self.p_input, self.p_state] = U
        V_new = self.table[0].copy()
        for row in self.table[1:]:
            V_new += row
        V_new[self.losing] = np.inf
        return V_new

    def update(self, V: np.ndarray, changed: np.ndarray) -> np.ndarray:
        """``self(V)`` when the last sweep (``self`` or ``update``) returned ``V`` and
        changed only the states ``changed`` (sorted indices)."""
        V_new = V.copy()
        moved = changed[~self.is_target[changed]]       # W(t) = 0 at a target: no change
        if not moved.size:
            return V_new
        W = self.W
        W[moved] = V[moved]
        lo, hi = self.rev_ptr[moved], self.rev_ptr[moved + 1]
        lengths = hi - lo
        total = int(lengths.sum())
        if not total:
            return V_new
        # the concatenation of rev_nodes[lo:hi] for every moved state, without a loop
        offsets = np.repeat(lo - np.cumsum(lengths) + lengths, lengths) + np.arange(total)
        self._mark[self.rev_nodes[offsets]] = True
        nodes = np.flatnonzero(self._mark)
        self._mark[nodes] = False
        U = None
        for succ, cost in self.cols:
            q = cost[nodes] + W[succ[nodes]]
            U = q if U is None else np.minimum(U, q, out=U)
        if self.dead is not None:
            U[self.dead[nodes]] = 0.0
        U *= self.prob[nodes]
        self.table[self.p_input[nodes], self.p_state[nodes]] = U
        states = self.p_state[nodes]                    # non-decreasing: nodes are (s, e)
        states = states[np.r_[True, states[1:] != states[:-1]]]
        values = self.table[0, states]                  # a copy (fancy indexing)
        for row in self.table[1:]:
            values += row[states]
        V_new[states] = values
        return V_new


def _check_probabilities(spec: GR1, env_prob: np.ndarray, win: np.ndarray) -> None:
    if np.any(env_prob < 0) or not np.all(np.isfinite(env_prob)):
        raise ValueError('env_prob must be finite and non-negative')
    if np.any(env_prob[~spec.env_safe] > 0):
        raise ValueError('env_prob gives positive probability to a disallowed input')
    rows = win & spec.env_safe.any(axis=1)
    total = env_prob[rows].sum(axis=1)
    if np.any(np.abs(total - 1.0) > PROB_TOL):
        raise ValueError('env_prob rows of winning states must sum to 1')


def _evaluate(S: int, win, target, src, prob, c, succ) -> np.ndarray:
    """Exact expected cost to the next F visit of a memoryless policy: (I − M) V = r."""
    states = np.flatnonzero(win)
    local = np.full(S, -1, dtype=np.int64)
    local[states] = np.arange(states.size)
    r = np.bincount(local[src], weights=prob * c, minlength=states.size)
    keep = ~target[succ] & (prob > 0)
    M = csr_matrix((prob[keep], (local[src[keep]], local[succ[keep]])),
                   shape=(states.size, states.size))
    x = spsolve((identity(states.size, format='csc') - M).tocsc(), r)
    V = np.full(S, np.inf)
    V[states] = x
    return V
