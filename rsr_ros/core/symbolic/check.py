"""Independent symbolic check of a goal-counter strategy (no code shared with the solver).

It uses only the spec's encoding and the strategy's moves R_j(x, y, x', y') (a union of
pieces) and advance flags A_j(x, y, x') — never the solver's Z, rings or fixpoints — and checks:
1. every move of R_j is allowed by ρ_s, and every advancing move satisfies F_j;
2. the strategy's initial states satisfy θ_e ∧ θ_s and give every θ_e input one;
3. closed-loop reachability over (state, memory): at every reachable (s, j) the strategy
   answers every input allowed by ρ_e (no safety violation, no deadlock of the system);
4. no reachable fair cycle stays at one memory j forever: the Emerson–Lei fixpoint
   νW. ⋀_i μU. W ∧ ∃s'. T_j ∧ W' ∧ (E_i ∨ U') on the non-advancing moves T_j is empty
   on the reachable states.  As the memory only advances on F_j-moves, every play that
   satisfies the assumptions advances forever and so meets every GF F_j.
"""
from __future__ import annotations

from dataclasses import dataclass

from rsr_ros.core.symbolic.encode import and_exists, decode, freeze_order
from rsr_ros.core.symbolic.gr1 import SymbolicStrategy
from rsr_ros.errors import VerificationError


@dataclass
class CheckReport:
    """What the check established: reachable (state, memory) pairs per memory value."""

    reachable: tuple[int, ...]
    iterations: int


def check_strategy(strategy: SymbolicStrategy) -> CheckReport:
    """Raise VerificationError (naming a witness state) unless the strategy wins."""
    freeze_order(strategy.enc)
    return _check(strategy)


def _check(strategy: SymbolicStrategy) -> CheckReport:
    enc = strategy.enc
    bdd = enc.bdd
    spec = enc.spec
    where = spec.source or spec.name or 'spec'
    rho_e, rho_s = enc.env_trans, enc.sys_trans
    cur, nxt = set(enc.bits), set(enc.env_next + enc.sys_next)
    xn, yn = set(enc.env_next), set(enc.sys_next)
    goals = enc.sys_live or (bdd.true,)
    n = strategy.n
    if n != len(goals):
        raise VerificationError(f'{where}: strategy has {n} memory values, spec {len(goals)} '
                                'goals')

    def fail(msg, states):
        pick = bdd.pick(states, care_vars=cur)
        raise VerificationError(f'{where}: {msg} (e.g. at {decode(enc, pick or {})})')

    stay, step = [], []                  # per memory: non-advancing / advancing pieces
    for j in range(n):
        stay_j, step_j = [], []
        for piece in strategy.pieces[j]:
            rel = piece & rho_e
            bad = rel & ~rho_s
            if bad != bdd.false:
                fail(f'memory {j}: a strategy move violates the system safety',
                     bdd.exist(nxt, bad))
            adv = rel & strategy.advance[j]
            miss = adv & ~goals[j]
            if miss != bdd.false:
                fail(f'memory {j}: the counter advances on a move that misses goal {j}',
                     bdd.exist(nxt, miss))
            stay_j += [u for u in (rel & ~strategy.advance[j],) if u != bdd.false]
            step_j += [u for u in (adv,) if u != bdd.false]
        stay.append(stay_j)
        step.append(step_j)
    init = strategy.init
    outside = init & ~(enc.env_init & enc.sys_init)
    if outside != bdd.false:
        fail('an initial state violates the initial conditions', outside)
    uncovered = enc.env_init & ~bdd.exist(set(enc.sys_bits), init)
    if uncovered != bdd.false:
        fail('an initial input has no initial system value', uncovered)

    def post(states, rels):
        """Successor states (unprimed) of ``states`` under the union of ``rels``."""
        img = bdd.false
        for rel in rels:
            img |= and_exists(bdd, states, rel, cur)
        return enc.unprime(img)

    def pre(target, rels):
        """States with a move in the union of ``rels`` into ``target`` (x, y, x', y')."""
        out = bdd.false
        for rel in rels:
            out |= and_exists(bdd, rel, target, nxt)
        return out

    # closed-loop reachability over (state, memory)
    reach = [init] + [bdd.false] * (n - 1)
    frontier = list(reach)
    iterations = 0
    while any(f != bdd.false for f in frontier):
        iterations += 1
        new = [bdd.false] * n
        for j in range(n):
            if frontier[j] != bdd.false:
                new[j] |= post(frontier[j], stay[j])
                new[(j + 1) % n] |= post(frontier[j], step[j])
        frontier = [new[j] & ~reach[j] for j in range(n)]
        reach = [reach[j] | frontier[j] for j in range(n)]

    # every reachable (s, j) answers every allowed input
    for j in range(n):
        answered = bdd.false
        for rel in stay[j] + step[j]:
            answered |= bdd.exist(yn, rel)
        stuck = reach[j] & bdd.exist(xn, rho_e & ~answered)
        if stuck != bdd.false:
            fail(f'memory {j}: an allowed input gets no allowed answer', stuck)

    # no fair cycle without advancing (Emerson–Lei)
    lives = enc.env_live or (bdd.true,)
    for j in range(n):
        w = reach[j]
        while True:
            w_next = w
            wp = enc.prime(w)
            for e in lives:
                # μU. W ∧ pre(W' ∧ (E ∨ U')), breadth-first: pre distributes over ∨, so
                # each round only needs the states added by the previous one
                u = new = w & pre(wp & e, stay[j])
                while new != bdd.false:
                    new = w & pre(enc.prime(new), stay[j]) & ~u
                    u |= new
                w_next &= u
            if w_next == w:
                break
            w = w_next
        if w != bdd.false:
            fail(f'memory {j}: a play can satisfy every assumption and never reach goal {j}',
                 w)
    counts = tuple(enc.count(r) for r in reach)
    return CheckReport(reachable=counts, iterations=iterations)
