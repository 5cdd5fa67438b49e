"""Spec parsers (slugsin, structured slugs): features, error positions, and equivalence."""
import importlib
import itertools
from pathlib import Path

import pytest

from rsr_ros.core.symbolic.spec import (Add, And, Bit, Cmp, Const, Iff, Implies, IntConst, IntRef,
                                        Mul, Not, Or, Ref, Sub, Xor)
from rsr_ros.errors import UsageError
from rsr_ros.specs import formats, slugsin, SpecError, structured_slugs
from rsr_ros.specs.families import FAMILIES

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / 'specs' / 'examples'


def evaluate(e, env):
    """Independent IR evaluator: ``env`` maps (name, primed) to a value (ints as values)."""
    if isinstance(e, Const):
        return e.value
    if isinstance(e, IntConst):
        return e.value
    if isinstance(e, (Ref, IntRef)):
        return env[(e.name, e.primed)]
    if isinstance(e, Bit):
        return bool((env[(e.name, e.primed)] >> e.index) & 1)
    if isinstance(e, Not):
        return not evaluate(e.x, env)
    if isinstance(e, And):
        return all(evaluate(a, env) for a in e.args)
    if isinstance(e, Or):
        return any(evaluate(a, env) for a in e.args)
    a, b = evaluate(e.a, env), evaluate(e.b, env)
    if isinstance(e, Implies):
        return (not a) or b
    if isinstance(e, Iff):
        return a == b
    if isinstance(e, Xor):
        return a != b
    if isinstance(e, Add):
        return a + b
    if isinstance(e, Sub):
        return a - b
    if isinstance(e, Mul):
        return a * b
    return {'=': a == b, '!=': a != b, '<': a < b, '<=': a <= b, '>': a > b,
            '>=': a >= b}[e.op]


def one_line(decls, section, line):
    """A structured spec with the given [INPUT] declarations and one formula line."""
    return structured_slugs.parse(f'[INPUT]\n{decls}\n[{section}]\n{line}\n', 't.ss')


def trans(spec):
    return spec.sys_safety


def error_at(parse, text):
    with pytest.raises(SpecError) as info:
        parse(text, 'f.spec')
    e = info.value
    return e.line, e.col, e.reason


# --- slugsin ---------------------------------------------------------------------------

SLUGSIN = """# leading comment
[INPUT]
a
b

[OUTPUT]
c
[ENV_INIT]
! a
[SYS_TRANS]
| & a' c' ^ b 1   # trailing comment
[SYS_TRANS]
$ 3 & a b | ? 0 c ! ? 1
[SYS_LIVENESS]
c
[ENV_LIVENESS]
a
b'
"""


def test_slugsin_sections_operators_and_memory():
    spec = slugsin.parse(SLUGSIN, 'x/demo.slugsin')
    assert spec.name == 'demo' and spec.source == 'x/demo.slugsin'
    assert [(v.name, v.owner, v.boolean) for v in spec.vars] == [
        ('a', 'env', True), ('b', 'env', True), ('c', 'sys', True)]
    assert spec.env_init == Not(Ref('a'))
    first, second = spec.sys_safety.args           # repeated sections accumulate
    assert first == Or((And((Ref('a', True), Ref('c', True))), Xor(Ref('b'), Const(True))))
    # $ 3 f0 f1 f2 is f2 = !f1 with f1 = f0 | c, f0 = a & b: recalls are the same objects
    assert isinstance(second, Not) and isinstance(second.x, Or)
    f0 = second.x.args[0]
    assert f0 == And((Ref('a'), Ref('b')))
    assert spec.sys_liveness == (Ref('c'),)
    assert spec.env_liveness == (Ref('a'), Ref('b', True))
    assert spec.sys_init == Const(True)


def test_slugsin_memory_recall_shares_objects_and_nests():
    text = '[INPUT]\na\n[ENV_TRANS]\n$ 3 ! a $ 2 a ? 0 & ? 0 ? 1\n'
    e = slugsin.parse(text).env_safety
    # outer: f0 = !a, f1 = inner buffer (a, ? 0 -> inner f0 = a) = a, f2 = f0 & f1
    assert e == And((Not(Ref('a')), Ref('a')))
    assert e.args[0] is not e.args[1]
    shared = slugsin.parse('[INPUT]\na\n[ENV_TRANS]\n$ 2 ! a & ? 0 ? 0\n').env_safety
    assert shared.args[0] is shared.args[1]


def test_slugsin_empty_liveness_is_true_and_deep_nesting_is_iterative():
    n = 5000
    text = '[INPUT]\na\n[ENV_INIT]\n' + '! ' * n + 'a\n'
    spec = slugsin.parse(text)
    assert spec.env_liveness == (Const(True),) and spec.sys_liveness == (Const(True),)
    depth, e = 0, spec.env_init
    while isinstance(e, Not):
        depth, e = depth + 1, e.x
    assert depth == n and e == Ref('a')


@pytest.mark.parametrize('text, line, col, words', [
    ('[INPUT]\na\n[ENV_INIT]\n& a zz\n', 4, 5, "unknown variable 'zz'"),
    ('[INPUT]\na\n[ENV_INIT]\n  & a a a\n', 4, 9, "stray token 'a'"),
    ('[INPUT]\na\n[ENV_INIT]\n& a\n', 4, 4, "premature end of line: '&' at column 1"),
    ('[INPUT]\na\n[ENV_INIT]\n& ? 0 a\n', 4, 3, 'outside a memory buffer'),
    ('[INPUT]\na\n[ENV_INIT]\n$ 2 a ? 1\n', 4, 7, 'which has 1 stored so far'),
    ('[INPUT]\na\n[ENV_INIT]\n$ 0 a\n', 4, 1, 'at least one element'),
    ('[INPUT]\na\n[ENV_INIT]\n$ x a\n', 4, 1, "'$' needs a number after it, got 'x'"),
    ('[INPUT]\na\n[OUTPUT]\nb\n[ENV_INIT]\n| a b\n', 6, 5, 'ENV_INIT may read only unprimed'),
    ("[INPUT]\na\n[OUTPUT]\nb\n[ENV_TRANS]\n| a b'\n", 6, 5, "; b' is a next output"),
    ("[INPUT]\na\n[SYS_INIT]\na'\n", 4, 1, "; a' is a next input"),
    ('a\n[INPUT]\nb\n', 1, 1, 'line outside any section'),
    ('[INPUT]\na\n[OBSERVABLE_INPUT]\nb\n', 3, 1, 'not supported'),
    ('[INPUT]\na\n  [SYS_TRANSITIONS]\n', 3, 3, 'unknown section [SYS_TRANSITIONS]'),
    ('[INPUT]\na\n[OUTPUT]\na\n', 4, 1, "'a' declared twice"),
    ('[INPUT]\n&\n', 2, 1, 'invalid variable name'),
    ('[INPUT]\na b\n', 2, 3, "one variable per line in [INPUT], got stray 'b'"),
    ("[INPUT]\na\n[ENV_INIT]\na''\n", 4, 1, 'malformed variable token'),
])
def test_slugsin_errors_name_line_and_column(text, line, col, words):
    got_line, got_col, reason = error_at(slugsin.parse, text)
    assert (got_line, got_col) == (line, col), reason
    assert words in reason


def test_spec_error_is_a_usage_error_with_position_prefix():
    with pytest.raises(UsageError, match=r'^f\.spec:4:5: unknown variable'):
        slugsin.parse('[INPUT]\na\n[ENV_INIT]\n& a zz\n', 'f.spec')
    with pytest.raises(SpecError, match=r'nope\.slugsin: cannot read spec'):
        formats.load(str(EXAMPLES / 'nope.slugsin'))
    with pytest.raises(SpecError, match="unknown spec format '.txt'"):
        formats.load('spec.txt')


# --- structured slugs ------------------------------------------------------------------

def test_structured_declarations_and_ranges():
    spec = structured_slugs.parse('[INPUT]\nb:0...10\n a\n[OUTPUT]\nc : 2 ... 8\nd\ne:3...3\n')
    got = [(v.name, v.owner, v.lo, v.hi, v.boolean, v.width) for v in spec.vars]
    assert got == [('b', 'env', 0, 10, False, 4), ('a', 'env', 0, 1, True, 1),
                   ('c', 'sys', 2, 8, False, 3), ('d', 'sys', 0, 1, True, 1),
                   ('e', 'sys', 3, 3, False, 0)]
    assert spec.num_bits == 9


def test_structured_precedence_follows_the_grammar():
    decl = 'a\nb\nc\nx:0...7\ny:0...7'
    A, B, C = Ref('a'), Ref('b'), Ref('c')
    cases = {
        'a | b & c': Or((A, And((B, C)))),
        'a ^ b | c': Xor(A, Or((B, C))),
        'a -> b ^ c': Implies(A, Xor(B, C)),
        'a <-> b -> c': Iff(A, Implies(B, C)),
        'a -> b -> c': Implies(Implies(A, B), C),            # left-associative (grammar.wi)
        '! a & b': And((Not(A), B)),
        '! x = 1': Not(Cmp('=', IntRef('x'), IntConst(1))),
        'x + 1 <= 2 * y - 3 & a': And((Cmp('<=', Add(IntRef('x'), IntConst(1)),
                                           Sub(Mul(IntRef('y'), IntConst(2)), IntConst(3))),
                                       A)),
        'x - y + 1 = 0': Cmp('=', Add(Sub(IntRef('x'), IntRef('y')), IntConst(1)), IntConst(0)),
        '(x + 1) = y': Cmp('=', Add(IntRef('x'), IntConst(1)), IntRef('y')),
        '[a || b] && TRUE /\\ ~FALSE': And((Or((A, B)), Const(True), Not(Const(False)))),
        'a \\/ b --> c <--> a': Iff(Implies(Or((A, B)), C), A),
    }
    for line, want in cases.items():
        assert one_line(decl, 'ENV_INIT', line).env_init == want, line


def test_structured_next_and_primes():
    spec = structured_slugs.parse('[INPUT]\nx:0...3\n[OUTPUT]\nd\n[SYS_TRANS]\n'
                                  "X (d & x = 1)\nnext(x) = x + 1\n() ! d\nx' > x -> d'\n")
    # next takes a whole comparison (grammar.wi: a comparison is an atomic formula), so
    # next(x) = x + 1 is next(x = x + 1), i.e. x' = x' + 1 (always false), not x' = x + 1
    nx, succ, nd, mono = spec.sys_safety.args
    assert nx == And((Ref('d', True), Cmp('=', IntRef('x', True), IntConst(1))))
    assert succ == Cmp('=', IntRef('x', True), Add(IntRef('x', True), IntConst(1)))
    assert nd == Not(Ref('d', True))
    assert mono == Implies(Cmp('>', IntRef('x', True), IntRef('x')), Ref('d', True))


def test_structured_polish_lines_are_slugsin_with_bit_names():
    spec = structured_slugs.parse('[INPUT]\na\nb:0...10\n[ENV_TRANS]\n! a\n& a b@3\n'
                                  "| b@0.0.10' 0\n$ 1 a\n")
    assert spec.env_safety.args == (Not(Ref('a')), And((Ref('a'), Bit('b', 3))),
                                    Or((Bit('b', 0, True), Const(False))), Ref('a'))


def test_structured_semantics_by_evaluation():
    """Each parsed formula means what the format says on every assignment (exact integers)."""
    decl = 'x:0...5\ny:2...4\na'
    lines = {
        'x + 1 <= y - 2': lambda x, y, a, xn: x + 1 <= y - 2,
        "x' = x + 1 | (x = 5 & x' = 0)": lambda x, y, a, xn: xn == x + 1 or (x, xn) == (5, 0),
        '2 * x > y + 3 ^ a': lambda x, y, a, xn: (2 * x > y + 3) != a,
        '!(x != y) -> a': lambda x, y, a, xn: x != y or a,
        "x - x' >= 0 <-> x' <= x": lambda x, y, a, xn: True,
    }
    for line, fn in lines.items():
        e = one_line(decl, 'SYS_TRANS', line).sys_safety
        for x, y, a, xn in itertools.product(range(6), range(2, 5), (False, True), range(6)):
            env = {('x', False): x, ('y', False): y, ('a', False): a, ('x', True): xn}
            assert evaluate(e, env) == fn(x, y, a, xn), (line, x, y, a, xn)


@pytest.mark.parametrize('text, line, col, words', [
    ('[INPUT]\na\n[ENV_INIT]\na & zz\n', 4, 5, "unknown variable 'zz'"),
    ('[INPUT]\nx:0...3\n[ENV_INIT]\n!x\n', 4, 2, "'x' is an integer"),
    ('[INPUT]\na\n[ENV_INIT]\na = 1\n', 4, 1, "'a' is boolean"),
    ('[INPUT]\nx:0...3\n[ENV_INIT]\nx = (x < 1)\n', 4, 5, "'=' takes numbers, got a formula"),
    ('[INPUT]\nx:0...3\n[ENV_INIT]\n1 < x < 3\n', 4, 7, 'comparisons do not chain'),
    ('[INPUT]\na\n[ENV_LIVENESS]\nG F a\n', 4, 1, "temporal operator 'G' is not GR(1)"),
    ('[INPUT]\na\n[ENV_LIVENESS]\n[] a\n', 4, 1, "temporal operator '[]'"),
    ('[INPUT]\na\n[ENV_LIVENESS]\na U a\n', 4, 3, "temporal operator 'U'"),
    ('[INPUT]\na\n[ENV_TRANS]\nX X a\n', 4, 3, 'next inside next'),
    ("[INPUT]\na\n[ENV_TRANS]\nX (a & a')\n", 4, 8, 'primed twice'),
    ("[INPUT]\na\n[ENV_TRANS]\na''\n", 4, 1, 'one prime at most'),
    ('[INPUT]\nx:5...1\n', 2, 1, 'empty range 5...1'),
    ('[INPUT]\n x:0..3\n', 2, 2, 'malformed declaration'),
    ('[INPUT]\nnext\n', 2, 1, 'keyword'),
    ('[INPUT]\na\n[ENV_INIT]\n(a & a\n', 4, 7, "'(' at column 1 is not closed"),
    ('[INPUT]\na\n[ENV_INIT]\na a\n', 4, 3, "unexpected 'a'"),
    ('[INPUT]\nx:0...3\n[ENV_INIT]\nx / 2 = 1\n', 4, 3, 'division'),
    ('[INPUT]\nx:0...3\n[ENV_INIT]\nx * x = 1\n', 4, 3, 'constant operand'),
    ('[INPUT]\nx:0...3\n[ENV_INIT]\nx = -1\n', 4, 5, 'negative literals'),
    ('[INPUT]\na\n[ENV_INIT]\na $ a\n', 4, 3, "stray token '$'"),   # $: read as slugsin
    ('[INPUT]\na\n[ENV_INIT]\na & %\n', 4, 5, "unexpected character '%'"),
    ('[INPUT]\na\n[ENV_INIT]\na &\n', 4, 4, 'unexpected end of line'),
    ('[INPUT]\na\n[OUTPUT]\nx:0...3\n[ENV_INIT]\na | x = 1\n', 6, 5, 'ENV_INIT may read'),
    ('[INPUT]\na\n[OUTPUT]\nx:0...3\n[ENV_TRANS]\nnext(x = 1)\n', 6, 6, "; x' is a next output"),
    ('[INPUT]\na\nb:0...3\n[ENV_TRANS]\n& a b@7\n', 5, 1, "expected a formula or number, got '&'"),
])
def test_structured_errors_name_line_and_column(text, line, col, words):
    got_line, got_col, reason = error_at(structured_slugs.parse, text)
    assert (got_line, got_col) == (line, col), reason
    assert words in reason


# --- examples and families -------------------------------------------------------------

def test_examples_parse():
    files = sorted(EXAMPLES.glob('*.slugsin')) + sorted(EXAMPLES.glob('*.structuredslugs'))
    assert len(files) >= 3
    for path in files:
        spec = formats.load(str(path))
        spec.validate()
        assert spec.vars and spec.sys_liveness


@pytest.mark.parametrize('family', sorted(FAMILIES))
def test_families_generate_parseable_specs_with_stated_sizes(family):
    fam = FAMILIES[family]
    for n in fam.sizes[:4]:
        spec = fam.spec(n)
        assert spec.num_bits == fam.variables(n), (family, n)
        spec.validate()


def test_grid_evasion_largest_size_has_26_variables():
    fam = FAMILIES['grid_evasion']
    assert fam.variables(fam.sizes[-1]) == 26 == fam.spec(fam.sizes[-1]).num_bits


# --- equivalence through the solvers ---------------------------------------------------

def _solver(name):
    try:
        return importlib.import_module(name)
    except ImportError:
        pytest.skip(f'{name} not available')


def in_range_count(sol, structured):
    """Winning states of a hand-translated slugsin solution whose codes are in range."""
    bdd = sol.enc.bdd
    ok = sol.winning
    for v in structured.vars:
        if v.boolean:
            continue
        codes = bdd.false
        for c in range(v.hi - v.lo + 1):
            cube = bdd.true
            for k in range(v.width):
                bit = bdd.var(f'{v.name}@{k}')
                cube &= bit if (c >> k) & 1 else ~bit
            codes |= cube
        ok &= codes
    return sol.enc.count(ok)


def test_structured_and_hand_translated_slugsin_agree_symbolically():
    g = _solver('rsr_ros.core.symbolic.gr1')
    structured = formats.load(str(EXAMPLES / 'lift.structuredslugs'))
    flat = formats.load(str(EXAMPLES / 'lift.slugsin'))
    assert flat.num_bits == structured.num_bits == 5
    a, b = g.solve(structured), g.solve(flat)
    assert a.realizable and b.realizable
    assert a.num_winning_states == in_range_count(b, structured) == 18


def test_chase_example_unrealizable_until_the_assumption_is_added():
    g = _solver('rsr_ros.core.symbolic.gr1')
    text = (EXAMPLES / 'chase.structuredslugs').read_text()
    assert not g.solve(structured_slugs.parse(text)).realizable
    fixed = text.replace("# intruder' = intruder", "intruder' = intruder")
    assert g.solve(structured_slugs.parse(fixed)).realizable


def test_structured_and_slugsin_agree_explicitly():
    """The same through the explicit backend (core.gr1 on core.symbolic.explicit's game)."""
    conv = _solver('rsr_ros.core.symbolic.explicit')
    gr1 = importlib.import_module('rsr_ros.core.gr1')
    structured = formats.load(str(EXAMPLES / 'lift.structuredslugs'))
    flat = formats.load(str(EXAMPLES / 'lift.slugsin'))
    counts = []
    for spec in (structured, flat):
        game, cond, dec = conv.to_explicit(spec)
        win = gr1.solve(game, cond).win
        assert conv.explicit_realizable(spec, dec, win)
        # count states whose integer codes (bits x@k of the slugsin file) are in range
        in_range = 0
        for s in map(int, win.nonzero()[0]):
            values = dec.values(s)
            ok = all(sum(values.get(f'{v.name}@{k}', 0) << k for k in range(v.width))
                     <= v.hi - v.lo for v in structured.vars if not v.boolean)
            in_range += ok
        counts.append(in_range >> dec.num_flags)
    assert counts == [18, 18]


@pytest.mark.parametrize('suffix', ['.slugsin', '.structuredslugs'])
def test_a_binary_spec_file_is_one_spec_error(tmp_path, suffix):
    path = tmp_path / f'bin{suffix}'
    path.write_bytes(b'\xff\xfe\x00binary')
    parser = slugsin if suffix == '.slugsin' else structured_slugs
    with pytest.raises(SpecError, match='not a text file'):
        parser.load(str(path))
