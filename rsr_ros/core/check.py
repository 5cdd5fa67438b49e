"""Independent checker of GR(1) closed loops by fair-SCC analysis (not by the fixpoint).

A closed loop is a finite transition system whose nodes carry a game state (for E_i / F_j
membership); its edges are every choice left open (environment inputs, other automata).
A path violates φ iff it reaches a *bad* node (the agent has no legal output for an allowed
input) or eventually stays in a cycle that visits every E_i infinitely often but misses
some F_j.  Such a cycle exists iff, for some j, the subgraph without F_j nodes has a
non-trivial strongly connected component meeting every E_i.  A node without successors
ends a finite play in which the environment broke G S_E: not a violation.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from rsr_ros.core.game import Game, GR1, NO_ACTION, Strategy


@dataclass
class Lasso:
    """A counterexample play: ``prefix`` then ``cycle`` repeated forever (loop-graph nodes).

    ``cycle == []`` means the prefix ends in a bad node.
    """

    prefix: list[int]
    cycle: list[int]


@dataclass
class LoopResult:
    """Outcome of a closed-loop check (``good``: nodes from which every path satisfies φ)."""

    ok: bool
    good: np.ndarray
    counterexample: Lasso | None
    message: str


def _graph(N: int, src: np.ndarray, dst: np.ndarray) -> csr_matrix:
    return csr_matrix((np.ones(len(src)), (src, dst)), shape=(N, N))


def _witness_nodes(spec: GR1, node_state: np.ndarray, src: np.ndarray, dst: np.ndarray):
    """(witness mask, guarantee index per node or -1, SCC labels per guarantee)."""
    N = len(node_state)
    witness = np.zeros(N, dtype=bool)
    which = np.full(N, -1, dtype=np.int64)
    labels_per_goal = []
    for j, F in enumerate(spec.guarantees):
        keep = ~F[node_state]                                  # subgraph without F_j nodes
        e_keep = keep[src] & keep[dst]
        s, d = src[e_keep], dst[e_keep]
        _, labels = connected_components(_graph(N, s, d), directed=True, connection='strong')
        labels = np.where(keep, labels, -1)
        L = int(labels.max()) + 1 if N else 0
        labels_per_goal.append(labels)
        if L == 0:
            continue
        size = np.bincount(labels[keep], minlength=L)
        self_loop = np.zeros(L, dtype=bool)
        self_loop[labels[s[s == d]]] = True
        fair = (size > 1) | self_loop
        for E in spec.assumptions:                             # m = 0: any non-trivial SCC
            fair &= np.bincount(labels[keep], weights=E[node_state[keep]], minlength=L) > 0
        hit = keep & fair[np.maximum(labels, 0)] & ~witness
        which[hit] = j
        witness |= hit
    return witness, which, labels_per_goal


def _bfs(indptr, indices, start: int, goal: np.ndarray, allowed: np.ndarray,
         min_steps: int) -> list[int]:
    """Shortest path start → a goal node through allowed nodes, with ≥ min_steps edges."""
    if min_steps == 0 and goal[start]:
        return [start]
    parent = {start: -1}
    queue = deque([start])
    seen_goal = None
    while queue and seen_goal is None:
        u = queue.popleft()
        for v in indices[indptr[u]:indptr[u + 1]]:
            v = int(v)
            if not allowed[v]:
                continue
            if goal[v]:
                seen_goal = (v, u)
                break
            if v not in parent:
                parent[v] = u
                queue.append(v)
    if seen_goal is None:
        raise RuntimeError('internal: no path inside a strongly connected component')
    v, u = seen_goal
    path = [v]
    while u != -1:
        path.append(u)
        u = parent[u]
    return path[::-1]


def _fair_cycle(spec: GR1, node_state, graph: csr_matrix, scc: np.ndarray, t: int) -> list[int]:
    """A cycle through t inside the SCC ``scc`` visiting every E_i (closing edge → t)."""
    indptr, indices = graph.indptr, graph.indices
    path, cur = [t], t
    for E in spec.assumptions:
        seg = _bfs(indptr, indices, cur, scc & E[node_state], scc, 0)
        path += seg[1:]
        cur = path[-1]
    target = np.zeros(len(scc), dtype=bool)
    target[t] = True
    seg = _bfs(indptr, indices, cur, target, scc, 1)
    return path + seg[1:-1]


def _name(names: Sequence[str], k: int, prefix: str) -> str:
    return names[k] if names else f'{prefix}{k}'


def check_loop(spec: GR1, node_state: np.ndarray, src: np.ndarray, dst: np.ndarray,
               bad: np.ndarray, init: np.ndarray, *,
               state_names: Sequence[str] = ()) -> LoopResult:
    """Check that every path from every init node satisfies φ; see the module docstring."""
    node_state = np.asarray(node_state, dtype=np.int64)
    src = np.asarray(src, dtype=np.int64)
    dst = np.asarray(dst, dtype=np.int64)
    bad = np.asarray(bad, dtype=bool)
    init = np.asarray(init, dtype=bool)
    N = len(node_state)
    if bad.shape != (N,) or init.shape != (N,) or src.shape != dst.shape:
        raise ValueError(f'check_loop: bad/init must have shape ({N},) and src/dst match')
    witness, which, labels = _witness_nodes(spec, node_state, src, dst)
    target = bad | witness
    # reverse reachability from all targets at once, via a virtual node N
    t_idx = np.flatnonzero(target)
    rev = _graph(N + 1, np.concatenate([dst, np.full(t_idx.size, N)]),
                 np.concatenate([src, t_idx]))
    order, pred = breadth_first_order(rev, N, directed=True, return_predecessors=True)
    good = np.ones(N, dtype=bool)
    good[order[order < N]] = False
    failing = np.flatnonzero(init & ~good)
    what = (f'{N} nodes, {src.size} edges, {spec.m} assumption(s), {spec.n} guarantee(s)')
    if failing.size == 0:
        return LoopResult(True, good, None,
                          f'all plays from {int(init.sum())} initial node(s) satisfy φ ({what})')
    st = lambda k: _name(state_names, int(node_state[k]), 's')  # noqa: E731
    k0 = int(failing[0])
    path = [k0]
    while pred[path[-1]] != N:                 # follow the BFS tree toward the nearest target
        path.append(int(pred[path[-1]]))
    t = path[-1]
    if bad[t]:
        return LoopResult(False, good, Lasso(prefix=path, cycle=[]),
                          f'from initial node {k0} (state {st(k0)}) a play reaches node {t} '
                          f'(state {st(t)}) where the agent has no legal output for an '
                          f'allowed input')
    j = int(which[t])
    scc = labels[j] == labels[j][t]
    cycle = _fair_cycle(spec, node_state, _graph(N, src, dst), scc, t)
    gname = _name(spec.guarantee_names, j, 'F')
    states = ' -> '.join(st(k) for k in cycle)
    return LoopResult(False, good, Lasso(prefix=path[:-1], cycle=cycle),
                      f'from initial node {k0} (state {st(k0)}) a fair play can cycle forever '
                      f'through [{states}] without visiting guarantee {gname}')


def strategy_loop(game: Game, spec: GR1, strategy: Strategy):
    """Closed loop of ``strategy`` on ``game``: nodes (memory, state) as k = m·S + s.

    Returns (node_state, src, dst, bad, node_memory); only env-allowed inputs make edges;
    a node is bad if for some allowed input the action is NO_ACTION, not sys_safe, or the
    next memory is out of range.
    """
    spec.validate(game)
    S, E, A = game.delta.shape
    M = strategy.num_memory
    if strategy.action.shape[1:] != (S, E):
        raise ValueError(f'strategy tables must be [M, {S}, {E}], got {strategy.action.shape}')
    act, mem = strategy.action, strategy.memory
    s_idx = np.arange(S)[None, :, None]
    e_idx = np.arange(E)[None, None, :]
    a_c = np.clip(act, 0, max(A - 1, 0))
    legal = ((act != NO_ACTION) & (act >= 0) & (act < A)
             & spec.sys_safe[s_idx, e_idx, a_c] & (mem >= 0) & (mem < M))
    allowed = np.broadcast_to(spec.env_safe[None], (M, S, E))
    bad = (allowed & ~legal).any(axis=2).reshape(M * S)
    edge = allowed & legal
    m_i, s_i, e_i = np.nonzero(edge)
    src = m_i * S + s_i
    dst = mem[m_i, s_i, e_i].astype(np.int64) * S + game.delta[s_i, e_i, a_c[m_i, s_i, e_i]]
    node_state = np.tile(np.arange(S), M)
    node_memory = np.repeat(np.arange(M), S)
    return node_state, src, dst, bad, node_memory


def check_strategy(game: Game, spec: GR1, strategy: Strategy, claimed: np.ndarray) -> LoopResult:
    """Succeed iff from every claimed state (with the initial memory) every play satisfies φ."""
    node_state, src, dst, bad, node_memory = strategy_loop(game, spec, strategy)
    init = (node_memory == strategy.initial_memory) & np.asarray(claimed, dtype=bool)[node_state]
    return check_loop(spec, node_state, src, dst, bad, init, state_names=game.state_names)


def strategy_region(game: Game, spec: GR1, strategy: Strategy) -> np.ndarray:
    """bool[S]: states from which ``strategy`` started in its initial memory wins (W_i)."""
    node_state, src, dst, bad, node_memory = strategy_loop(game, spec, strategy)
    res = check_loop(spec, node_state, src, dst, bad, np.zeros(len(node_state), dtype=bool))
    S = game.num_states
    m0 = strategy.initial_memory
    return res.good[m0 * S:(m0 + 1) * S].copy()


def format_lasso(game: Game, loop_node_state: np.ndarray, lasso: Lasso) -> str:
    """A play as state names: ``a -> b -> (c -> d)^ω``, or ``a -> b -> c (no legal output)``."""
    names = [game.state_name(int(loop_node_state[k])) for k in lasso.prefix]
    text = ' -> '.join(names)
    if not lasso.cycle:
        return f'{text} (no legal output)'
    cyc = ' -> '.join(game.state_name(int(loop_node_state[k])) for k in lasso.cycle)
    return f'{text} -> ({cyc})^ω' if text else f'({cyc})^ω'
