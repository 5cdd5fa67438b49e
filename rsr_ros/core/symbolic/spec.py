"""The symbolic GR(1) spec IR shared by the spec parsers and the symbolic backend.

A spec is (G S_E ∧ ⋀_i GF E_i) → (G S_A ∧ ⋀_j GF F_j) over boolean and bounded-integer
variables, written as an immutable expression AST (no BDDs here, pure Python).  Integers are
bit-blasted as the structured-slugs compiler does (VerifiableRobotics/slugs,
tools/StructuredSlugsParser/compiler.py): a var with range lo..hi stores value - lo in
ceil(log2(hi - lo + 1)) bits ``name@0`` (LSB), ``name@1``, ...; codes beyond hi - lo are
excluded by conjoining range constraints to the owner's init and safety (the solver does it).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator, Union

#: Owners of a variable: the environment chooses inputs, the system outputs.
OWNERS = ('env', 'sys')
#: Comparison operators of ``Cmp``.
CMP_OPS = ('=', '!=', '<', '<=', '>', '>=')


@dataclass(frozen=True)
class Var:
    """A variable of the game: boolean (lo=0, hi=1) or an integer in lo..hi."""

    name: str
    owner: str
    lo: int = 0
    hi: int = 1
    boolean: bool = True

    def __post_init__(self):
        if self.owner not in OWNERS:
            raise ValueError(f'variable {self.name!r}: owner must be env or sys, '
                             f'got {self.owner!r}')
        if self.hi < self.lo:
            raise ValueError(f'variable {self.name!r}: empty range {self.lo}..{self.hi}')
        if self.boolean and (self.lo, self.hi) != (0, 1):
            raise ValueError(f'boolean variable {self.name!r} must have range 0..1')

    @property
    def width(self) -> int:
        """Number of boolean variables after bit-blasting (1 for a boolean)."""
        return 1 if self.boolean else bit_width(self.lo, self.hi)

    @property
    def bits(self) -> tuple[str, ...]:
        """Names of the boolean variables encoding it: the name itself or ``name@k``."""
        if self.boolean:
            return (self.name,)
        return tuple(f'{self.name}@{k}' for k in range(self.width))


def bit_width(lo: int, hi: int) -> int:
    """ceil(log2(hi - lo + 1)) bits store value - lo; a one-value range needs none."""
    return (hi - lo).bit_length()


# --- boolean expressions -----------------------------------------------------------------

@dataclass(frozen=True)
class Const:
    """TRUE or FALSE."""

    value: bool


@dataclass(frozen=True)
class Ref:
    """A boolean variable, current (``x``) or next (``x'``)."""

    name: str
    primed: bool = False


@dataclass(frozen=True)
class Not:
    """¬x."""

    x: 'Expr'


@dataclass(frozen=True)
class And:
    """Conjunction of args (TRUE when empty)."""

    args: tuple


@dataclass(frozen=True)
class Or:
    """Disjunction of args (FALSE when empty)."""

    args: tuple


@dataclass(frozen=True)
class Implies:
    """a → b."""

    a: 'Expr'
    b: 'Expr'


@dataclass(frozen=True)
class Iff:
    """a ↔ b."""

    a: 'Expr'
    b: 'Expr'


@dataclass(frozen=True)
class Xor:
    """a ⊕ b."""

    a: 'Expr'
    b: 'Expr'


@dataclass(frozen=True)
class Bit:
    """Bit ``index`` (LSB = 0) of integer variable ``name``'s encoding (value - lo)."""

    name: str
    index: int
    primed: bool = False


# --- integer terms -----------------------------------------------------------------------

@dataclass(frozen=True)
class IntConst:
    """An integer literal."""

    value: int


@dataclass(frozen=True)
class IntRef:
    """An integer variable's value (lo..hi), current or next."""

    name: str
    primed: bool = False


@dataclass(frozen=True)
class Add:
    """a + b (unbounded integers; the solver widens as needed)."""

    a: 'Term'
    b: 'Term'


@dataclass(frozen=True)
class Sub:
    """a - b."""

    a: 'Term'
    b: 'Term'


@dataclass(frozen=True)
class Mul:
    """a · b with b a constant."""

    a: 'Term'
    b: IntConst


@dataclass(frozen=True)
class Cmp:
    """Integer comparison a op b, a boolean."""

    op: str
    a: 'Term'
    b: 'Term'

    def __post_init__(self):
        if self.op not in CMP_OPS:
            raise ValueError(f'unknown comparison {self.op!r}')


Expr = Union[Const, Ref, Not, And, Or, Implies, Iff, Xor, Bit, Cmp]
Term = Union[IntConst, IntRef, Add, Sub, Mul]

TRUE = Const(True)
FALSE = Const(False)


def children(e) -> tuple:
    """The direct sub-expressions/terms of an expression or term."""
    if isinstance(e, (And, Or)):
        return tuple(e.args)
    if isinstance(e, Not):
        return (e.x,)
    if isinstance(e, (Implies, Iff, Xor, Add, Sub, Mul, Cmp)):
        return (e.a, e.b)
    return ()


def walk(e) -> Iterator:
    """All nodes of an expression, pre-order (iterative: deep specs do not hit recursion)."""
    stack = [e]
    while stack:
        node = stack.pop()
        yield node
        stack.extend(reversed(children(node)))


def references(e) -> set[tuple[str, bool]]:
    """The (variable name, primed) pairs an expression reads."""
    return {(n.name, n.primed) for n in walk(e) if isinstance(n, (Ref, IntRef, Bit))}


@dataclass
class SymbolicSpec:
    """A GR(1) spec: env/sys variables, init, safety (may use primed) and liveness.

    Slugs semantics (src/synthesisContextBasics.cpp): env_init reads inputs only, sys_init
    inputs and outputs; env_safety may read primed inputs but not primed outputs; sys_safety
    and both liveness lists read everything, primed or not.
    """

    vars: tuple[Var, ...]  # noqa: A003 (the agreed IR name)
    env_init: Expr = TRUE
    sys_init: Expr = TRUE
    env_safety: Expr = TRUE
    sys_safety: Expr = TRUE
    env_liveness: tuple = ()
    sys_liveness: tuple = ()
    name: str = ''
    source: str = ''
    _by_name: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        self.vars = tuple(self.vars)
        self.env_liveness = tuple(self.env_liveness)
        self.sys_liveness = tuple(self.sys_liveness)
        for v in self.vars:
            if v.name in self._by_name:
                raise ValueError(f'{self.source or "spec"}: variable {v.name!r} declared twice')
            self._by_name[v.name] = v

    @property
    def env_vars(self) -> tuple[Var, ...]:
        return tuple(v for v in self.vars if v.owner == 'env')

    @property
    def sys_vars(self) -> tuple[Var, ...]:
        return tuple(v for v in self.vars if v.owner == 'sys')

    @property
    def num_bits(self) -> int:
        """Total boolean variables after bit-blasting (unprimed)."""
        return sum(v.width for v in self.vars)

    def var(self, name: str) -> Var:
        """The variable called ``name`` (KeyError naming it when undeclared)."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f'{self.source or "spec"}: undeclared variable {name!r}') from None

    def validate(self) -> None:
        """Raise ValueError when a section reads an undeclared or wrongly primed variable."""
        where = self.source or self.name or 'spec'
        sections = [('env_init', self.env_init, False, False),
                    ('sys_init', self.sys_init, False, False),
                    ('env_safety', self.env_safety, True, False),
                    ('sys_safety', self.sys_safety, True, True)]
        sections += [(f'env_liveness[{k}]', e, True, True)
                     for k, e in enumerate(self.env_liveness)]
        sections += [(f'sys_liveness[{k}]', e, True, True)
                     for k, e in enumerate(self.sys_liveness)]
        for section, expr, env_primed, sys_primed in sections:
            for node in walk(expr):
                if not isinstance(node, (Ref, IntRef, Bit)):
                    continue
                v = self._by_name.get(node.name)
                if v is None:
                    raise ValueError(f'{where}: {section} reads undeclared variable '
                                     f'{node.name!r}')
                if isinstance(node, Ref) != v.boolean and not isinstance(node, Bit):
                    kind = 'boolean' if v.boolean else 'integer'
                    raise ValueError(f'{where}: {section} uses {kind} variable {node.name!r} '
                                     'with the wrong sort')
                if isinstance(node, Bit) and (v.boolean or not 0 <= node.index < v.width):
                    raise ValueError(f'{where}: {section}: no bit {node.index} of '
                                     f'{node.name!r}')
                if section == 'env_init' and v.owner == 'sys':
                    raise ValueError(f'{where}: env_init may not read output {node.name!r}')
                allowed = env_primed if v.owner == 'env' else sys_primed
                if node.primed and not allowed:
                    raise ValueError(f"{where}: {section} may not read {node.name}'")
