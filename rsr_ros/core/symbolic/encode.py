"""Bit-blast a SymbolicSpec into BDDs: variable order, range limits, the compiled sections.

Uses CUDD through ``dd.cudd`` (falls back to the pure-Python ``dd.autoref`` with a warning).
The order interleaves current and next copies (x, x', y, y', ...) in declaration order (an
integer's bits most significant first: 1.2-1.6x less CPU than LSB first on grid evasion)
and makes each (v, v') pair a reordering group, so group sifting keeps renaming x ↔ x'
cheap; dynamic reordering stays on.  Integers are encoded as the structured-slugs compiler does
(``rsr_ros.core.symbolic.spec``); terms are evaluated in two's complement wide enough for
every intermediate value, so the arithmetic is exact.  Out-of-range codes are excluded as
slugs does: the limits of an input go into env_init and (current and next) into env_safety,
those of an output into sys_init and sys_safety.
"""
from __future__ import annotations

from dataclasses import dataclass
import warnings

from rsr_ros.core.symbolic.spec import (Add, And, Bit, Cmp, Const, Iff, Implies, IntConst, IntRef,
                                        Mul, Not, Or, Ref, Sub, SymbolicSpec, Var, walk, Xor)

try:
    import dd.cudd as _bdd_module
    BACKEND = 'cudd'
except ImportError:  # pragma: no cover - the pinned wheel ships dd.cudd
    import dd.autoref as _bdd_module
    BACKEND = 'autoref'

#: CUDD cache: grow the computed table when at least 1 % of lookups hit (default 30 %);
#: the fixpoint re-derives many equal sub-results, so a larger cache pays off.
CACHE_MIN_HIT = 1
#: Compile with the declaration order until a safety section's running conjunction has
#: this many nodes, then with dynamic reordering (Compiler.conjunction).
COMPILE_REORDER_NODES = 20_000
#: Suffix of the next-state copy of a boolean variable.
PRIME = "'"


def new_manager():
    """A BDD manager with the settings the solver relies on (reordering on, cache)."""
    if BACKEND != 'cudd':
        warnings.warn('dd.cudd is not importable: using the pure-Python dd.autoref '
                      '(much slower)', RuntimeWarning, stacklevel=2)
        return _bdd_module.BDD()
    bdd = _bdd_module.BDD()
    bdd.configure(reordering=False)       # until the (v, v') groups exist (encode)
    return bdd


def primed(name: str) -> str:
    """Name of the next-state copy of boolean variable ``name``."""
    return name + PRIME


def signed_width(lo: int, hi: int) -> int:
    """Fewest two's-complement bits holding every integer in lo..hi."""
    w = 1
    while not (-(1 << (w - 1)) <= lo and hi <= (1 << (w - 1)) - 1):
        w += 1
    return w


@dataclass
class Encoding:
    """A spec's BDD encoding: variables, cubes, renaming and the compiled sections.

    ``env_trans``/``sys_trans`` are ρ_e(x, y, x') and ρ_s(x, y, x', y') with the range
    limits conjoined; ``env_init``/``sys_init`` likewise; ``domain`` holds the in-range
    current states.  Liveness lists may read next-state variables (transition-based, as slugs).
    """

    spec: SymbolicSpec
    bdd: object
    env_bits: tuple[str, ...]
    sys_bits: tuple[str, ...]
    env_init: object = None
    sys_init: object = None
    env_trans: object = None
    sys_trans: object = None
    env_live: tuple = ()
    sys_live: tuple = ()
    domain: object = None
    env_domain: object = None

    @property
    def bits(self) -> tuple[str, ...]:
        return self.env_bits + self.sys_bits

    @property
    def env_next(self) -> tuple[str, ...]:
        return tuple(primed(b) for b in self.env_bits)

    @property
    def sys_next(self) -> tuple[str, ...]:
        return tuple(primed(b) for b in self.sys_bits)

    def prime(self, u):
        """u(x, y) → u(x', y') (u must not read next-state variables)."""
        return _swap(self.bdd, u, self._swap_map)

    def unprime(self, u):
        """u(x', y') → u(x, y) (u must not read current-state variables)."""
        return _swap(self.bdd, u, self._swap_map)

    def count(self, u, bits=None) -> int:
        """Number of assignments to ``bits`` (default: all current bits) satisfying u."""
        bits = self.bits if bits is None else bits
        return int(round(self.bdd.count(u, nvars=len(bits)))) if u != self.bdd.false else 0

    def __post_init__(self):
        self._swap_map = {b: primed(b) for b in self.bits}


def decode(enc: Encoding, assignment: dict, owner: str | None = None,
           next_state: bool = False) -> dict:
    """Bits → {variable: value} (booleans as bool, integers lo + code) for owner's variables."""
    out = {}
    for v in enc.spec.vars:
        if owner is not None and v.owner != owner:
            continue
        names = [primed(b) if next_state else b for b in v.bits]
        code = sum(1 << k for k, b in enumerate(names) if assignment.get(b, False))
        out[v.name] = bool(code) if v.boolean else v.lo + code
    return out


def _swap(bdd, u, mapping):
    if BACKEND == 'cudd':
        return bdd._swap(u, mapping)
    both = dict(mapping)
    both.update({v: k for k, v in mapping.items()})
    return bdd.let(both, u)


def and_exists(bdd, u, v, qvars):
    """∃ qvars. u ∧ v in one pass (CUDD's Cudd_bddAndAbstract)."""
    if BACKEND == 'cudd':
        return _bdd_module.and_exists(u, v, qvars)
    return bdd.exist(qvars, u & v)


def or_forall(bdd, u, v, qvars):
    """∀ qvars. u ∨ v in one pass (the dual of and_exists)."""
    if BACKEND == 'cudd':
        return _bdd_module.or_forall(u, v, qvars)
    return bdd.forall(qvars, u | v)


def encode(spec: SymbolicSpec, reorder: bool = True) -> Encoding:
    """Declare the variables (interleaved, grouped) and compile every section of ``spec``."""
    spec.validate()
    bdd = new_manager()
    order = []
    for v in spec.vars:
        for b in reversed(v.bits):       # integers MSB first (comparisons, carries)
            order += [b, primed(b)]
    bdd.declare(*order)
    if BACKEND == 'cudd':
        bdd.group({b: 2 for v in spec.vars for b in v.bits})
        bdd.configure(min_hit=CACHE_MIN_HIT)
    enc = Encoding(spec=spec, bdd=bdd,
                   env_bits=tuple(b for v in spec.env_vars for b in v.bits),
                   sys_bits=tuple(b for v in spec.sys_vars for b in v.bits))
    comp = Compiler(enc)
    env_lim = comp.limits(spec.env_vars, False)
    sys_lim = comp.limits(spec.sys_vars, False)
    env_lim_next = comp.limits(spec.env_vars, True)
    sys_lim_next = comp.limits(spec.sys_vars, True)
    enc.env_domain = env_lim
    enc.domain = env_lim & sys_lim
    enc.env_init = comp.boolean(spec.env_init) & env_lim
    enc.sys_init = comp.boolean(spec.sys_init) & sys_lim
    enc.env_trans = comp.conjunction(spec.env_safety, reorder) & env_lim & env_lim_next
    enc.sys_trans = comp.conjunction(spec.sys_safety, reorder) & sys_lim & sys_lim_next
    enc.env_live = tuple(comp.boolean(e) for e in spec.env_liveness)
    enc.sys_live = tuple(comp.boolean(e) for e in spec.sys_liveness)
    if BACKEND == 'cudd':
        bdd.configure(reordering=reorder)
    return enc


def freeze_order(enc: Encoding) -> None:
    """Turn dynamic reordering off for good, as slugs does before strategy extraction: the
    fixpoint gains from sifting, but once the large strategy relations exist, the next
    automatic reordering would sift all of them (70 s of 76 on an 8x8 grid evasion)."""
    if BACKEND == 'cudd':
        enc.bdd.configure(reordering=False)


class Compiler:
    """IR → BDD, memoised per node object (parsers share sub-expressions, e.g. slugsin's $)."""

    def __init__(self, enc: Encoding):
        self.enc = enc
        self.bdd = enc.bdd
        self._memo = {}
        self._keep = []

    # --- booleans ----------------------------------------------------------------------

    def boolean(self, expr):
        """The BDD of a boolean expression (iterative post-order: deep specs are fine)."""
        memo = self._memo
        stack = [(expr, False)]
        while stack:
            node, ready = stack.pop()
            if id(node) in memo:
                continue
            if isinstance(node, Cmp):
                memo[id(node)] = self._cmp(node)
                self._keep.append(node)
                continue
            kids = list(_bool_children(node))
            if not ready and any(id(k) not in memo for k in kids):
                stack.append((node, True))
                stack.extend((k, False) for k in kids if id(k) not in memo)
                continue
            memo[id(node)] = self._combine(node, [memo[id(k)] for k in kids])
            self._keep.append(node)
        return memo[id(expr)]

    def _combine(self, node, vals):
        bdd = self.bdd
        if isinstance(node, Const):
            return bdd.true if node.value else bdd.false
        if isinstance(node, Ref):
            var = self.enc.spec.var(node.name)
            return bdd.var(_bit_name(var.bits[0], node.primed))
        if isinstance(node, Bit):
            var = self.enc.spec.var(node.name)
            return bdd.var(_bit_name(var.bits[node.index], node.primed))
        if isinstance(node, Not):
            return ~vals[0]
        if isinstance(node, And):
            out = bdd.true
            for v in vals:
                out &= v
            return out
        if isinstance(node, Or):
            out = bdd.false
            for v in vals:
                out |= v
            return out
        if isinstance(node, Implies):
            return ~vals[0] | vals[1]
        if isinstance(node, Iff):
            return bdd.apply('<=>', vals[0], vals[1])
        if isinstance(node, Xor):
            return bdd.apply('xor', vals[0], vals[1])
        raise TypeError(f'not a boolean expression: {node!r}')

    def conjunction(self, expr, reorder: bool = True):
        """A section's conjunction, line by line, switching dynamic reordering on for good
        once the running conjunction passes COMPILE_REORDER_NODES.

        The declaration order is kept while it is harmless: an order sifted for the spec's
        formulas is a poor start for the fixpoint (slugs' basicEvasion: 51 s CPU from it,
        18 s from the declaration order, whose spec BDDs are 4x larger at 8.7 k nodes).
        But it can blow up (slugsin lists all inputs before all outputs: the arbiter's ρ_e
        had 118 k nodes at 10 clients, 230 once sifted).
        """
        if not isinstance(expr, And) or BACKEND != 'cudd' or not reorder:
            return self.boolean(expr)
        out = self.bdd.true
        for arg in expr.args:
            out &= self.boolean(arg)
            if (not self.bdd.configure()['reordering']
                    and out.dag_size > COMPILE_REORDER_NODES):
                self.bdd.configure(reordering=True)
        return out

    # --- integers ----------------------------------------------------------------------

    def _cmp(self, node: Cmp):
        intervals = {}
        for t in (node.a, node.b):
            for sub in walk(t):
                intervals[id(sub)] = None
        lo_a, hi_a = self._interval(node.a, intervals)
        lo_b, hi_b = self._interval(node.b, intervals)
        lo = min(lo_a - hi_b, min(i[0] for i in intervals.values()))
        hi = max(hi_a - lo_b, max(i[1] for i in intervals.values()))
        w = signed_width(lo, hi)
        a = self._vector(node.a, w, {})
        b = self._vector(node.b, w, {})
        op = node.op
        if op == '=':
            return _eq(self.bdd, a, b)
        if op == '!=':
            return ~_eq(self.bdd, a, b)
        if op == '<':
            return _slt(self.bdd, a, b)
        if op == '>':
            return _slt(self.bdd, b, a)
        if op == '<=':
            return ~_slt(self.bdd, b, a)
        return ~_slt(self.bdd, a, b)             # '>='

    def _interval(self, term, intervals):
        """[lo, hi] of a term over the variables' ranges (interval arithmetic, memoised)."""
        got = intervals.get(id(term))
        if got is not None:
            return got
        if isinstance(term, IntConst):
            r = (term.value, term.value)
        elif isinstance(term, IntRef):
            v = self.enc.spec.var(term.name)
            r = (v.lo, v.hi)
        elif isinstance(term, (Add, Sub, Mul)):
            la, ha = self._interval(term.a, intervals)
            lb, hb = self._interval(term.b, intervals)
            if isinstance(term, Add):
                r = (la + lb, ha + hb)
            elif isinstance(term, Sub):
                r = (la - hb, ha - lb)
            else:
                c = term.b.value
                r = (min(la * c, ha * c), max(la * c, ha * c))
        else:
            raise TypeError(f'not an integer term: {term!r}')
        intervals[id(term)] = r
        return r

    def _vector(self, term, w, memo):
        """The term as w two's-complement bit BDDs, LSB first (arithmetic mod 2^w)."""
        got = memo.get(id(term))
        if got is not None:
            return got
        bdd = self.bdd
        if isinstance(term, IntConst):
            r = _const(bdd, term.value, w)
        elif isinstance(term, IntRef):
            v: Var = self.enc.spec.var(term.name)
            code = [bdd.var(_bit_name(b, term.primed)) for b in v.bits]
            code = (code + [bdd.false] * w)[:w]
            r = _add(bdd, code, _const(bdd, v.lo, w)) if v.lo else code
        elif isinstance(term, Add):
            r = _add(bdd, self._vector(term.a, w, memo), self._vector(term.b, w, memo))
        elif isinstance(term, Sub):
            r = _sub(bdd, self._vector(term.a, w, memo), self._vector(term.b, w, memo))
        elif isinstance(term, Mul):
            if not isinstance(term.b, IntConst):
                raise TypeError(f'multiplication by a non-constant: {term!r}')
            r = _mul_const(bdd, self._vector(term.a, w, memo), term.b.value, w)
        else:
            raise TypeError(f'not an integer term: {term!r}')
        memo[id(term)] = r
        return r

    def limits(self, variables, next_state: bool):
        """⋀ over integer vars of code ≤ hi - lo (only where 2^bits exceeds the range)."""
        bdd = self.bdd
        out = bdd.true
        for v in variables:
            if v.boolean or (1 << v.width) == v.hi - v.lo + 1:
                continue
            code = [bdd.var(_bit_name(b, next_state)) for b in v.bits]
            w = v.width + 1
            out &= ~_slt(bdd, _const(bdd, v.hi - v.lo, w), code + [bdd.false])
        return out


def _bool_children(node):
    if isinstance(node, (And, Or)):
        return node.args
    if isinstance(node, Not):
        return (node.x,)
    if isinstance(node, (Implies, Iff, Xor)):
        return (node.a, node.b)
    return ()


def _bit_name(bit: str, next_state: bool) -> str:
    return primed(bit) if next_state else bit


def _const(bdd, value: int, w: int):
    return [bdd.true if (value >> k) & 1 else bdd.false for k in range(w)]


def _add(bdd, a, b):
    """Ripple-carry a + b mod 2^w."""
    out, carry = [], bdd.false
    for x, y in zip(a, b):
        half = bdd.apply('xor', x, y)
        out.append(bdd.apply('xor', half, carry))
        carry = (x & y) | (carry & half)
    return out


def _sub(bdd, a, b):
    """Difference a - b = a + ¬b + 1 mod 2^w."""
    out, carry = [], bdd.true
    for x, y in zip(a, b):
        ny = ~y
        half = bdd.apply('xor', x, ny)
        out.append(bdd.apply('xor', half, carry))
        carry = (x & ny) | (carry & half)
    return out


def _mul_const(bdd, a, c: int, w: int):
    """Product a · c by shift-and-add (negated for c < 0)."""
    acc = _const(bdd, 0, w)
    m = abs(c)
    k = 0
    while m:
        if m & 1:
            shifted = ([bdd.false] * k + a)[:w]
            acc = _add(bdd, acc, shifted)
        m >>= 1
        k += 1
    return _sub(bdd, _const(bdd, 0, w), acc) if c < 0 else acc


def _eq(bdd, a, b):
    out = bdd.true
    for x, y in zip(a, b):
        out &= bdd.apply('<=>', x, y)
    return out


def _slt(bdd, a, b):
    """Signed a < b: flip the sign bits, then compare unsigned from the LSB up."""
    a = a[:-1] + [~a[-1]]
    b = b[:-1] + [~b[-1]]
    lt = bdd.false
    for x, y in zip(a, b):
        lt = (~x & y) | (bdd.apply('<=>', x, y) & lt)
    return lt
