"""The layout both slugs formats share: ``[SECTION]`` headers, ``#`` comments, one conjunct a line.

Which variables a section may read follows slugs' reader (``GR1Context::init`` in
VerifiableRobotics/slugs ``src/synthesisContextBasics.cpp``): ENV_INIT reads inputs only,
SYS_INIT inputs and outputs, ENV_TRANS also next inputs, SYS_TRANS and the liveness sections
everything. Sections may repeat; their lines accumulate. An empty liveness section stands for
TRUE, as in slugs.
"""
from __future__ import annotations

from dataclasses import dataclass
import re

from rsr_ros.core.symbolic.spec import And, Const, SymbolicSpec, TRUE, Var
from rsr_ros.specs import SpecError

#: The sections of a GR(1) spec, in the order docs/specs.md lists them.
SECTIONS = ('INPUT', 'OUTPUT', 'ENV_INIT', 'SYS_INIT', 'ENV_TRANS', 'SYS_TRANS',
            'ENV_LIVENESS', 'SYS_LIVENESS')
#: Sections of slugs' incomplete-information extensions, which GR(1) here does not cover.
UNSUPPORTED = ('OBSERVABLE_INPUT', 'UNOBSERVABLE_INPUT', 'CONTROLLABLE_INPUT')
#: Declaration sections and the owner of what they declare.
OWNER = {'INPUT': 'env', 'OUTPUT': 'sys'}
#: (owner, primed) pairs a formula section may read.
READS = {
    'ENV_INIT': {('env', False)},
    'SYS_INIT': {('env', False), ('sys', False)},
    'ENV_TRANS': {('env', False), ('sys', False), ('env', True)},
    'SYS_TRANS': {('env', False), ('sys', False), ('env', True), ('sys', True)},
    'ENV_LIVENESS': {('env', False), ('sys', False), ('env', True), ('sys', True)},
    'SYS_LIVENESS': {('env', False), ('sys', False), ('env', True), ('sys', True)},
}
_HEADER = re.compile(r'\[\s*([A-Za-z_]+)\s*\]$')


@dataclass(frozen=True)
class Line:
    """One content line: its section, 1-based number and text (comment cut, columns kept)."""

    section: str
    number: int
    text: str


def content_lines(text: str, source: str) -> list[Line]:
    """Split a spec into its non-empty lines tagged with their section; reject bad headers."""
    section = None
    lines = []
    for number, raw in enumerate(text.splitlines(), 1):
        body = raw.split('#', 1)[0]
        stripped = body.strip()
        if not stripped:
            continue
        col = len(body) - len(body.lstrip()) + 1
        m = _HEADER.match(stripped)
        if m is None and stripped.startswith('[') and section not in READS:
            raise SpecError(f'malformed section header {stripped!r} (expected e.g. [INPUT])',
                            source, number, col)
        if m is not None:
            name = m.group(1)
            if name in UNSUPPORTED:
                raise SpecError(f'section [{name}] (slugs incomplete-information extension) '
                                'is not supported', source, number, col)
            if name not in SECTIONS:
                raise SpecError(f'unknown section [{name}] (known: '
                                + ', '.join(SECTIONS) + ')', source, number, col)
            section = name
            continue
        if section is None:
            raise SpecError('line outside any section (a header such as [INPUT] must come '
                            'first)', source, number, col)
        lines.append(Line(section, number, body))
    return lines


def check_read(section: str, var: Var, primed: bool, source: str, line: int, col: int):
    """Raise SpecError when ``section`` may not read ``var`` (primed or not), as slugs does."""
    if (var.owner, primed) in READS[section]:
        return
    kind = 'input' if var.owner == 'env' else 'output'
    name = var.name + ("'" if primed else '')
    allowed = {'ENV_INIT': 'unprimed inputs', 'SYS_INIT': 'unprimed inputs and outputs',
               'ENV_TRANS': 'inputs, outputs and next inputs'}[section]
    raise SpecError(f'{section} may read only {allowed}; {name} is a '
                    f'{"next " if primed else ""}{kind}', source, line, col)


class SpecBuilder:
    """Collects declarations and per-section conjuncts, then builds the SymbolicSpec."""

    def __init__(self, source: str, name: str):
        self.source = source
        self.name = name
        self.vars: dict[str, Var] = {}
        self.parts: dict[str, list] = {s: [] for s in SECTIONS if s not in OWNER}

    def declare(self, var: Var, line: int, col: int) -> None:
        """Add a variable; a second declaration of the same name is an error."""
        if var.name in self.vars:
            raise SpecError(f'variable {var.name!r} declared twice', self.source, line, col)
        self.vars[var.name] = var

    def add(self, section: str, expr) -> None:
        """Conjoin ``expr`` to a formula section (a liveness line is one more condition)."""
        self.parts[section].append(expr)

    def build(self) -> SymbolicSpec:
        """The spec: conjunctions of the init/trans lines, liveness TRUE when none given."""
        def conj(items):
            return TRUE if not items else items[0] if len(items) == 1 else And(tuple(items))
        env_live = tuple(self.parts['ENV_LIVENESS']) or (Const(True),)
        sys_live = tuple(self.parts['SYS_LIVENESS']) or (Const(True),)
        return SymbolicSpec(vars=tuple(self.vars.values()),
                            env_init=conj(self.parts['ENV_INIT']),
                            sys_init=conj(self.parts['SYS_INIT']),
                            env_safety=conj(self.parts['ENV_TRANS']),
                            sys_safety=conj(self.parts['SYS_TRANS']),
                            env_liveness=env_live, sys_liveness=sys_live,
                            name=self.name, source=self.source)


def spec_name(source: str) -> str:
    """A spec's name from its file path: the base name without extension."""
    base = source.replace('\\', '/').rsplit('/', 1)[-1]
    return base.rsplit('.', 1)[0] if '.' in base else base
