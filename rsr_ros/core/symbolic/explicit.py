"""A small SymbolicSpec as an explicit game (``rsr_ros.core.game``) for cross-checking.

States are full in-range assignments of all variables; the environment's input e is its next
assignment x', then the system's output a is its next assignment y', so δ(s, e, a) = (e, a):
env_safe[s, e] = ρ_e(s, x'), sys_safe[s, e, a] = ρ_s(s, x', y').  Liveness that reads next
values is transition-based (slugs); the explicit game is state-based, so each such formula
gets a flag bit in the state recording whether the transition into it satisfied the formula
(GF flag ⟺ GF formula; the flags never affect the future, so a state wins iff its
assignment does).  Expressions are evaluated here directly with numpy integer arithmetic,
not through the BDD encoder, so agreement also tests the bit-blasting.
``init`` marks θ_e ∧ θ_s with all flags 0; realizability in slugs' sense (∀x. θ_e → ∃y.
θ_s ∧ win) is ``explicit_realizable``.
"""
from __future__ import annotations

from dataclasses import dataclass
import itertools

import numpy as np

from rsr_ros.core.game import Game, GR1
from rsr_ros.core.symbolic.spec import (Add, And, Bit, Cmp, Const, Iff, Implies, IntConst, IntRef,
                                        Mul, Not, Or, Ref, references, Sub, SymbolicSpec, Xor)
from rsr_ros.errors import UsageError

#: Default cap on S·E·A entries of the explicit game (the dense δ array).
MAX_ENTRIES = 4_000_000


@dataclass(frozen=True)
class Decoding:
    """Maps explicit indices back to assignments: state s = (env idx, sys idx, flags)."""

    spec: SymbolicSpec
    env_values: tuple[dict, ...]          # input index e → {env var: value}
    sys_values: tuple[dict, ...]          # output index a → {sys var: value}
    num_flags: int                        # transition-based liveness formulas flagged

    @property
    def num_states(self) -> int:
        return len(self.env_values) * len(self.sys_values) << self.num_flags

    def split(self, s: int) -> tuple[int, int, int]:
        """State index → (input index, output index, flag bits)."""
        f = s & ((1 << self.num_flags) - 1)
        rest = s >> self.num_flags
        return rest // len(self.sys_values), rest % len(self.sys_values), f

    def index(self, e: int, a: int, flags: int = 0) -> int:
        return ((e * len(self.sys_values) + a) << self.num_flags) | flags

    def values(self, s: int) -> dict:
        """The full assignment of state s."""
        e, a, _ = self.split(s)
        return {**self.env_values[e], **self.sys_values[a]}


def _assignments(variables) -> tuple[dict, ...]:
    ranges = [range(v.lo, v.hi + 1) for v in variables]
    return tuple({v.name: (bool(x) if v.boolean else x) for v, x in zip(variables, combo)}
                 for combo in itertools.product(*ranges))


class _Evaluator:
    """Evaluate IR nodes on broadcast arrays: current [S,1,1], next env [1,E,1], sys [1,1,A]."""

    def __init__(self, spec, cur, env_next, sys_next):
        self.spec = spec
        self.cur, self.env_next, self.sys_next = cur, env_next, sys_next
        self.memo = {}

    def value(self, name: str, primed: bool):
        v = self.spec.var(name)
        if not primed:
            return self.cur[name]
        return (self.env_next if v.owner == 'env' else self.sys_next)[name]

    def __call__(self, node):
        got = self.memo.get(id(node))
        if got is not None:
            return got
        r = self._eval(node)
        self.memo[id(node)] = (r, node)
        return r, node

    def ev(self, node):
        return self(node)[0]

    def _eval(self, n):
        ev = self.ev
        if isinstance(n, Const):
            return np.bool_(n.value)
        if isinstance(n, (Ref, IntRef)):
            return self.value(n.name, n.primed)
        if isinstance(n, Bit):
            v = self.spec.var(n.name)
            return ((self.value(n.name, n.primed) - v.lo) >> n.index) & 1 == 1
        if isinstance(n, Not):
            return ~ev(n.x)
        if isinstance(n, And):
            out = np.bool_(True)
            for a in n.args:
                out = out & ev(a)
            return out
        if isinstance(n, Or):
            out = np.bool_(False)
            for a in n.args:
                out = out | ev(a)
            return out
        if isinstance(n, Implies):
            return ~ev(n.a) | ev(n.b)
        if isinstance(n, Iff):
            return ev(n.a) == ev(n.b)
        if isinstance(n, Xor):
            return ev(n.a) != ev(n.b)
        if isinstance(n, IntConst):
            return np.int64(n.value)
        if isinstance(n, Add):
            return ev(n.a) + ev(n.b)
        if isinstance(n, Sub):
            return ev(n.a) - ev(n.b)
        if isinstance(n, Mul):
            return ev(n.a) * ev(n.b)
        if isinstance(n, Cmp):
            a, b = ev(n.a), ev(n.b)
            return {'=': a == b, '!=': a != b, '<': a < b, '<=': a <= b,
                    '>': a > b, '>=': a >= b}[n.op]
        raise TypeError(f'unknown IR node {n!r}')


def to_explicit(spec: SymbolicSpec, max_entries: int = MAX_ENTRIES
                ) -> tuple[Game, GR1, Decoding]:
    """The explicit game, GR(1) condition and decoding of a small spec (UsageError if big)."""
    spec.validate()
    env_values = _assignments(spec.env_vars)
    sys_values = _assignments(spec.sys_vars)
    flagged = [k for k, e in enumerate((*spec.env_liveness, *spec.sys_liveness))
               if any(p for _, p in references(e))]
    dec = Decoding(spec, env_values, sys_values, len(flagged))
    S, E, A = dec.num_states, len(env_values), len(sys_values)
    if S * E * A > max_entries:
        raise UsageError(f'{spec.source or spec.name or "spec"}: explicit game too large '
                         f'({S} states x {E} inputs x {A} outputs > {max_entries})')
    base = np.arange(E * A)              # assignment part of each state (flags dropped)

    def column(values, name, shape):
        return np.array([d[name] for d in values]).reshape(shape)

    e_of, a_of = base // A, base % A
    cur = {}
    for v in spec.vars:
        vals = column(env_values if v.owner == 'env' else sys_values, v.name, (-1,))
        cur[v.name] = vals[e_of if v.owner == 'env' else a_of].reshape(-1, 1, 1)
    env_next = {v.name: column(env_values, v.name, (1, -1, 1)) for v in spec.env_vars}
    sys_next = {v.name: column(sys_values, v.name, (1, 1, -1)) for v in spec.sys_vars}
    ev = _Evaluator(spec, cur, env_next, sys_next).ev

    def full(x, shape):
        return np.broadcast_to(np.asarray(x, dtype=bool), shape)

    def per_state(x):                    # [E·A] → [S] (same for every flag value)
        return np.repeat(full(x, (E * A, 1, 1)).reshape(-1), 1 << dec.num_flags)

    env_safe = full(ev(spec.env_safety), (E * A, E, 1))[:, :, 0]
    sys_safe = full(ev(spec.sys_safety), (E * A, E, A))
    lives = (*spec.env_liveness, *spec.sys_liveness)
    succ_flags = np.zeros((E * A, E, A), dtype=np.int64)
    for bit, k in enumerate(flagged):
        succ_flags |= full(ev(lives[k]), (E * A, E, A)).astype(np.int64) << bit
    succ = ((np.arange(E)[None, :, None] * A + np.arange(A)[None, None, :]) << dec.num_flags)
    delta_base = succ + succ_flags                                   # [E·A, E, A]
    rep = 1 << dec.num_flags
    delta = np.repeat(delta_base, rep, axis=0)
    flag_of = np.tile(np.arange(rep), E * A)

    def live_set(k):
        if k in flagged:
            return (flag_of >> flagged.index(k)) & 1 == 1
        return per_state(ev(lives[k]))

    m = len(spec.env_liveness)
    assumptions = tuple(live_set(k) for k in range(m))
    guarantees = tuple(live_set(m + k) for k in range(len(spec.sys_liveness)))
    guarantees = guarantees or (np.ones(S, dtype=bool),)
    init = per_state(ev(And((spec.env_init, spec.sys_init)))) & (flag_of == 0)
    game = Game(delta=delta, init=init)
    gr1 = GR1(env_safe=np.repeat(env_safe, rep, axis=0),
              sys_safe=np.repeat(sys_safe, rep, axis=0),
              assumptions=assumptions, guarantees=guarantees)
    return game, gr1, dec


def explicit_realizable(spec: SymbolicSpec, dec: Decoding, win: np.ndarray) -> bool:
    """Slugs' initial condition on an explicit winning set: ∀x. θ_e(x) → ∃y. θ_s ∧ win."""
    E, A = len(dec.env_values), len(dec.sys_values)
    ok = np.zeros((E, A), dtype=bool)
    env_ok = np.zeros(E, dtype=bool)
    for e, xv in enumerate(dec.env_values):
        env_ok[e] = _holds(spec, spec.env_init, xv)
        for a, yv in enumerate(dec.sys_values):
            ok[e, a] = win[dec.index(e, a)] and _holds(spec, spec.sys_init, {**xv, **yv})
    return bool(np.all(~env_ok | ok.any(axis=1)))


def _holds(spec, expr, values: dict) -> bool:
    """Evaluate an unprimed expression on one assignment."""
    cur = {k: np.array(v).reshape(1, 1, 1) for k, v in values.items()}
    return bool(np.all(_Evaluator(spec, cur, {}, {}).ev(expr)))


def explicit_mask(enc, dec: Decoding, u) -> np.ndarray:
    """bool[S]: which explicit states satisfy the BDD u over the current bits of ``enc``."""
    bdd = enc.bdd
    out = np.zeros(dec.num_states, dtype=bool)
    rep = 1 << dec.num_flags
    for e, xv in enumerate(dec.env_values):
        for a, yv in enumerate(dec.sys_values):
            values = {**xv, **yv}
            bits = {}
            for v in dec.spec.vars:
                code = int(values[v.name]) - v.lo
                for k, b in enumerate(v.bits):
                    bits[b] = bool((code >> k) & 1)
            hit = bdd.let(bits, u) == bdd.true if bits else u == bdd.true
            s = dec.index(e, a)
            out[s:s + rep] = hit
    return out
