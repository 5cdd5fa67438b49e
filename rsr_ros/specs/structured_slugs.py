"""Structured slugs: boolean and bounded-integer variables, infix formulas, one conjunct a line.

Semantics of the reference compiler (VerifiableRobotics/slugs,
tools/StructuredSlugsParser/compiler.py and grammar.wi):

* ``x:lo...hi`` declares an integer; its value is stored as value - lo in
  ``bit_width(lo, hi)`` bits (``core.symbolic.spec``), codes above hi - lo are excluded by the
  solver as the compiler's range constraints do.
* precedence, loosest first: ``<->`` ``->`` ``^`` ``|`` ``&`` then comparisons
  ``= != < <= > >=`` (atomic formulas, they do not chain), ``+ -``, ``*``; unary ``! ~`` and
  next ``X``/``next``/``()`` bind tightest but take a whole comparison as operand
  (``! x = 1`` is ``!(x = 1)``). Binary operators associate to the left, as in grammar.wi.
* ``x'`` is the next value of x (boolean or integer); ``next(f)`` primes every variable of f.
* arithmetic is over the integers without overflow (the compiler widens sums); ``-`` and
  ``*`` by a constant go beyond the compiler, which rejects them.
* a line that already is a slugsin (Polish-notation) formula over the boolean variables and
  the integers' bit names (``x@0.lo.hi``, ``x@1``, …) is read as slugsin, as the compiler does.
* temporal operators other than next (``F G U W [] <>``) are not GR(1) and are rejected.
"""
from __future__ import annotations

import re

from rsr_ros.core.symbolic.spec import (Add, And, Bit, Cmp, Const, Iff, Implies, IntConst, IntRef,
                                        Mul, Not, Or, Ref, Sub, SymbolicSpec, Var, Xor)
from rsr_ros.specs import read_spec, slugsin, SpecError
from rsr_ros.specs.sections import check_read, content_lines, OWNER, spec_name, SpecBuilder

_LEX = re.compile(r"""
    (?P<ws>\s+)
  | (?P<num>[0-9]+)
  | (?P<id>[A-Za-z_.@][A-Za-z0-9_.@]*)(?P<prime>'*)
  | (?P<op><-->|<->|-->|->|&&|\|\||/\\|\\/|!=|<=|>=|<>|\(\)|\[\]|[!~&|^=<>+\-*/()\[\]])
""", re.VERBOSE)
_DECL = re.compile(r'\s*([A-Za-z_.][A-Za-z0-9_.]*)\s*(?::\s*(-?[0-9]+)\s*\.\.\.\s*(-?[0-9]+))?'
                   r'\s*$')
#: Binary operators: token -> (precedence, kind); higher binds tighter.
BINARY = {'<->': (1, 'iff'), '<-->': (1, 'iff'), '->': (2, 'implies'), '-->': (2, 'implies'),
          '^': (3, 'xor'), '|': (4, 'or'), '||': (4, 'or'), '\\/': (4, 'or'),
          '&': (5, 'and'), '&&': (5, 'and'), '/\\': (5, 'and'), 'U': (6, 'temporal'),
          'W': (6, 'temporal'), '=': (7, 'cmp'), '!=': (7, 'cmp'), '<': (7, 'cmp'),
          '<=': (7, 'cmp'), '>': (7, 'cmp'), '>=': (7, 'cmp'), '+': (8, 'add'),
          '-': (8, 'sub'), '*': (9, 'mul'), '/': (9, 'div')}
#: Precedence of a unary operator's operand: a comparison and anything tighter.
UNARY_OPERAND = 7
NEXT = frozenset(['X', 'next', '()'])
TEMPORAL_UNARY = frozenset(['F', 'G', '[]', '<>'])
#: Words the lexer treats as keywords (the compiler's list); they cannot name variables.
KEYWORDS = frozenset(['X', 'F', 'G', 'U', 'W', 'FALSE', 'TRUE', 'next',
                      'LEASTSIGNIFICANTBITOVERWRITES'])
_BIT_NAME = re.compile(r'(.+)@([0-9]+)(?:\.(-?[0-9]+)\.(-?[0-9]+))?$')


class _Tok:
    __slots__ = ('kind', 'text', 'col', 'primes')

    def __init__(self, kind, text, col, primes=0):
        self.kind, self.text, self.col, self.primes = kind, text, col, primes

    def shown(self) -> str:
        return self.text + "'" * self.primes


class _Node:
    """A parsed sub-formula or term: its IR, sort ('bool'/'int') and starting column."""

    __slots__ = ('ir', 'sort', 'col', 'var')

    def __init__(self, ir, sort, col, var=None):
        self.ir, self.sort, self.col, self.var = ir, sort, col, var


def lex(text: str, source: str, line: int) -> list[_Tok]:
    """Tokens of one infix line (identifiers carry their primes)."""
    out, pos = [], 0
    while pos < len(text):
        m = _LEX.match(text, pos)
        if not m:
            raise SpecError(f'unexpected character {text[pos]!r}', source, line, pos + 1)
        col = pos + 1
        pos = m.end()
        if m.group('ws'):
            continue
        if m.group('num'):
            out.append(_Tok('num', m.group('num'), col))
        elif m.group('id') is not None:
            word = m.group('id')
            if word in KEYWORDS:
                if m.group('prime'):
                    raise SpecError(f'keyword {word!r} cannot be primed', source, line, col)
                out.append(_Tok('op', word, col))
            else:
                out.append(_Tok('id', word, col, len(m.group('prime'))))
        else:
            out.append(_Tok('op', m.group('op'), col))
    return out


class _Parser:
    """Precedence climbing over one line, checking sorts and which variables it may read."""

    def __init__(self, toks, vars_, section, source, line):
        self.toks, self.vars, self.section = toks, vars_, section
        self.source, self.line = source, line
        self.pos = 0
        self.in_next = False

    def error(self, message, col):
        raise SpecError(message, self.source, self.line, col)

    def peek(self):
        return self.toks[self.pos] if self.pos < len(self.toks) else None

    def take(self):
        tok = self.peek()
        if tok is None:
            self.error('unexpected end of line', self.end_col())
        self.pos += 1
        return tok

    def end_col(self):
        last = self.toks[-1] if self.toks else None
        return last.col + len(last.shown()) if last else 1

    def formula(self):
        node = self.expr(0)
        tok = self.peek()
        if tok is not None:
            self.error(f'unexpected {tok.shown()!r}', tok.col)
        return self.want_bool(node).ir

    # --- sorts ---------------------------------------------------------------------------
    def want_bool(self, node):
        if node.sort != 'bool':
            if node.var is not None:
                self.error(f'{node.var!r} is an integer: compare it (e.g. {node.var} = 0) to '
                           'make a formula', node.col)
            self.error('expected a formula, got a number', node.col)
        return node

    def want_int(self, node, op):
        if node.sort != 'int':
            if node.var is not None:
                self.error(f'{node.var!r} is boolean: {op!r} takes numbers (use <-> to '
                           'compare booleans)', node.col)
            self.error(f'{op!r} takes numbers, got a formula', node.col)
        return node

    # --- grammar ---------------------------------------------------------------------------
    def expr(self, min_prec):
        left = self.prefix()
        while True:
            tok = self.peek()
            if tok is None or tok.kind != 'op' or tok.text not in BINARY:
                return left
            prec, kind = BINARY[tok.text]
            if prec < min_prec:
                return left
            self.pos += 1
            if kind == 'temporal':
                self.error(f'temporal operator {tok.text!r} is not GR(1) (only next is '
                           'allowed)', tok.col)
            if kind == 'div':
                self.error("'/' (division) is not supported", tok.col)
            right = self.expr(prec + 1)
            left = self.binary(tok, kind, left, right)
            nxt = self.peek()
            if kind == 'cmp' and nxt is not None and BINARY.get(nxt.text, (0, ''))[1] == 'cmp':
                self.error('comparisons do not chain: use & between them', nxt.col)

    def binary(self, tok, kind, left, right):
        op = tok.text
        if kind in ('iff', 'implies', 'xor', 'or', 'and'):
            a, b = self.want_bool(left).ir, self.want_bool(right).ir
            if kind == 'iff':
                ir = Iff(a, b)
            elif kind == 'implies':
                ir = Implies(a, b)
            elif kind == 'xor':
                ir = Xor(a, b)
            else:
                cls = And if kind == 'and' else Or
                ir = cls((a.args if isinstance(a, cls) else (a,)) + (b,))
            return _Node(ir, 'bool', left.col)
        a, b = self.want_int(left, op).ir, self.want_int(right, op).ir
        if kind == 'cmp':
            return _Node(Cmp(op, a, b), 'bool', left.col)
        if kind == 'add':
            return _Node(Add(a, b), 'int', left.col)
        if kind == 'sub':
            return _Node(Sub(a, b), 'int', left.col)
        if isinstance(b, IntConst):
            return _Node(Mul(a, b), 'int', left.col)
        if isinstance(a, IntConst):
            return _Node(Mul(b, a), 'int', left.col)
        self.error("'*' needs a constant operand (only multiplication by a number is "
                   'supported)', tok.col)

    def prefix(self):
        tok = self.take()
        if tok.kind == 'op' and tok.text in ('!', '~'):
            return _Node(Not(self.want_bool(self.expr(UNARY_OPERAND)).ir), 'bool', tok.col)
        if tok.kind == 'op' and tok.text in NEXT:
            if self.in_next:
                self.error('next inside next is not GR(1)', tok.col)
            self.in_next = True
            node = self.want_bool(self.expr(UNARY_OPERAND))
            self.in_next = False
            return _Node(node.ir, 'bool', tok.col)
        if tok.kind == 'op' and tok.text in TEMPORAL_UNARY:
            self.error(f'temporal operator {tok.text!r} is not GR(1) (liveness goes in '
                       '[ENV_LIVENESS]/[SYS_LIVENESS], one GF condition a line)', tok.col)
        if tok.kind == 'op' and tok.text == '-':
            self.error('negative literals are not supported (write the comparison the other '
                       'way round)', tok.col)
        return self.primary(tok)

    def primary(self, tok):
        if tok.kind == 'num':
            return _Node(IntConst(int(tok.text)), 'int', tok.col)
        if tok.kind == 'id':
            return self.variable(tok)
        if tok.text in ('TRUE', 'FALSE'):
            return _Node(Const(tok.text == 'TRUE'), 'bool', tok.col)
        if tok.text in ('(', '['):
            close = ')' if tok.text == '(' else ']'
            node = self.expr(0)
            end = self.peek()
            if end is None or end.text != close:
                self.error(f'{tok.text!r} at column {tok.col} is not closed by {close!r}',
                           end.col if end else self.end_col())
            self.pos += 1
            if close == ']':
                self.want_bool(node)
            return _Node(node.ir, node.sort, tok.col)
        self.error(f'expected a formula or number, got {tok.shown()!r}', tok.col)

    def variable(self, tok):
        var = self.vars.get(tok.text)
        if var is None:
            self.error(f'unknown variable {tok.text!r}', tok.col)
        if tok.primes > 1:
            self.error(f'{tok.shown()!r}: one prime at most (next of next is not GR(1))',
                       tok.col)
        if tok.primes and self.in_next:
            self.error(f'{tok.shown()!r} inside next: the variable would be primed twice',
                       tok.col)
        primed = bool(tok.primes) or self.in_next
        check_read(self.section, var, primed, self.source, self.line, tok.col)
        if var.boolean:
            return _Node(Ref(var.name, primed), 'bool', tok.col, var=var.name)
        return _Node(IntRef(var.name, primed), 'int', tok.col, var=var.name)


def declaration(text: str, owner: str, source: str, line: int) -> tuple[Var, int]:
    """``name`` or ``name:lo...hi`` -> (Var, column of the name)."""
    m = _DECL.match(text)
    col = len(text) - len(text.lstrip()) + 1
    if not m:
        raise SpecError(f'malformed declaration {text.strip()!r} (expected name or '
                        'name:lo...hi)', source, line, col)
    name = m.group(1)
    if name in KEYWORDS:
        raise SpecError(f'{name!r} is a keyword and cannot name a variable', source, line, col)
    if m.group(2) is None:
        return Var(name, owner), col
    lo, hi = int(m.group(2)), int(m.group(3))
    if lo > hi:
        raise SpecError(f'empty range {lo}...{hi} for {name!r} (need lo <= hi)',
                        source, line, col)
    return Var(name, owner, lo, hi, boolean=False), col


def _bit_names(vars_: dict[str, Var]) -> dict[str, tuple[str, int]]:
    """The compiler's boolean names for integer bits: ``x@0.lo.hi`` then ``x@1``, ``x@2``…"""
    out = {}
    for v in vars_.values():
        if not v.boolean:
            for k in range(v.width):
                out[f'{v.name}@0.{v.lo}.{v.hi}' if k == 0 else f'{v.name}@{k}'] = (v.name, k)
    return out


def is_polish(toks: list[str], names) -> bool:
    """The compiler's test: the line is slugsin if it has a ``$`` or reads as a prefix formula.

    Read right to left over boolean names, ``0``/``1``, ``!`` and binary ``& | ^``, the
    stack must end with exactly one formula.
    """
    if '$' in toks:
        return True
    depth = 0
    for tok in reversed(toks):
        if tok in slugsin.BINARY:
            if depth < 2:
                return False
            depth -= 1
        elif tok == '!':
            continue
        elif tok in ('0', '1') or tok.rstrip("'") in names and tok.count("'") <= 1:
            depth += 1
        else:
            return False
    return depth == 1


def parse(text: str, source: str = '') -> SymbolicSpec:
    """Parse structured-slugs text into the IR; SpecError names the line and column."""
    builder = SpecBuilder(source, spec_name(source))
    lines = content_lines(text, source)
    for ln in lines:
        if ln.section in OWNER:
            var, col = declaration(ln.text, OWNER[ln.section], source, ln.number)
            builder.declare(var, ln.number, col)
    bits = _bit_names(builder.vars)
    booleans = {n for n, v in builder.vars.items() if v.boolean} | set(bits)
    for ln in lines:
        if ln.section in OWNER:
            continue
        words = slugsin.tokens(ln.text)
        if is_polish([w for w, _ in words], booleans):
            def resolve(name, primed, col, _ln=ln):
                if name in bits:
                    var_name, k = bits[name]
                    node = Bit(var_name, k, primed)
                elif name in builder.vars and builder.vars[name].boolean:
                    var_name, node = name, Ref(name, primed)
                else:
                    raise SpecError(f'unknown boolean variable {name!r}', source, _ln.number,
                                    col)
                check_read(_ln.section, builder.vars[var_name], primed, source, _ln.number,
                           col)
                return node
            expr = slugsin.parse_formula(words, resolve, source, ln.number)
        else:
            toks = lex(ln.text, source, ln.number)
            expr = _Parser(toks, builder.vars, ln.section, source, ln.number).formula()
        builder.add(ln.section, expr)
    return builder.build()


def load(path: str) -> SymbolicSpec:
    """Parse a structured-slugs file (SpecError when it cannot be read)."""
    return parse(read_spec(path), str(path))
