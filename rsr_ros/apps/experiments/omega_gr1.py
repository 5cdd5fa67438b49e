"""Solve a SymbolicSpec with omega (tulip-control's symbolic GR(1) solver) for comparison.

The IR is translated to an ``omega.symbolic.temporal.Automaton`` with slugs' semantics:
Mealy system (it sees the environment's next move: ``moore = False``), the plain implication
form of the safety parts (``plus_one = False``), initial condition ∀x. θ_e → ∃y. θ_s ∧ W
(``qinit`` for-all/exists), and the range limits of integers conjoined as symbolic_encode does
(owner's init, current and next in the owner's action). Boolean structure is built as BDDs
memoised per IR node (slugsin memory buffers make the IR a DAG); each comparison is handed
to omega's own bit-blaster as a formula. omega's GR(1) takes liveness over states only:
a spec whose liveness reads next values is ``Unsupported``.
"""
from __future__ import annotations

import contextlib
import sys
import time

from omega.games import gr1 as omega_gr1
from omega.symbolic import temporal

from rsr_ros.core.symbolic.spec import (Add, And, Bit, Cmp, Const, Iff, Implies, IntConst, IntRef,
                                        Mul, Not, Or, Ref, references, Sub, SymbolicSpec, Xor)

#: omega spells the comparison operators like TLA+ (``#`` is ≠).
CMP = {'=': '=', '!=': '#', '<': '<', '<=': '<=', '>': '>', '>=': '>='}


class Unsupported(Exception):
    """The spec uses something omega's GR(1) solver does not take (named in the message)."""


class _Translator:
    def __init__(self, spec: SymbolicSpec):
        self.spec = spec
        # omega identifiers: slugsin names such as x@0.0.3 are not valid there
        self.names = {v.name: f'v{k}' for k, v in enumerate(spec.vars)}
        self.aut = temporal.Automaton()
        self.aut.declare_variables(**{
            self.names[v.name]: 'bool' if v.boolean else (v.lo, v.hi) for v in spec.vars})
        self.aut.varlist['env'] = [self.names[v.name] for v in spec.env_vars]
        self.aut.varlist['sys'] = [self.names[v.name] for v in spec.sys_vars]
        self.memo = {}
        self.keep = []

    def var(self, name, primed):
        return self.names[name] + ("'" if primed else '')

    def term(self, t) -> str:
        if isinstance(t, IntConst):
            return str(t.value) if t.value >= 0 else f'(0 - {-t.value})'
        if isinstance(t, IntRef):
            return self.var(t.name, t.primed)
        if isinstance(t, Add):
            return f'({self.term(t.a)} + {self.term(t.b)})'
        if isinstance(t, Sub):
            return f'({self.term(t.a)} - {self.term(t.b)})'
        if isinstance(t, Mul):
            return f'({self.term(t.a)} * {self.term(t.b)})'
        raise Unsupported(f'integer term {type(t).__name__}')

    def bdd(self, expr):
        """The BDD of a boolean IR expression (iterative post-order, memoised by node)."""
        memo = self.memo
        stack = [(expr, False)]
        while stack:
            node, ready = stack.pop()
            if id(node) in memo:
                continue
            kids = _kids(node)
            if not ready and kids:
                stack.append((node, True))
                stack.extend((k, False) for k in kids if id(k) not in memo)
                continue
            vals = [memo[id(k)] for k in kids]
            memo[id(node)] = self._combine(node, vals)
            self.keep.append(node)
        return memo[id(expr)]

    def _combine(self, node, vals):
        aut = self.aut
        if isinstance(node, Const):
            return aut.true if node.value else aut.false
        if isinstance(node, Ref):
            return aut.add_expr(self.var(node.name, node.primed))
        if isinstance(node, Cmp):
            return aut.add_expr(f'{self.term(node.a)} {CMP[node.op]} {self.term(node.b)}')
        if isinstance(node, Bit):
            raise Unsupported('bit of an integer (x@k) has no omega formula')
        if isinstance(node, Not):
            return ~vals[0]
        if isinstance(node, (And, Or)):
            out = aut.true if isinstance(node, And) else aut.false
            for v in vals:
                out = out & v if isinstance(node, And) else out | v
            return out
        if isinstance(node, Implies):
            return ~vals[0] | vals[1]
        if isinstance(node, Iff):
            return aut.bdd.apply('equiv', vals[0], vals[1])
        if isinstance(node, Xor):
            return aut.bdd.apply('xor', vals[0], vals[1])
        raise Unsupported(f'expression {type(node).__name__}')

    def limits(self, variables, primed):
        out = self.aut.true
        for v in variables:
            if not v.boolean:
                x = self.var(v.name, primed)
                out &= self.aut.add_expr(f'({v.lo} <= {x}) /\\ ({x} <= {v.hi})')
        return out


def _kids(node):
    if isinstance(node, (And, Or)):
        return tuple(node.args)
    if isinstance(node, Not):
        return (node.x,)
    if isinstance(node, (Implies, Iff, Xor)):
        return (node.a, node.b)
    return ()


def build(spec: SymbolicSpec):
    """The omega automaton of ``spec`` and the BDD of its in-range current states."""
    for e in (*spec.env_liveness, *spec.sys_liveness):
        if any(p for _, p in references(e)):
            raise Unsupported('liveness reading next values (omega takes state predicates)')
    tr = _Translator(spec)
    aut = tr.aut
    env_lim, sys_lim = tr.limits(spec.env_vars, False), tr.limits(spec.sys_vars, False)
    aut.init['env'] = tr.bdd(spec.env_init) & env_lim
    aut.init['sys'] = tr.bdd(spec.sys_init) & sys_lim
    aut.action['env'] = (tr.bdd(spec.env_safety) & env_lim
                         & tr.limits(spec.env_vars, True))
    aut.action['sys'] = (tr.bdd(spec.sys_safety) & sys_lim
                         & tr.limits(spec.sys_vars, True))
    aut.win['<>[]'] = [~tr.bdd(e) for e in spec.env_liveness] or [aut.false]
    aut.win['[]<>'] = [tr.bdd(e) for e in spec.sys_liveness] or [aut.true]
    aut.moore = False
    aut.plus_one = False
    aut.qinit = r'\A \E'
    return aut, env_lim & sys_lim


def solve(spec: SymbolicSpec) -> dict:
    """Realizability and winning-state count (in-range states) by omega, with timings."""
    t0 = time.perf_counter()
    aut, domain = build(spec)
    t1 = time.perf_counter()
    z, _, _ = omega_gr1.solve_streett_game(aut)
    with contextlib.redirect_stdout(sys.stderr):     # it prints why a spec is unrealizable
        realizable = bool(omega_gr1.is_realizable(z, aut))
    t2 = time.perf_counter()
    care = aut.varlist['env'] + aut.varlist['sys']
    return {'realizable': realizable,
            'winning_states': int(aut.count(z & domain, care_vars=care)),
            'build_s': t1 - t0, 'solve_s': t2 - t1}
