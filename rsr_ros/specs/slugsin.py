"""The slugsin format: boolean variables, formulas in Polish (prefix) notation, one per line.

Operators ``! & | ^``, constants ``0 1``, ``x'`` the next value of x, and memory buffers:
``$ n f0 … f(n-1)`` evaluates to f(n-1) where each fi may recall an earlier fj of the same
(innermost) buffer as ``? j`` (slugs' ``parseBooleanFormulaRecurse``; VerifiableRobotics/slugs
doc/input_formats.md). A recalled formula is the same IR object, so the IR is a DAG.
Tokens are separated by whitespace; ``#`` starts a comment. Variables are declared one a line
in [INPUT]/[OUTPUT], anywhere in the file.
"""
from __future__ import annotations

import re
from typing import Callable

from rsr_ros.core.symbolic.spec import And, Const, Not, Or, Ref, SymbolicSpec, Var, Xor
from rsr_ros.specs import read_spec, SpecError
from rsr_ros.specs.sections import check_read, content_lines, OWNER, spec_name, SpecBuilder

#: Binary operators and the IR node each builds.
BINARY = {'&': And, '|': Or, '^': Xor}
#: Tokens that cannot be variable names.
RESERVED = frozenset(['!', '&', '|', '^', '$', '?', '0', '1'])
_TOKEN = re.compile(r'\S+')
_COUNT = re.compile(r'[0-9]+$')

#: resolve(name, primed, col) -> IR expression for a variable token.
Resolver = Callable[[str, bool, int], object]


def tokens(text: str) -> list[tuple[str, int]]:
    """Whitespace-separated tokens of a line with their 1-based columns."""
    return [(m.group(0), m.start() + 1) for m in _TOKEN.finditer(text)]


class _Frame:
    """An operator or memory buffer waiting for its operands."""

    __slots__ = ('op', 'need', 'args', 'col')

    def __init__(self, op: str, need: int, col: int):
        self.op, self.need, self.args, self.col = op, need, [], col


def _combine(op: str, args: list):
    if op == '!':
        return Not(args[0])
    if op == '$':
        return args[-1]
    if op == '^':
        return Xor(args[0], args[1])
    cls = BINARY[op]
    flat = []
    for a in args:
        flat.extend(a.args if isinstance(a, cls) else (a,))
    return cls(tuple(flat))


def parse_formula(toks: list[tuple[str, int]], resolve: Resolver, source: str, line: int):
    """One Polish-notation formula from ``toks``; iterative, so nesting depth is unbounded."""
    stack: list[_Frame] = []
    done = None
    i = 0

    def deliver(value):
        while stack:
            frame = stack[-1]
            frame.args.append(value)
            if len(frame.args) < frame.need:
                return None
            stack.pop()
            value = _combine(frame.op, frame.args)
        return value

    def count(after: str, col: int) -> int:
        if i + 1 >= len(toks) or not _COUNT.match(toks[i + 1][0]):
            what = 'end of line' if i + 1 >= len(toks) else repr(toks[i + 1][0])
            raise SpecError(f"'{after}' needs a number after it, got {what}", source, line, col)
        return int(toks[i + 1][0])

    while i < len(toks):
        tok, col = toks[i]
        if done is not None:
            raise SpecError(f'stray token {tok!r} after a complete formula', source, line, col)
        value = None
        if tok == '!':
            stack.append(_Frame('!', 1, col))
        elif tok in BINARY:
            stack.append(_Frame(tok, 2, col))
        elif tok == '$':
            n = count('$', col)
            if n < 1:
                raise SpecError("'$ 0': a memory buffer needs at least one element",
                                source, line, col)
            stack.append(_Frame('$', n, col))
            i += 1
        elif tok == '?':
            k = count('?', col)
            buffer = next((f for f in reversed(stack) if f.op == '$'), None)
            if buffer is None:
                raise SpecError(f"'? {k}' outside a memory buffer ($)", source, line, col)
            if k >= len(buffer.args):
                raise SpecError(f"'? {k}' recalls element {k} of the buffer at column "
                                f'{buffer.col}, which has {len(buffer.args)} stored so far',
                                source, line, col)
            value = buffer.args[k]
            i += 1
        elif tok in ('0', '1'):
            value = Const(tok == '1')
        else:
            name, primed = tok, False
            if name.endswith("'"):
                name, primed = name[:-1], True
            if not name or "'" in name:
                raise SpecError(f'malformed variable token {tok!r}', source, line, col)
            value = resolve(name, primed, col)
        if value is not None:
            done = deliver(value)
        i += 1
    if done is None:
        if not stack:
            raise SpecError('empty formula', source, line, 1)
        frame = stack[-1]
        raise SpecError(f'premature end of line: {frame.op!r} at column {frame.col} needs '
                        f'{frame.need} operand(s), got {len(frame.args)}', source, line,
                        len(toks) and toks[-1][1] + len(toks[-1][0]))
    return done


def check_name(name: str, source: str, line: int, col: int) -> None:
    """Reject declared names that a slugsin formula could not refer to."""
    if name in RESERVED or "'" in name or not _TOKEN.fullmatch(name):
        raise SpecError(f'invalid variable name {name!r} (no whitespace or prime; not one of '
                        + ' '.join(sorted(RESERVED)) + ')', source, line, col)


def parse(text: str, source: str = '') -> SymbolicSpec:
    """Parse slugsin text into the IR; SpecError names the line and column of a mistake."""
    builder = SpecBuilder(source, spec_name(source))
    lines = content_lines(text, source)
    for ln in lines:
        if ln.section not in OWNER:
            continue
        toks = tokens(ln.text)
        name, col = toks[0]
        if len(toks) > 1:
            raise SpecError(f'one variable per line in [{ln.section}], got stray '
                            f'{toks[1][0]!r}', source, ln.number, toks[1][1])
        check_name(name, source, ln.number, col)
        builder.declare(Var(name, OWNER[ln.section]), ln.number, col)
    for ln in lines:
        if ln.section in OWNER:
            continue
        toks = tokens(ln.text)

        def resolve(name, primed, col, _ln=ln):
            var = builder.vars.get(name)
            if var is None:
                raise SpecError(f'unknown variable {name!r}', source, _ln.number, col)
            check_read(_ln.section, var, primed, source, _ln.number, col)
            return Ref(name, primed)
        builder.add(ln.section, parse_formula(toks, resolve, source, ln.number))
    return builder.build()


def load(path: str) -> SymbolicSpec:
    """Parse a slugsin file (SpecError when it cannot be read)."""
    return parse(read_spec(path), str(path))
