"""The paper's worst-case reading of the UAM cost: C_wc(ρ, p) = max_i q_i·d_i(ρ).

d_i(ρ) is the most consecutive minutes V_i's goal F_i fails on a play from the empty hub
(longest paths in the closed loop's F_i-free part, ``worst_waits``); the optimum is the least
T such that the safety game with bounds d_i = floor(T / q_i) is won from the empty hub,
found by binary search over the values q_i·k (``worst_case_search``).  See docs/uam.md
("Worst-case reading").
"""
from __future__ import annotations

import numpy as np

from rsr_ros.core.check import strategy_loop
from rsr_ros.core.game import Strategy
from rsr_ros.domains.uam.lp import build_product, derandomise, init_node, to_strategy


def worst_waits(game, spec, strategy: Strategy) -> np.ndarray:
    """Compute d_i(ρ), the most consecutive minutes F_i fails on a play from the empty hub.

    Longest paths in the closed loop's F_i-free part (a DAG when ρ wins); inf if unbounded.
    """
    node_state, src, dst, _bad, node_memory = strategy_loop(game, spec, strategy)
    N = len(node_state)
    start = np.flatnonzero(game.init[node_state] & (node_memory == strategy.initial_memory))
    reach = np.zeros(N, dtype=bool)
    reach[start] = True
    while True:
        new = reach.copy()
        new[dst[reach[src]]] = True
        if (new == reach).all():
            break
        reach = new
    out = np.zeros(3)
    for i, F in enumerate(spec.guarantees):
        off = reach & ~F[node_state]
        e = off[src] & off[dst]
        s_e, d_e = src[e], dst[e]
        length = off.astype(np.int64)
        for _ in range(N + 1):
            new = length.copy()
            np.maximum.at(new, d_e, length[s_e] + 1)
            if (new == length).all():
                break
            length = new
        else:
            out[i] = np.inf
            continue
        out[i] = float(length.max()) if off.any() else 0.0
    return out


def worst_case_search(game, spec, fields, hub, p, fallback, d_cap: int):
    """Find min over strategies of max_i q_i·d_i (the paper's worst-case reading).

    Binary search over the value T, each T a safety game with bounds d_i = floor(T / q_i)
    (capped at ``d_cap``); its winner plays the most urgent safe grant.

    Returns (strategy, value T*, bounds).
    """
    q = np.asarray(p, dtype=float)[:3]
    values = sorted({float(qi * k) for qi in q if qi > 0 for k in range(d_cap + 1)})

    def bounds_for(T):
        return np.array([min(int(np.floor(T / qi + 1e-9)), d_cap) if qi > 0 else d_cap
                         for qi in q])

    def wins(T):
        pr = build_product(game, spec, fields, hub, bounds_for(T))
        return pr if init_node(game, pr) >= 0 else None

    lo, hi = 0, len(values) - 1
    if wins(values[hi]) is None:
        raise ValueError(f'no strategy bounds every wait by {d_cap} minutes')
    while lo < hi:
        mid = (lo + hi) // 2
        if wins(values[mid]) is not None:
            hi = mid
        else:
            lo = mid + 1
    T = values[lo]
    pr = wins(T)
    policy, _ = derandomise(spec, fields, pr, np.zeros(pr.succ.shape))
    b = bounds_for(T)
    st = to_strategy(game, spec, fields, hub, pr, policy, fallback,
                     {'kind': 'worst-case', 'bounds': b.tolist(), 'value': T})
    return st, T, b
