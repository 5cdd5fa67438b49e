"""Proved bounds on how long a liveness goal of the UAM hub stays unmet, per closed loop.

The experiment counts a liveness violation when a goal stays unmet longer than the bound
proved for the policy's closed loop: the θ-switched loop of the candidates (model-checked,
``core.verify_switching``), one strategy's loop, or — for the library policy, whose set grows
during the run — :func:`switched_bound` of per-strategy stretches (:func:`restart_waits`):
under θ an unmet stretch spans at most one switch (between two switches every goal is
visited), so it is at most the two largest stretches from a restart added.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix

from rsr_ros.core.check import strategy_loop
from rsr_ros.core.verify_switching import switched_loop
from rsr_ros.errors import VerificationError


def wait_bound(node_state: np.ndarray, src: np.ndarray, dst: np.ndarray, F: np.ndarray) -> int:
    """Longest run of consecutive loop nodes outside F (a goal's worst-case unmet stretch).

    Finite iff the loop, restricted to nodes outside F, is acyclic (which the checker's
    GF F verdict implies here: the environment has no liveness assumptions).
    """
    out = ~F[node_state]
    keep = out[src] & out[dst]
    s, d = src[keep], dst[keep]
    length = out.astype(np.int64)
    for _ in range(len(node_state) + 1):
        nxt = length.copy()
        np.maximum.at(nxt, s, length[d] + 1)
        if np.array_equal(nxt, length):
            return int(length.max(initial=0))
        length = nxt
    raise VerificationError('a goal can stay unmet forever in this loop')


def loop_bounds(domain, strategies, switched: bool) -> list[int]:
    """Per goal: the worst-case minutes unmet, for θ-switching among ``strategies`` (or one)."""
    game, spec = domain.game, domain.spec
    if switched:
        lp = switched_loop(game, spec, strategies, [domain.win] * len(strategies))
        if not lp.ok:
            raise VerificationError(f'switched loop fails: {lp.result.message}')
        return [wait_bound(lp.state, lp.src, lp.dst, F) for F in spec.guarantees]
    ns, src, dst, _bad, _m = strategy_loop(game, spec, strategies[0])
    return [wait_bound(ns, src, dst, F) for F in spec.guarantees]


def restart_waits(domain, strategy, winning) -> list[int]:
    """Per goal F_j: the most consecutive states outside F_j on a play of ``strategy`` started
    in its initial memory at any state of ``winning`` (where θ may switch into it).

    Longest paths in the F_j-free part of the closed loop reached from those starts (explored
    breadth first on the tables, only the reached nodes), in reverse topological order;
    VerificationError if a reached node has no legal output or that part has a cycle (the
    goal could stay unmet forever).
    """
    game, spec = domain.game, domain.spec
    S, E, A = game.delta.shape
    M = strategy.num_memory
    seen = np.zeros(M * S, dtype=bool)
    frontier = strategy.initial_memory * S + np.flatnonzero(np.asarray(winning, dtype=bool))
    seen[frontier] = True
    src, dst = [], []
    while frontier.size:
        m, s = np.divmod(frontier, S)
        k, e = np.nonzero(spec.env_safe[s])                # every allowed input
        m, s = m[k], s[k]
        a = strategy.action[m, s, e].astype(np.int64)
        m2 = strategy.memory[m, s, e].astype(np.int64)
        ok = (a >= 0) & (a < A) & (m2 >= 0) & (m2 < M)
        if not (ok & spec.sys_safe[s, e, np.clip(a, 0, A - 1)]).all():
            raise VerificationError('a strategy reaches a node without a legal output')
        nxt = m2 * S + game.delta[s, e, a]
        src.append(frontier[k])
        dst.append(nxt)
        frontier = np.unique(nxt[~seen[nxt]])
        seen[frontier] = True
    nodes = np.flatnonzero(seen)
    src = np.searchsorted(nodes, np.concatenate(src))
    dst = np.searchsorted(nodes, np.concatenate(dst))
    state = nodes % S
    return [_longest_outside(len(nodes), src, dst, ~np.asarray(F, dtype=bool)[state])
            for F in spec.guarantees]


def _longest_outside(n: int, src, dst, out) -> int:
    """Most nodes on a path within ``out`` (edges src → dst), which must be acyclic."""
    keep = out[src] & out[dst]
    edges = np.unique(src[keep].astype(np.int64) * n + dst[keep])
    s, d = np.divmod(edges, n)
    outdeg = np.bincount(s, minlength=n)
    preds = csr_matrix((np.ones(len(s)), (d, s)), shape=(n, n))    # row v: who points to v
    length = out.astype(np.int64)
    frontier = np.flatnonzero(out & (outdeg == 0))
    done = 0
    while frontier.size:
        done += frontier.size
        rows = preds[frontier]
        who = rows.indices
        np.maximum.at(length, who, np.repeat(length[frontier], np.diff(rows.indptr)) + 1)
        np.subtract.at(outdeg, who, 1)
        frontier = np.unique(who[outdeg[who] == 0])
    if done < int(out.sum()):
        raise VerificationError("a goal can stay unmet forever in a strategy's loop")
    return int(length.max(initial=0))


def switched_bound(waits) -> list[int]:
    """Per goal: the sum of the two largest per-strategy stretches (one if only one strategy)
    — a bound on any unmet stretch under θ-switching among them (see the module)."""
    W = np.sort(np.asarray(waits, dtype=np.int64), axis=0)[::-1]
    return (W[0] + (W[1] if len(W) > 1 else 0)).tolist()


def library_bound(domain, strategies, winning) -> list[int]:
    """Per goal: :func:`switched_bound` of every strategy's :func:`restart_waits` (each
    started in its own W) — the library policy's proved bound over all it ever held."""
    return switched_bound([restart_waits(domain, st, w) for st, w in zip(strategies, winning)])
