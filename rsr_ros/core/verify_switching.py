"""Model checking of the switched closed loop: game × strategies (with memory) × θ (§IV-B).

Nodes are (g, V, i, m): game state, visited set V, active strategy i and its memory m.
From a node, for every env-allowed input e the active strategy plays a = ρ_i(m, g, e)
(no legal a: the node is *bad*), then for every region choice r ∈ {S_1..S_N, none} the
switching rule gives (V', i'); a new strategy (i' ≠ i) starts in its initial memory
(``SwitchedController.switch_many``, the one implementation of that rule).
The runtime information p is abstracted to that nondeterministic region choice, so the
verdict holds for every sequence of beliefs p and whichever S_i τ picks (or its
fallback).  ``rsr_ros.core.check.check_loop`` then decides whether every play satisfies φ.

``demo`` builds a two-goal game where the NAIVE rule (follow the region at once,
``switching.naive_theta``) starves a goal, while θ/τ is verified correct.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from rsr_ros.core.check import check_loop, Lasso, LoopResult
from rsr_ros.core.controller import SwitchedController
from rsr_ros.core.game import Game, GR1, NO_ACTION, Strategy
from rsr_ros.core.switching import naive_theta_many, Tables, theta_many

#: Product sizes up to this many codes use a dense "seen" array during exploration.
DENSE_SEEN_LIMIT = 1 << 25

RULES = {'theta': theta_many, 'naive': naive_theta_many}


@dataclass
class SwitchedLoop:
    """The explored product and its verdict (node k is (state[k], visited[k], active[k],
    memory[k]); edges src → dst; ``result`` from ``check_loop``)."""

    rule: str
    state: np.ndarray
    visited: np.ndarray
    active: np.ndarray
    memory: np.ndarray
    src: np.ndarray
    dst: np.ndarray
    bad: np.ndarray
    init: np.ndarray
    result: LoopResult

    @property
    def ok(self) -> bool:
        return self.result.ok

    @property
    def num_nodes(self) -> int:
        return len(self.state)

    @property
    def num_edges(self) -> int:
        return len(self.src)


def switched_loop(game: Game, spec: GR1, strategies: Sequence[Strategy],
                  winning: Sequence[np.ndarray], rule: str = 'theta',
                  init: np.ndarray | None = None, reset_on_stay: bool = False) -> SwitchedLoop:
    """Explore the closed loop from the initial states and check it against φ.

    ``winning`` are the W_i the switcher believes (claimed regions: a wrong W_i shows up
    as a violation).  Initial nodes: every initial g0 (``init``, default ``game.init``)
    with every i such that g0 ∈ W_i (all i if none), V = full (θ) or ∅ (naive), m = m0_i.
    """
    spec.validate(game)
    S, E, A = game.delta.shape
    tables = Tables(winning, spec.guarantees, reset_on_stay)   # θ's j = i reading
    ctl = SwitchedController(strategies, tables, game)
    step_rule = RULES[rule]
    N, W2 = tables.N, 1 << tables.n
    mem0, M = ctl.initial, ctl.M
    total = N * M * S * W2

    def encode(i, m, g, V):
        return ((i * M + m) * S + g) * W2 + V

    def decode(c):
        V, c = c % W2, c // W2
        g, c = c % S, c // S
        return g, V, c // M, c % M

    g0 = np.flatnonzero(game.init if init is None else np.asarray(init, dtype=bool))
    starts = []
    for g in g0:
        who = np.flatnonzero(tables.winning[:, g]) if tables.winning[:, g].any() else range(N)
        V0 = tables.full if rule == 'theta' else 0
        starts += [encode(int(i), int(mem0[i]), int(g), V0) for i in who]
    starts = np.unique(np.array(starts, dtype=np.int64))
    frontier = starts
    dense = total <= DENSE_SEEN_LIMIT
    seen = np.zeros(total if dense else 0, dtype=bool)
    seen_sorted = np.zeros(0, dtype=np.int64)
    if dense:
        seen[frontier] = True
    else:
        seen_sorted = frontier.copy()
    empty = np.zeros(0, dtype=np.int64)
    all_codes, srcs, dsts, bads = [frontier], [empty], [empty], [empty]
    e_all = np.arange(E)
    regions = np.arange(-1, N)
    while frontier.size:
        g, V, i, m = decode(frontier)
        a, m_all = ctl.move_many(i[:, None], m[:, None], g[:, None], e_all[None])   # [F, E]
        ac = np.clip(a, 0, A - 1)
        legal = (a != NO_ACTION) & spec.sys_safe[g[:, None], e_all[None], ac]
        allowed = spec.env_safe[g]
        bads.append(frontier[(allowed & ~legal).any(axis=1)])
        f, e = np.nonzero(allowed & legal)
        g2 = game.delta[g[f], e, ac[f, e]].astype(np.int64)
        m2 = m_all[f, e].astype(np.int64)
        k = len(f)
        rr = np.repeat(regions, k)                                     # every region choice
        tile = lambda x: np.tile(x, len(regions))                      # noqa: E731
        V3, i3, m3 = ctl.switch_many(tile(V[f]), tile(i[f]), tile(m2), tile(g[f]), tile(g2), rr,
                                     rule=step_rule)
        dst = encode(i3, m3, tile(g2), V3)
        src = tile(frontier[f])
        pair = np.unique(np.stack([src, dst], axis=1), axis=0) if k else np.zeros((0, 2), np.int64)
        srcs.append(pair[:, 0])
        dsts.append(pair[:, 1])
        cand = np.unique(pair[:, 1])
        if dense:
            new = cand[~seen[cand]]
            seen[new] = True
        else:
            new = cand[~np.isin(cand, seen_sorted, assume_unique=True)]
            seen_sorted = np.union1d(seen_sorted, new)
        all_codes.append(new)
        frontier = new
    codes = np.sort(np.concatenate(all_codes))
    src = np.searchsorted(codes, np.concatenate(srcs))
    dst = np.searchsorted(codes, np.concatenate(dsts))
    bad = np.zeros(len(codes), dtype=bool)
    bad[np.searchsorted(codes, np.concatenate(bads))] = True
    init_mask = np.zeros(len(codes), dtype=bool)
    init_mask[np.searchsorted(codes, starts)] = True
    g, V, i, m = decode(codes)
    result = check_loop(spec, g, src, dst, bad, init_mask, state_names=game.state_names)
    return SwitchedLoop(rule, g, V, i, m, src, dst, bad, init_mask, result)


def describe_lasso(game: Game, spec: GR1, loop: SwitchedLoop, lasso: Lasso) -> str:
    """A counterexample as ``state[ρi V={..}] -> … -> (cycle)^ω`` (1-based ρ)."""
    names = list(spec.guarantee_names) or [f'F{j + 1}' for j in range(spec.n)]

    def node(k: int) -> str:
        tag = f'ρ{loop.active[k] + 1}'
        if loop.rule == 'theta':
            tag += ' V={' + ','.join(names[j] for j in range(spec.n)
                                     if loop.visited[k] >> j & 1) + '}'
        return f'{game.state_name(int(loop.state[k]))}[{tag}]'

    head = ' -> '.join(node(k) for k in lasso.prefix)
    if not lasso.cycle:
        return f'{head} (no legal output)'
    cyc = ' -> '.join(node(k) for k in lasso.cycle)
    return f'{head} -> ({cyc})^ω' if head else f'({cyc})^ω'


def missed_goals(spec: GR1, loop: SwitchedLoop, lasso: Lasso) -> list[int]:
    """Guarantees F_j no node of the lasso's cycle visits (empty for a bad-node lasso)."""
    if not lasso.cycle:
        return []
    st = loop.state[np.asarray(lasso.cycle)]
    return [j for j, F in enumerate(spec.guarantees) if not F[st].any()]


# -- the contrast: a two-goal game where naive switching starves a goal ----------------------
def demo():
    """(game, spec, [ρ1, ρ2], [W1, W2]): a hub with a kitchen (F1) and an office (F2).

    ρ1 visits kitchen then office, ρ2 office then kitchen (goal-counter memories, as
    ``gr1.synthesize`` builds).  Both win from every state.  Naively switching whenever
    the region changes restarts the kitchen-first strategy at the hub forever.
    """
    names = ('hub', 'kitchen', 'office')
    HUB, KITCHEN, OFFICE = 0, 1, 2
    TO_KITCHEN, TO_OFFICE = 0, 1
    delta = np.zeros((3, 1, 2), dtype=np.int32)
    delta[HUB, 0] = [KITCHEN, OFFICE]
    delta[KITCHEN, 0] = [HUB, HUB]
    delta[OFFICE, 0] = [HUB, HUB]
    game = Game(delta=delta, init=np.array([True, False, False]), state_names=names,
                input_names=('-',), output_names=('to_kitchen', 'to_office'))
    spec = GR1(env_safe=np.ones((3, 1), bool), sys_safe=np.ones((3, 1, 2), bool),
               guarantees=(np.array([False, True, False]), np.array([False, False, True])),
               guarantee_names=('kitchen', 'office'))
    strategies = []
    for order in ((KITCHEN, OFFICE), (OFFICE, KITCHEN)):     # memory j: seek order[j]
        action = np.zeros((2, 3, 1), dtype=np.int32)
        memory = np.zeros((2, 3, 1), dtype=np.int32)
        for j, target in enumerate(order):
            action[j, HUB, 0] = TO_KITCHEN if target == KITCHEN else TO_OFFICE
            memory[j, :, 0] = j
            memory[j, target, 0] = 1 - j                   # goal reached: seek the other
        strategies.append(Strategy(action=action, memory=memory, initial_memory=0,
                                   meta={'describe': f'{names[order[0]]} first'}))
    winning = [np.ones(3, dtype=bool), np.ones(3, dtype=bool)]
    return game, spec, strategies, winning


def demo_contrast() -> tuple[SwitchedLoop, SwitchedLoop]:
    """(naive loop, θ/τ loop) on ``demo()``: the first fails, the second verifies."""
    game, spec, strategies, winning = demo()
    return (switched_loop(game, spec, strategies, winning, rule='naive'),
            switched_loop(game, spec, strategies, winning, rule='theta'))
