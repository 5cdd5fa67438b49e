"""Symbolic GR(1) synthesis on BDDs (CUDD via ``dd``): the nested fixpoint, strategies.

The winning region of (G ρ_e ∧ ⋀_i GF E_i) → (G ρ_s ∧ ⋀_j GF F_j) is the fixpoint of
Piterman, Pnueli and Sa'ar (Bloem et al., JCSS 2012, eq. (6)), in slugs' transition-based
form so liveness may read next-state variables (Ehlers & Raman, slugs, CAV 2016):

    Z = νZ. ⋀_j μY. ⋁_i νX. cox((F_j ∧ Z') ∨ Y' ∨ (¬E_i ∧ X'))
    cox(T) = ∀x'. ρ_e → ∃y'. ρ_s ∧ T           (x inputs, y outputs, ' next state)

For state-only F_j, E_i this is the explicit solver's (``rsr_ros.core.gr1``) fixpoint.
Optimisations (each sound, see docs/gr1_symbolic.md):
- ∃y' distributes over ∨, so S(T) = ∃y'. ρ_s ∧ T is computed once per term with CUDD's
  and-abstract (``and_exists``) and the ∀x' with its dual (``or_forall``): one fused
  operation each, no ρ_s ∧ T or implication built;  S(F_j ∧ Z') once per Z, S(Y') once per Y.
- Gauss–Seidel on Z: goal j uses Z already cut by goals < j; a goal is recomputed only when
  Z changed since its last pass; the outer loop stops when every goal saw the current Z.
- Safety first: the outer ν starts from the safety region νW. cox(W') ⊇ Z, and a fresh νX
  from it too (every X, Y lies inside it), not from TRUE.
- Fixpoint recycling: νX for (j, ring r, i) starts from its value in the previous pass
  (an upper bound that is a post-fixpoint, since Z only shrinks).
- μY stops once Y ⊇ Z (the goal cannot cut Z further; the rings already cover Z).
Initial states follow slugs' default: realizable iff ∀x. θ_e(x) → ∃y. θ_s(x, y) ∧ Z(x, y).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import time

from rsr_ros.core.symbolic.encode import (and_exists, decode, encode, Encoding, freeze_order,
                                          or_forall)
from rsr_ros.core.symbolic.spec import SymbolicSpec
from rsr_ros.errors import Unrealizable, UsageError

#: Largest explicit strategy (nodes = state × goal counter) that export_strategy writes.
MAX_STRATEGY_NODES = 200_000


@dataclass
class _GoalPass:
    """One goal's μY at a given Z: rings Y^0 = ∅ ⊂ Y^1 ⊂ …, X sets per ring and assumption."""

    z: object
    rings: list
    xs: list                          # xs[r][i] = X_{r,i} (xs[0] = [])
    tail: list | None                 # X_{R+1,i} when μY converged (value for all r > R)


@dataclass
class SymbolicSolution:
    """Winning region Z (BDD over current bits) with the per-goal rings of the final Z."""

    enc: Encoding
    winning: object
    realizable: bool
    num_winning_states: int           # in-range states in Z
    num_states: int                   # in-range states
    losing_inputs: object             # θ_e(x) ∧ ¬∃y. θ_s ∧ Z: initial inputs env wins from
    passes: list = field(repr=False, default_factory=list)
    goal_passes: int = 0              # μY computations (all goals, all Z iterations)
    seconds: float = 0.0
    exact: bool = True                # False: decided unrealizable early, Z over-approximated

    @property
    def spec(self) -> SymbolicSpec:
        return self.enc.spec

    def counter_summary(self) -> str:
        """One line: an initial input the environment wins from, and how many there are."""
        enc = self.enc
        if self.realizable:
            return 'realizable'
        bad = enc.count(self.losing_inputs, enc.env_bits)
        total = enc.count(enc.env_init, enc.env_bits)
        pick = enc.bdd.pick(self.losing_inputs, care_vars=set(enc.env_bits))
        shown = ', '.join(f'{k}={v}' for k, v in decode(enc, pick, 'env').items()) or '(none)'
        return (f'unrealizable: the environment wins from initial input {shown} '
                f'({bad} of {total} initial inputs have no winning system initial value)')


class _Solver:
    """The fixpoint on one encoding (state kept between goal passes for recycling)."""

    def __init__(self, enc: Encoding, recycle: bool = True, safety_first: bool = True):
        self.enc = enc
        self.bdd = enc.bdd
        self.not_rho_e = ~enc.env_trans
        self.rho_s = enc.sys_trans
        self.goals = enc.sys_live or (enc.bdd.true,)
        self.assumptions = enc.env_live
        self.not_e = tuple(~e for e in self.assumptions)
        self.recycle = recycle
        self.safety_first = safety_first
        self.top = enc.bdd.true          # upper bound for fresh νX: TRUE or the safety region
        self.goal_passes = 0

    def s(self, t):
        """S(T) = ∃y'. ρ_s ∧ T (fused)."""
        return and_exists(self.bdd, self.rho_s, t, self.enc.sys_next)

    def cox(self, part):
        """∀x'. ¬ρ_e ∨ part, with part = S(T) already free of y'."""
        return or_forall(self.bdd, self.not_rho_e, part, self.enc.env_next)

    def goal_pass(self, j: int, z, prev: _GoalPass | None) -> _GoalPass:
        """μY. ⋁_i νX. cox((F_j ∧ Z') ∨ Y' ∨ (¬E_i ∧ X')) with rings and X sets."""
        bdd, enc = self.bdd, self.enc
        self.goal_passes += 1
        goal_part = self.s(self.goals[j] & enc.prime(z))
        y = bdd.false
        rings, xs = [y], [[]]
        while True:
            r = len(rings)
            base = goal_part if y == bdd.false else goal_part | self.s(enc.prime(y))
            if not self.assumptions:
                ring_x = [self.cox(base)]
            else:
                ring_x = [self._nu_x(base, i, self._start(prev, r, i))
                          for i in range(len(self.assumptions))]
            y_next = bdd.false
            for x in ring_x:
                y_next |= x
            if y_next == y:
                return _GoalPass(z=z, rings=rings, xs=xs, tail=ring_x)
            y = y_next
            rings.append(y)
            xs.append(ring_x)
            if z & ~y == bdd.false:
                return _GoalPass(z=z, rings=rings, xs=xs, tail=None)

    def _start(self, prev: _GoalPass | None, r: int, i: int):
        """Recycled upper bound for X_{r,i}: its value at the previous (larger) Z."""
        if not self.recycle or prev is None:
            return self.top
        if r < len(prev.xs):
            return prev.xs[r][i]
        return prev.tail[i] if prev.tail is not None else self.top

    def _nu_x(self, base, i: int, x):
        not_e = self.not_e[i]
        while True:
            x_next = self.cox(base | self.s(not_e & self.enc.prime(x)))
            if x_next == x:
                return x
            x = x_next

    def safety_region(self):
        """νW. cox(W'): where the system can keep ρ_s while the environment keeps ρ_e.

        Every winning state is in it, so the outer ν may start here instead of at TRUE
        (an upper bound of Z; Gauss–Seidel then converges to the same Z).  While Z ⊆ W,
        every Y ring and X set is inside W too (the system can stay safe in them), and
        f(W) ⊆ W, so a fresh νX may start from W.  Cheap (a few Cpre); it keeps the first
        passes away from states lost to safety alone.
        """
        w = self.bdd.true
        while True:
            w_next = self.cox(self.s(self.enc.prime(w)))
            if w_next == w:
                return w
            w = w_next

    def losing_inputs(self, z):
        """θ_e(x) ∧ ¬∃y. θ_s ∧ Z: initial inputs with no winning system initial value."""
        enc = self.enc
        return enc.env_init & ~and_exists(self.bdd, enc.sys_init, z, enc.sys_bits)

    def run(self, stop_when_lost: bool = False):
        """Gauss–Seidel outer ν: returns (Z, final pass per goal, exact).

        Z only shrinks, so once an initial input is lost it stays lost: with
        ``stop_when_lost`` the loop ends there (exact = False, Z an over-approximation).
        """
        bdd = self.bdd
        n = len(self.goals)
        passes: list[_GoalPass | None] = [None] * n
        z = self.top = self.safety_region() if self.safety_first else bdd.true
        if stop_when_lost and self.losing_inputs(z) != bdd.false:
            return z, passes, False
        j = 0
        while True:
            if all(p is not None and p.z == z for p in passes) or z == bdd.false:
                return z, passes, True
            if passes[j] is None or passes[j].z != z:
                passes[j] = self.goal_pass(j, z, passes[j])
                z_next = z & passes[j].rings[-1]
                if (stop_when_lost and z_next != z
                        and self.losing_inputs(z_next) != bdd.false):
                    return z_next, passes, False
                z = z_next
            j = (j + 1) % n


def solve(spec: SymbolicSpec, enc: Encoding | None = None, recycle: bool = True,
          stop_when_lost: bool = False, safety_first: bool = True) -> SymbolicSolution:
    """Winning region and realizability (slugs' initial-state semantics) of ``spec``.

    ``seconds`` covers encoding and fixpoint.  With ``stop_when_lost`` an unrealizable spec
    is decided as soon as an initial input is lost (then ``exact`` is False and
    ``winning``/``num_winning_states`` over-approximate Z).
    """
    t0 = time.perf_counter()
    enc = encode(spec) if enc is None else enc
    solver = _Solver(enc, recycle=recycle, safety_first=safety_first)
    z, passes, exact = solver.run(stop_when_lost)
    losing = solver.losing_inputs(z)
    seconds = time.perf_counter() - t0
    return SymbolicSolution(enc=enc, winning=z, realizable=losing == enc.bdd.false,
                            num_winning_states=enc.count(z & enc.domain),
                            num_states=enc.count(enc.domain), losing_inputs=losing,
                            passes=passes, goal_passes=solver.goal_passes, seconds=seconds,
                            exact=exact)


@dataclass
class SymbolicStrategy:
    """A goal-counter strategy.  At memory j the allowed moves are R_j(x, y, x', y') ⊆ ρ_s,
    kept as ``pieces[j]``, a tuple of BDDs whose union is R_j (one per ring: their union is
    a rank comparison between s and s', far larger than the pieces); ``advance[j]`` =
    A_j(x, y, x'): the move reaches goal j, memory becomes j + 1 mod n.  ``init`` =
    θ_e ∧ θ_s ∧ Z: the system's allowed initial states (memory 0)."""

    enc: Encoding
    pieces: tuple
    advance: tuple
    init: object
    solution: SymbolicSolution = field(repr=False, default=None)

    @property
    def n(self) -> int:
        return len(self.pieces)

    def relation(self, j: int):
        """R_j as one BDD (for small specs: the union can be large)."""
        out = self.enc.bdd.false
        for piece in self.pieces[j]:
            out |= piece
        return out


def synthesize(spec: SymbolicSpec, solution: SymbolicSolution | None = None,
               require_realizable: bool = True) -> SymbolicStrategy:
    """Extract the goal-counter strategy from the final rings (Bloem et al. 2012, §5).

    At memory j in s ∈ Z after input x': if some allowed move satisfies F_j into Z, take
    one (memory → j + 1); otherwise any allowed move that either lowers the ring rank of
    Y_j or, from the lexicographically least (r, i) with s ∈ X_{j,r,i}, stays in X_{j,r,i}
    off E_i.  The measure (r, i) never increases and r strictly drops on a rank move, so a
    play that never reaches F_j ends up staying off some E_i forever.  The non-goal moves
    are left unprioritised (no per-ring quantification; any of them wins).
    """
    sol = solve(spec) if solution is None else solution
    if require_realizable and not sol.realizable:
        raise Unrealizable(f'{spec.source or spec.name or "spec"}: {sol.counter_summary()}')
    enc = sol.enc
    freeze_order(enc)
    pieces, advance = _extract(sol)
    init = enc.env_init & enc.sys_init & sol.winning
    return SymbolicStrategy(enc=enc, pieces=tuple(pieces), advance=tuple(advance),
                            init=init, solution=sol)


def _extract(sol: SymbolicSolution) -> tuple[list, list]:
    """Per goal j: the pieces of R_j and the advance flag A_j (see synthesize)."""
    enc = sol.enc
    bdd = enc.bdd
    z = sol.winning
    zp = enc.prime(z)
    rho_s = enc.sys_trans
    goals = enc.sys_live or (bdd.true,)
    not_e = tuple(~e for e in enc.env_live) or (bdd.false,)
    pieces, advance = [], []
    for j, p in enumerate(sol.passes):
        if p is None or z == bdd.false:
            pieces.append(())
            advance.append(bdd.false)
            continue
        goal = goals[j] & zp
        has_goal = and_exists(bdd, rho_s, goal, enc.sys_next)
        parts = [rho_s & (z & goal)]
        for r in range(1, len(p.rings)):
            below = p.rings[r - 1]
            at_r = p.rings[r] & ~below
            allowed = (at_r & ~has_goal) & rho_s     # small factors first
            moves = allowed & enc.prime(below) if r > 1 else bdd.false
            left = at_r
            for i, x in enumerate(p.xs[r]):
                here = left & x
                left &= ~x
                if here != bdd.false and not_e[i] != bdd.false:
                    moves |= (allowed & here & not_e[i]) & enc.prime(x)
            if moves != bdd.false:
                parts.append(moves)
        pieces.append(tuple(parts))
        advance.append(has_goal)
    return pieces, advance


def _cofactor(bdd, u, assignment: dict):
    return bdd.let(assignment, u) if assignment else u


def export_strategy(strategy: SymbolicStrategy,
                    max_nodes: int = MAX_STRATEGY_NODES) -> dict:
    """The explicit strategy reachable from the initial states, as a JSON-ready dict.

    One node per (state, goal counter); per initial input one system initial value, per
    allowed next input one system response (the BDD's first satisfying assignment).
    Format in docs/gr1_symbolic.md.
    """
    enc = strategy.enc
    bdd = enc.bdd
    xs, ys = set(enc.env_bits), set(enc.sys_bits)
    xn, yn = set(enc.env_next), set(enc.sys_next)
    index: dict[tuple, int] = {}
    nodes: list[dict] = []
    frontier: list[tuple[dict, int, int]] = []

    def node(bits: dict, j: int) -> int:
        key = (tuple(bits[b] for b in enc.bits), j)
        k = index.get(key)
        if k is None:
            if len(nodes) >= max_nodes:
                raise UsageError(f'{enc.spec.source or "spec"}: explicit strategy exceeds '
                                 f'{max_nodes} nodes; export is for small specs only')
            k = index[key] = len(nodes)
            values = decode(enc, bits)
            nodes.append({'id': k, 'state': values, 'goal': j, 'successors': []})
            frontier.append((bits, j, k))
        return k

    initial = []
    for x in bdd.pick_iter(enc.env_init, care_vars=xs):
        sys_choices = _cofactor(bdd, strategy.init, x)
        y = bdd.pick(sys_choices, care_vars=ys)
        if y is None:
            raise Unrealizable(f'{enc.spec.source or "spec"}: no winning initial output for '
                               f'input {decode(enc, x, "env")}')
        initial.append(node({**x, **y}, 0))
    while frontier:
        bits, j, k = frontier.pop()
        rel_s = [_cofactor(bdd, piece, bits) for piece in strategy.pieces[j]]
        rel_s = [piece for piece in rel_s if piece != bdd.false]
        adv_s = _cofactor(bdd, strategy.advance[j], bits)
        inputs = _cofactor(bdd, enc.env_trans, bits)
        succ = []
        for x in bdd.pick_iter(inputs, care_vars=xn):
            y = None
            for piece in rel_s:
                y = bdd.pick(_cofactor(bdd, piece, x), care_vars=yn)
                if y is not None:
                    break
            if y is None:
                raise Unrealizable(f'{enc.spec.source or "spec"}: strategy has no move at '
                                   f'{decode(enc, bits)} for input {decode(enc, x, "env", True)}')
            nxt = {**x, **y}
            j_next = (j + 1) % strategy.n if _cofactor(bdd, adv_s, x) == bdd.true else j
            succ.append(node({b[:-1]: v for b, v in nxt.items()}, j_next))
        nodes[k]['successors'] = succ
    spec = enc.spec
    return {
        'format': 'rsr-gr1-strategy',
        'version': 1,
        'spec': spec.name or spec.source,
        'variables': [{'name': v.name, 'owner': v.owner, 'boolean': v.boolean,
                       'lo': v.lo, 'hi': v.hi} for v in spec.vars],
        'goals': strategy.n,
        'initial': sorted(set(initial)),
        'nodes': nodes,
    }
