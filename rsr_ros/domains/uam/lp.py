"""Exactly optimal UAM strategies: bounded-wait safety games and their occupation LPs.

"Every vertiport is granted within d minutes" is a safety game on the product of the hub
game with per-vertiport wait counters c_i (minutes since the goal F_i last held) capped at
d_i; a strategy that wins it meets every GR(1) goal, so liveness becomes safety.  On its
sure-winning region the request MDP's occupation-measure LP (Puterman 1994, §8.8;
Altman 1999 for the max-of-expectations constraint form) gives the least expected cost
max_i (L_i + q_i·P(full)·H) of the domain's reading.  It is solved exactly by column
generation over deterministic policies (``rsr_ros.core.cmdp``: policy-iteration pricing,
certified upper and lower bounds; strategies already held, ``warm``, can seed it), its
optimal mixture rounded to one deterministic policy by exact evaluation
(``rsr_ros.core.rounding``), and turned into a finite-memory strategy whose memory is the
counters' excess over the hub's age cap.  ``product_lp`` (HiGHS on the sparse LP, with
max-probability derandomisation) is the general reference path, used where a chain is not
unichain.  The worst-case reading is ``rsr_ros.domains.uam.worst_case``.  See docs/uam.md
("Exact synthesis").
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix, vstack

from rsr_ros.core import cmdp, rounding
from rsr_ros.core.game import NO_ACTION, Strategy
from rsr_ros.domains.uam.game import HOLD, NONE

#: LP occupation below this counts as "the LP never goes there".
SUPPORT_TOL = 1e-10
#: Rounding of the optimal mixture: at most this many linearised switch steps, stopped once
#: the deterministic policy is within ROUND_TOL (relative) of the LP value (the first policy
#: below 1e-6 lands anywhere in 1e-9..1e-6 as the last bits of the evaluations move).
ROUND_STEPS, ROUND_TOL = 30, 1e-7
#: The bound search raises d_i for each vertiport whose counter the LP optimum drives to its
#: bound with at least this fraction of the largest such mass (``bound_mass``).
BIND_FRACTION = 0.1
#: The ways to solve the occupation LP: column generation (one policy-iteration step per
#: pricing at smoothed duals, optional warm seeds) rounded on the LP's face (the default);
#: 'cg-cold', the method before (full policy iteration at every pricing, the LP-relaxation
#: rounding), kept for comparison; HiGHS on the sparse LP with max-probability
#: derandomisation (the general reference path).
METHODS = ('cg', 'cg-cold', 'highs')


@dataclass
class Product:
    """The hub game × wait counters: node v = (hub state s, counters c), safe edges only."""

    bounds: np.ndarray      # int [3]: d_i
    state: np.ndarray       # int [V]: hub state of node v
    excess: np.ndarray      # int [V, 3]: c_i - a_i(s) (> 0 only where a_i is capped)
    succ: np.ndarray        # int [V, E, A]: successor node, -1 where a counter exceeds d
    index: dict             # excess tuple -> int [S] node of (s, that excess) or -1
    win: np.ndarray         # bool [V]: the sure-winning region of the safety game
    ok: np.ndarray          # bool [V, E, A]: sys-safe and stays in ``win``


def _excess_tuples(bounds, K):
    r = [range(max(int(d) - K, 0) + 1) for d in bounds]
    return [(x, y, z) for x in r[0] for y in r[1] for z in r[2]]


def build_product(game, spec, fields, hub, bounds) -> Product:
    """The product game with counters bounded by ``bounds`` and its safety fixpoint.

    Nodes are numbered by excess tuple (``_excess_tuples`` order), then hub state.
    """
    bounds = np.asarray(bounds, dtype=np.int64)
    K, a = hub.K, fields['a']
    S, E, A = game.delta.shape
    top = np.maximum(bounds - K, 0)
    # excess x_i > 0 only where a_i is capped at K, and a_i + x_i <= d_i: [x_i, s] per i
    valid = [((np.arange(t + 1)[:, None] == 0) | (a[None, :, i] == K))
             & (a[None, :, i] + np.arange(t + 1)[:, None] <= bounds[i])
             for i, t in enumerate(top)]
    grid = (valid[0][:, None, None] & valid[1][None, :, None]
            & valid[2][None, None, :]).reshape(-1, S)                # [X, S]
    flat = np.flatnonzero(grid)
    table = np.full(grid.shape, -1, dtype=np.int64)
    table.flat[flat] = np.arange(len(flat))
    index = dict(zip(_excess_tuples(bounds, K), table))
    code, state = np.divmod(flat, S)
    excess = np.stack([code // ((top[1] + 1) * (top[2] + 1)),
                       code // (top[2] + 1) % (top[1] + 1), code % (top[2] + 1)], axis=1)
    c = a[state] + excess                                            # [V, 3]
    s2 = game.delta[state]                                           # [V, E, A]
    a2 = a[s2]                                                       # [V, E, A, 3]
    c2 = np.where(a2 == 0, 0, c[:, None, None, :] + 1)
    safe = np.all(c2 <= bounds, axis=3)
    x2 = np.where(safe[..., None], c2 - a2, 0)
    code2 = (x2[..., 0] * (top[1] + 1) + x2[..., 1]) * (top[2] + 1) + x2[..., 2]
    succ = np.where(safe, table[code2, s2], -1)
    sys_ok = spec.sys_safe[state] & (succ >= 0)
    env = spec.env_safe[state]
    win = np.ones(len(state), dtype=bool)
    while True:                                   # greatest fixpoint: ν W. Cpre(W)
        ok = sys_ok & win[np.maximum(succ, 0)]
        new = win & np.all(~env | ok.any(axis=2), axis=1)
        if (new == win).all():
            break
        win = new
    return Product(bounds, state, excess, succ, index, win, ok & win[:, None, None])


def free_product(game, spec, hub) -> Product:
    """The plain hub game as a product without counters: every state safe (no liveness).

    Its LP is the liveness-free lower bound: no strategy at all beats it.
    """
    S = game.num_states
    return Product(np.full(3, hub.K), np.arange(S), np.zeros((S, 3), dtype=np.int64),
                   game.delta.astype(np.int64), {(0, 0, 0): np.arange(S)},
                   np.ones(S, dtype=bool), spec.sys_safe.copy())


def init_node(game, product: Product) -> int:
    """The product node of the empty hub with zero counters (-1 if it loses)."""
    v = int(product.index[(0, 0, 0)][int(np.flatnonzero(game.init)[0])])
    return v if v >= 0 and product.win[v] else -1


def node_of(product: Product, K: int, state, excess) -> np.ndarray:
    """The product nodes of (hub state, counter excess) pairs, -1 where there is none."""
    state, excess = np.asarray(state), np.asarray(excess).reshape(-1, 3)
    top = np.maximum(product.bounds - K, 0)
    inside = np.all((excess >= 0) & (excess <= top), axis=1)
    x = np.where(inside[:, None], excess, 0)
    code = (x[:, 0] * (top[1] + 1) + x[:, 1]) * (top[2] + 1) + x[:, 2]
    table = np.stack([product.index[t] for t in _excess_tuples(product.bounds, K)])
    return np.where(inside, table[code, state], -1)


def effective_q(spec, p) -> np.ndarray:
    """q(e | s) [S, E]: the request distribution, a request at a full hub turned away."""
    q = np.where(spec.env_safe, p[None, :], 0.0)
    q[:, NONE] += np.where(spec.env_safe, 0.0, p[None, :]).sum(1)
    return q


def product_lp(game, spec, fields, hub, product: Product, p):
    """Solve min max_i E_x[n_i + q_i·H·1(full)] over occupation measures on the safe region.

    Returns (value, y [V, E, A] occupation) or (inf, None) where the empty hub loses.
    """
    p = np.asarray(p, dtype=float)
    v0 = init_node(game, product)
    if v0 < 0:
        return float('inf'), None
    V, E, A = product.succ.shape
    q = effective_q(spec, p)[product.state]                          # [V, E]
    mask = product.ok & (q > 0)[:, :, None]
    v_i, e_i, a_i = np.nonzero(mask)
    n = len(v_i)
    dst = product.succ[v_i, e_i, a_i]
    # variables: x(v, e, a) (n of them), then μ(v) (the node's occupation), then t.
    # rows 0..V-1: μ(v) - Σ_{edges into v} x = 0; then per (v, e): Σ_a x - q(e|v) μ(v) = 0
    de_v, de_e = np.nonzero((q > 0) & product.win[:, None])
    row_of = np.full((V, E), -1)
    row_of[de_v, de_e] = V + np.arange(len(de_v))
    rows = np.concatenate([np.arange(V), dst, row_of[v_i, e_i], row_of[de_v, de_e]])
    cols = np.concatenate([n + np.arange(V), np.arange(n), np.arange(n), n + de_v])
    vals = np.concatenate([np.ones(V), -np.ones(n), np.ones(n), -q[de_v, de_e]])
    A_eq = coo_matrix((vals, (rows, cols)), shape=(V + len(de_v), n + V + 1))
    total = coo_matrix(np.r_[np.zeros(n), np.ones(V), 0.0][None, :])
    nq = fields['n'][product.state[v_i]]
    full = (nq.sum(1) >= hub.R).astype(float)
    term = nq.T + np.outer(p[:3] * hub.H, full)
    A_ub = coo_matrix(np.c_[term, np.zeros((3, V)), -np.ones(3)])
    c = np.zeros(n + V + 1)
    c[-1] = 1.0
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(3), A_eq=vstack([A_eq, total]),
                  b_eq=np.r_[np.zeros(V + len(de_v)), 1.0], bounds=(0, None),
                  method='highs-ipm')
    if res.status != 0:
        raise ValueError(f'internal: bounded-wait LP failed at d = {product.bounds.tolist()} '
                         f'({res.message})')
    y = np.zeros((V, E, A))
    y[v_i, e_i, a_i] = res.x[:n]
    return float(res.fun), y


def urgent_policy(fields, product: Product) -> np.ndarray:
    """The safe grant to the vertiport with the largest counter (hold last) [V, E]."""
    c = fields['a'][product.state] + product.excess                  # [V, 3]
    urgency = np.concatenate([c + 1, np.zeros((len(c), 1))], axis=1)  # hold scores 0
    score = np.where(product.ok, urgency[:, None, :], -1.0)
    return np.where(product.ok.any(axis=2), score.argmax(axis=2), NO_ACTION).astype(np.int64)


# -- warm starts: policies of other products and strategies as seeds ---------------------
def seed_policy(fields, K: int, product: Product, state, excess, rows, whole: bool = False):
    """A policy [V, E] on ``product`` that plays ``rows`` [n, E] at the nodes (state, excess)
    and the most urgent safe grant elsewhere (and where a row's action is not allowed here).

    With ``whole``: None unless every given node exists, wins and allows its row (the seed is
    then exactly that policy where it was played).
    """
    v = node_of(product, K, state, excess)
    keep = v >= 0
    keep[keep] = product.win[v[keep]]
    v, rows = v[keep], np.asarray(rows)[keep]
    v, first = np.unique(v, return_index=True)
    rows = rows[first]
    E = rows.shape[1] if rows.ndim == 2 else 0
    ok = (rows >= 0) & product.ok[v[:, None], np.arange(E)[None, :], np.maximum(rows, 0)]
    played = (rows >= 0) & product.ok[v].any(axis=2)
    if whole and (not keep.all() or (played & ~ok).any()):
        return None
    policy = urgent_policy(fields, product)
    policy[v] = np.where(ok, rows, policy[v])
    return policy


def strategy_nodes(game, spec, fields, strategy: Strategy):
    """(state, counter excess [n, 3], action rows [n, E]) of the (memory, state) pairs that
    ``strategy`` reaches from the empty hub in its initial memory, with the wait counters
    c_i of the first play that reaches each pair (breadth first)."""
    S, E = spec.env_safe.shape
    a = fields['a']
    s0 = int(np.flatnonzero(game.init)[0])
    m_of, s_of = [np.array([strategy.initial_memory])], [np.array([s0])]
    c_of = [a[[s0]]]
    seen = np.zeros(strategy.num_memory * S, dtype=bool)
    seen[strategy.initial_memory * S + s0] = True
    m, st, c = m_of[0], s_of[0], c_of[0]
    while len(m):
        act = strategy.action[m, st]                                  # [n, E]
        live = spec.env_safe[st] & (act >= 0)
        i, e = np.nonzero(live)
        s2 = game.delta[st[i], e, act[i, e]]
        m2 = strategy.memory[m[i], st[i], e].astype(np.int64)
        c2 = np.where(a[s2] == 0, 0, c[i] + 1)
        key = m2 * S + s2
        key, first = np.unique(key, return_index=True)
        new = ~seen[key]
        key, first = key[new], first[new]
        seen[key] = True
        m, st, c = key // S, key % S, c2[first]
        m_of.append(m)
        s_of.append(st)
        c_of.append(c)
    m, st, c = np.concatenate(m_of), np.concatenate(s_of), np.concatenate(c_of)
    return st, c - a[st], strategy.action[m, st]


def derandomise(spec, fields, product: Product, y) -> tuple[np.ndarray, int]:
    """A deterministic policy [V, E]: the LP's most used action; elsewhere the most urgent.

    Returns (policy, number of (node, input) pairs where the LP randomises).  Off the LP's
    support a safe grant to the vertiport with the largest counter is played (hold last).
    """
    mass = y.sum(axis=2)
    support = mass > SUPPORT_TOL
    mixed = int(((y > SUPPORT_TOL * np.maximum(mass, 1e-300)[:, :, None]).sum(2) > 1)
                [support].sum())
    policy = np.where(support, y.argmax(axis=2), urgent_policy(fields, product))
    has = product.ok.any(axis=2)
    return np.where(has, policy, NO_ACTION).astype(np.int64), mixed


def product_mdp(game, spec, fields, hub, product: Product, p) -> cmdp.InputMDP:
    """The request MDP on the product's winning nodes, costs n_i + q_i·H·1(full) [V, 3]."""
    p = np.asarray(p, dtype=float)
    n = fields['n'][product.state]
    full = (n.sum(1) >= hub.R).astype(float)
    start = int(product.index[(0, 0, 0)][int(np.flatnonzero(game.init)[0])])
    return cmdp.InputMDP(product.succ, product.ok, effective_q(spec, p)[product.state],
                         n + np.outer(full, p[:3] * hub.H), product.win, start)


def lp_value(game, spec, fields, hub, product: Product, p, method: str = 'cg') -> float:
    """The LP optimum of ``product_lp``, exactly by column generation (HiGHS if multichain)."""
    return solve_product(game, spec, fields, hub, product, p, method)[0]


def solve_product(game, spec, fields, hub, product: Product, p, method: str = 'cg',
                  warm=()):
    """The occupation LP on ``product``: (value, node mass [V], solution for ``round_product``).

    ``cg``/``cg-cold``: column generation (``rsr_ros.core.cmdp``; ``cg`` seeds its master
    with the product policies ``warm``), and where a chain is not unichain, or with
    ``highs``: HiGHS on ``product_lp``.  (inf, None, None) if the empty hub loses.
    """
    if method not in METHODS:
        raise ValueError(f'method must be one of {list(METHODS)}, got {method!r}')
    if init_node(game, product) < 0:
        return float('inf'), None, None
    if method != 'highs':
        try:
            mdp = product_mdp(game, spec, fields, hub, product, p)
            sol = cmdp.solve_minmax(mdp, urgent_policy(fields, product), warm,
                                    cold=method == 'cg-cold')
            mass = sum(w * ev.mass for w, ev in zip(sol.weights, sol.evaluations))
            return sol.value, mass, (method, mdp, sol)
        except cmdp.MultichainError:
            pass                                # not unichain: the general LP below
    val, y = product_lp(game, spec, fields, hub, product, p)
    return val, y.sum(axis=(1, 2)), ('highs', y)


def round_product(spec, fields, product: Product, solution) -> tuple[np.ndarray, int]:
    """(deterministic policy [V, E], slots where the optimal solution randomises).

    Column generation's mixture is rounded by exact evaluation (``rounding.round_mixture``;
    ``cg-cold``: ``rounding.round_mixture_lp``), HiGHS's occupation by ``derandomise``.  Off
    the random slots (inputs of probability 0, losing nodes) the most urgent safe grant is
    played.
    """
    if solution[0] != 'highs':
        kind, mdp, sol = solution
        base = urgent_policy(fields, product)
        how = rounding.round_mixture if kind == 'cg' else rounding.round_mixture_lp
        pol, _ev, mixed = how(mdp, sol, ROUND_STEPS, ROUND_TOL)
        base[mdp.vv, mdp.ee] = pol[mdp.vv, mdp.ee]
        return base, mixed
    return derandomise(spec, fields, product, solution[1])


def exact_policy(game, spec, fields, hub, product: Product, p, method: str = 'cg', warm=()):
    """(LP value, deterministic policy [V, E], slots where the optimal solution randomises):
    ``solve_product`` then ``round_product``.  (inf, None, 0) if the empty hub loses."""
    val, _mass, solution = solve_product(game, spec, fields, hub, product, p, method, warm)
    if solution is None:
        return val, None, 0
    policy, mixed = round_product(spec, fields, product, solution)
    return val, policy, mixed


def bound_mass(fields, product: Product, mass) -> np.ndarray:
    """[3]: the stationary mass at nodes whose counter c_i sits at its bound d_i (there the
    bound forces F_i next minute; zero where raising d_i cannot lower the LP value)."""
    c = fields['a'][product.state] + product.excess
    return np.array([mass[c[:, i] == product.bounds[i]].sum() for i in range(3)])


def to_strategy(game, spec, fields, hub, product: Product, policy, fallback,
                meta: dict) -> Strategy:
    """The hub-game strategy of a product policy: memory = counter excess, plus fallback.

    Memory 0 means "counters = the hub's ages"; a winning node plays ``policy``.  From a
    losing node (only after a switch into this strategy) it plays the GR(1)-winning
    ``fallback`` table in a last memory value until the hub's ages are exact again (all
    below the cap) at a winning node.  The checker verifies the result.
    """
    S, E = spec.env_safe.shape
    starts = product.index[(0, 0, 0)]
    starts = starts[(starts >= 0)]
    starts = starts[product.win[starts]]
    seen = np.zeros(len(product.state), dtype=bool)
    seen[starts] = True
    frontier = starts
    while len(frontier):                        # nodes the policy reaches from memory 0
        pol = policy[frontier]
        nxt = product.succ[frontier[:, None], np.arange(E)[None, :], np.maximum(pol, 0)]
        nxt = nxt[spec.env_safe[product.state[frontier]] & (pol >= 0)]
        nxt = np.unique(nxt[nxt >= 0])
        frontier = nxt[~seen[nxt]]
        seen[frontier] = True
    used = sorted({tuple(x) for x in product.excess[seen].tolist()} | {(0, 0, 0)})
    used.remove((0, 0, 0))
    used = [(0, 0, 0)] + used
    FB = len(used)
    top = np.maximum(product.bounds - hub.K, 0) + 1

    def code(x):                                # an excess vector's index in ``memory_of``
        return (x[..., 0] * top[1] + x[..., 1]) * top[2] + x[..., 2]
    memory_of = np.full(int(np.prod(top)), FB, dtype=np.int64)
    memory_of[code(np.array(used))] = np.arange(FB)
    back = product.index[(0, 0, 0)]
    exact = np.all(fields['a'] < hub.K, axis=1) & (back >= 0)
    exact[exact] = product.win[back[exact]]
    # the fallback table in every memory, then the policy at the winning nodes of used excess
    s2 = game.delta[np.arange(S)[:, None], np.arange(E)[None, :],
                    np.where(fallback >= 0, fallback, HOLD)]
    action = np.repeat(fallback[None].astype(np.int64), FB + 1, axis=0)
    memory = np.repeat(np.where(exact[s2], 0, FB)[None], FB + 1, axis=0)
    m_of = memory_of[code(product.excess)]
    v = np.flatnonzero(product.win & (m_of < FB))
    pol = policy[v]
    nxt = product.succ[v[:, None], np.arange(E)[None, :], np.maximum(pol, 0)]
    action[m_of[v], product.state[v]] = pol
    memory[m_of[v], product.state[v]] = np.where(
        nxt >= 0, memory_of[code(product.excess[np.maximum(nxt, 0)])], FB)
    action = np.where(spec.env_safe[None], action, NO_ACTION)
    memory = np.where(spec.env_safe[None], memory, 0)
    return Strategy(action.astype(np.int32), memory.astype(np.int32), 0, meta=meta)


# -- the two readings' synthesis -----------------------------------------------------------
def raised_bounds(bounds, at_bound, K: int, d_max: int, growth: float) -> np.ndarray:
    """The next bounds: d_i grows by max(1, ceil(growth·(d_i − K))), capped at ``d_max``, for
    each vertiport whose ``at_bound`` mass is at least BIND_FRACTION of the largest (every
    vertiport where none is: the empty hub lost, or the optimum never meets a bound)."""
    bounds = np.asarray(bounds, dtype=np.int64)
    at = np.asarray(at_bound, dtype=float)
    top = at.max() if len(at) else 0.0
    bind = at >= BIND_FRACTION * top if top > SUPPORT_TOL else np.ones(3, dtype=bool)
    step = np.maximum(1, np.ceil(growth * (bounds - K))).astype(np.int64)
    return np.minimum(bounds + bind * step, d_max)


def bounded_wait_search(game, spec, fields, hub, p, lower_bound: float, fallback, evaluate,
                        *, d_start: int, d_max: int, tol: float, stall_tol: float,
                        stall_steps: int, growth: float, method: str = 'cg', warm=()):
    """Raise the wait bounds d = (d_A, d_B, d_C) from ``d_start`` until the LP value meets
    ``lower_bound`` or stops improving, then derandomise the last (least) LP's optimum.

    Each step solves the LP at d and raises the bounds the optimum reaches (``raised_bounds``;
    the LP value never rises with d: a bigger bound only adds winning nodes).  It stops when
    the value is within ``tol`` (relative) of ``lower_bound`` ('met'), when each of the last
    ``stall_steps`` raises lowered it by less than ``stall_tol`` (relative; 'stalled'), or when
    no bound can be raised below ``d_max`` ('cap', a safety cap).  ``evaluate(strategy)`` is
    the exact Markov-chain cost; ``method`` as in ``solve_product``.  With ``cg`` each
    strategy of ``warm`` (hub strategies, e.g. synthesized at other p) seeds the master of the
    first LP whose product admits it whole (``seed_policy``): the values and bounds found do
    not depend on them.  Returns (the strategy, the per-step trace [{d, lp, at_bound}], the
    last step with exact, mixed, memory).
    """
    bounds = np.full(3, d_start, dtype=np.int64)
    trace, values, last = [], [], None
    held = [strategy_nodes(game, spec, fields, st) for st in warm] if method == 'cg' else []
    while True:
        product = build_product(game, spec, fields, hub, bounds)
        fits = [seed_policy(fields, hub.K, product, *h, whole=True) for h in held]
        seeds = [pol for pol in fits if pol is not None]
        held = [h for h, pol in zip(held, fits) if pol is None]
        val, mass, solution = solve_product(game, spec, fields, hub, product, p, method, seeds)
        at = bound_mass(fields, product, mass) if solution is not None else np.zeros(3)
        trace.append({'d': bounds.tolist(), 'lp': None if solution is None else val,
                      'at_bound': at.tolist()})
        if solution is not None:            # once realizable, so are all bigger bounds
            last = (product, solution, val)
            values.append(val)
        recent = values[-stall_steps - 1:]
        if solution is not None and val <= lower_bound * (1 + tol):
            stop = 'met'
        elif len(recent) == stall_steps + 1 and all(
                a - b < stall_tol * b for a, b in zip(recent, recent[1:])):
            stop = 'stalled'
        else:
            new = raised_bounds(bounds, at, hub.K, d_max, growth)
            if (new == bounds).all():
                stop = 'cap'
            else:
                bounds = new
                continue
        break
    if last is None:
        raise ValueError(f'no bounds d up to {d_max} are realizable from the empty hub')
    product, solution, val = last
    policy, mixed = round_product(spec, fields, product, solution)
    st = to_strategy(game, spec, fields, hub, product, policy, fallback,
                     {'kind': 'bounded-wait-lp', 'd': product.bounds.tolist(), 'stop': stop})
    exact = float(evaluate(st))
    trace[-1].update({'exact': exact, 'mixed': mixed, 'memory': st.num_memory})
    st.meta.update({'lp_value': val, 'lower_bound': float(lower_bound),
                    'relative_gap': (exact - lower_bound) / lower_bound if lower_bound > 0
                    else 0.0})
    return st, trace
