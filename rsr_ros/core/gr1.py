"""GR(1) games: controllable predecessor, the nested fixpoint, strategy extraction (§II).

The winning region of (G S_E ∧ ⋀_i GF E_i) → (G S_A ∧ ⋀_j GF F_j) is the nested fixpoint
of Piterman, Pnueli and Sa'ar (Bloem et al., JCSS 2012, eq. (6))

    Z = νZ. ⋀_j μY. ⋁_i νX. (F_j ∧ Cpre(Z)) ∨ Cpre(Y) ∨ (¬E_i ∧ Cpre(X)),

computed here on explicit dense arrays (``rsr_ros.core.game``).  With m = 0 assumptions the
inner disjunction runs over one assumption E = all states, so the X-part drops out.
The strategy keeps a goal counter j (memory = the guarantee pursued) and, per goal,
the rings Y_j^0 ⊂ Y_j^1 ⊂ … and the sets X_{j,r,i} of the last Z iteration.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rsr_ros.core.game import Game, GR1, NO_ACTION, Strategy
from rsr_ros.errors import Unrealizable


def cpre(game: Game, spec: GR1, X: np.ndarray) -> np.ndarray:
    """Cpre(X) = {s | ∀e: env_safe[s,e] → ∃a: sys_safe[s,e,a] ∧ X[δ(s,e,a)]}."""
    G = X[game.delta]
    G &= spec.sys_safe
    # ∃a and ∀e slice by slice: numpy's any/all along a short last axis is ~3× slower
    ok = ~spec.env_safe                                       # [S, E]
    for a in range(G.shape[2]):
        ok |= G[:, :, a]
    out = ok[:, 0].copy()
    for e in range(1, ok.shape[1]):
        out &= ok[:, e]
    return out


class Predecessor:
    """:func:`cpre` of one game and spec, laid out once for the fixpoint's many calls: the
    allowed inputs' decision nodes (s, e) and, column by column, the successor of each
    node's k-th legal output (a node with fewer points at a sentinel outside X).  The same
    sets as :func:`cpre`, from a gather of the legal moves only (~6× fewer entries on the
    service robot's game)."""

    def __init__(self, game: Game, spec: GR1):
        S, E, A = game.delta.shape
        self.S = S
        self.p_state, self.p_input = np.nonzero(spec.env_safe)     # (s, e) lexicographic
        legal = spec.sys_safe[self.p_state, self.p_input]          # [N, A]
        succ = game.delta[self.p_state, self.p_input]
        rank = np.cumsum(legal, axis=1) - 1                        # k of each legal output
        self.cols = []
        for k in range(int(legal.sum(axis=1).max()) if legal.size else 0):
            at = legal & (rank == k)
            col = np.full(len(self.p_state), S, dtype=np.int64)
            rows, outs = np.nonzero(at)
            col[rows] = succ[rows, outs]
            self.cols.append(col)
        self.X = np.zeros(S + 1, dtype=bool)      # X[S]: the sentinel, never in X
        self.table = np.ones((E, S), dtype=bool)  # ∃a per input; True where e is disallowed

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Cpre(X), as :func:`cpre` computes it."""
        ext = self.X
        ext[:self.S] = X
        ok = np.zeros(len(self.p_state), dtype=bool)
        for col in self.cols:
            ok |= ext[col]
        self.table[self.p_input, self.p_state] = ok
        out = self.table[0].copy()
        for row in self.table[1:]:
            out &= row
        return out


def attractor(game: Game, spec: GR1, target: np.ndarray,
              within: np.ndarray | None = None) -> np.ndarray:
    """μY. target ∨ (within ∧ Cpre(Y)): states from which the agent forces a visit to target.

    Plays in which the environment has no allowed input (or violates G S_E) count as reached.
    ``within`` (default: all states) restricts the intermediate states, not the target.
    """
    target = np.asarray(target, dtype=bool)
    within = np.ones_like(target) if within is None else np.asarray(within, dtype=bool)
    Y = target.copy()
    while True:
        Y_next = target | (within & cpre(game, spec, Y))
        if np.array_equal(Y_next, Y):
            return Y
        Y = Y_next


@dataclass
class Solution:
    """The fixpoint's result: ``win`` = Z; ``rings[j][r]`` = Y_j^r (rings[j][0] = ∅);
    ``xs[j][r][i]`` = X_{j,r,i} for r ≥ 1 (xs[j][0] = []), all for the final Z."""

    win: np.ndarray                                  # bool [S]
    rings: list[list[np.ndarray]]                    # [n][R_j + 1] of bool [S]
    xs: list[list[list[np.ndarray]]]                 # [n][R_j + 1][max(m, 1)] of bool [S]
    iterations: int = 0                              # outer (Z) iterations

    @property
    def n(self) -> int:
        return len(self.rings)


def _assumption_sets(game: Game, spec: GR1) -> tuple[np.ndarray, ...]:
    """E_1..E_m, or a single E = all states when m = 0 (so ¬E_i ∧ Cpre(X) is empty)."""
    return spec.assumptions or (np.ones(game.num_states, dtype=bool),)


def _goal_rings(game: Game, spec: GR1, Z: np.ndarray, F: np.ndarray,
                assumptions: tuple[np.ndarray, ...], pre: Predecessor | None = None):
    """μY. ⋁_i νX. (F ∧ Cpre(Z)) ∨ Cpre(Y) ∨ (¬E_i ∧ Cpre(X)) with all rings and X sets
    (``pre``: the game's :class:`Predecessor`, built here if not given)."""
    S = game.num_states
    pre = pre or Predecessor(game, spec)
    reach = F & pre(Z)
    Y = np.zeros(S, dtype=bool)
    rings, xs = [Y], [[]]
    while True:
        base = reach | pre(Y)
        ring_x = []
        for E in assumptions:
            X = np.ones(S, dtype=bool)
            while True:
                X_next = base | (~E & pre(X))
                if np.array_equal(X_next, X):
                    break
                X = X_next
            ring_x.append(X)
        Y_next = np.logical_or.reduce(ring_x)
        if np.array_equal(Y_next, Y):
            return rings, xs
        Y = Y_next
        rings.append(Y)
        xs.append(ring_x)


def solve(game: Game, spec: GR1) -> Solution:
    """Compute Z and the per-goal rings/X sets (for extraction) of the final iteration."""
    spec.validate(game)
    assumptions = _assumption_sets(game, spec)
    pre = Predecessor(game, spec)
    Z = np.ones(game.num_states, dtype=bool)
    iterations = 0
    while True:
        iterations += 1
        all_rings, all_xs = [], []
        Z_next = Z.copy()
        for F in spec.guarantees:
            rings, xs = _goal_rings(game, spec, Z, F, assumptions, pre)
            all_rings.append(rings)
            all_xs.append(xs)
            Z_next &= rings[-1]
        if np.array_equal(Z_next, Z):
            return Solution(win=Z, rings=all_rings, xs=all_xs, iterations=iterations)
        Z = Z_next


def winning_region(game: Game, spec: GR1) -> np.ndarray:
    """bool[S]: the states from which the agent has a strategy satisfying φ."""
    return solve(game, spec).win


def _first_true(mask: np.ndarray) -> np.ndarray:
    """Lowest index along the last axis where mask holds, NO_ACTION where none does."""
    return np.where(mask.any(axis=-1), mask.argmax(axis=-1), NO_ACTION).astype(np.int32)


def synthesize(game: Game, spec: GR1, require_init: bool = True,
               solution: Solution | None = None) -> Strategy:
    """Extract a winning strategy with a goal counter (memory j ∈ 0..n-1).

    With memory j at s ∈ Z after allowed input e (lowest action index on ties):
    s ∈ F_j: move into Z and advance j; otherwise move to a lower ring of Y_j if possible,
    else stay in X_{j,r,i}, where (r, i) is the lexicographically least with s ∈ X_{j,r,i}
    (then s ∉ E_i, so staying forever means the environment violates GF E_i).
    """
    sol = solve(game, spec) if solution is None else solution
    Z = sol.win
    if require_init:
        losing = np.flatnonzero(game.init & ~Z)
        if losing.size:
            raise Unrealizable(f'initial state {game.state_name(int(losing[0]))} is not winning '
                               f'for the agent ({losing.size} of {int(game.init.sum())} '
                               'initial states are losing)')
    S, E, A = game.delta.shape
    n = spec.n
    legal = spec.sys_safe & spec.env_safe[:, :, None]         # [S, E, A]
    to_Z = legal & Z[game.delta]
    action = np.full((n, S, E), NO_ACTION, dtype=np.int32)
    memory = np.zeros((n, S, E), dtype=np.int32)
    for j, F in enumerate(spec.guarantees):
        rings, xs = sol.rings[j], sol.xs[j]
        # ring index r(s) = min r with s ∈ Y_j^r; beyond the last ring for s ∉ Z
        ring = np.full(S, len(rings), dtype=np.int64)
        for r in range(len(rings) - 1, 0, -1):
            ring[rings[r]] = r
        succ_ring = ring[game.delta]                           # [S, E, A]
        choice = np.zeros((S, E, A), dtype=bool)
        decided = np.zeros((S, E), dtype=bool)
        # ρ1: goal reached, move into Z and pursue the next goal
        at_goal = F & Z
        choice[at_goal] = to_Z[at_goal]
        decided[at_goal] = True
        # ρ2: move to a lower ring (per input: whenever some output does)
        down = legal & (succ_ring < ring[:, None, None]) & Z[:, None, None] & ~decided[:, :, None]
        has_down = down.any(axis=2)
        choice |= down
        decided |= has_down
        # ρ3: stay in X_{j,r,i} for the least (r, i) containing s
        for r in range(1, len(rings)):
            in_ring = (ring == r) & Z & ~F
            for i, X in enumerate(xs[r]):
                here = in_ring & X
                in_ring &= ~X
                if not here.any():
                    continue
                stay = legal[here] & X[game.delta[here]] & ~decided[here][:, :, None]
                choice[here] |= stay
        action[j] = _first_true(choice)
        nxt = (j + 1) % n
        memory[j] = np.where(at_goal[:, None], nxt, j)
        action[j][~Z] = NO_ACTION
        action[j][~spec.env_safe] = NO_ACTION
    return Strategy(action=action, memory=memory, initial_memory=0,
                    meta={'kind': 'gr1-counter', 'iterations': sol.iterations})
