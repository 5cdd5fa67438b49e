"""Symbolic GR(1) backend: agreement with the explicit solver, strategies, check, CLI."""
import json
import random

import dd.autoref
import numpy as np
import pytest

from rsr_ros.apps.cli import main
from rsr_ros.apps.experiments import gr1_plain
from rsr_ros.core import gr1
from rsr_ros.core.check import check_loop
from rsr_ros.core.symbolic import encode as symbolic_encode
from rsr_ros.core.symbolic.check import check_strategy
from rsr_ros.core.symbolic.encode import encode, signed_width
from rsr_ros.core.symbolic.explicit import explicit_mask, explicit_realizable, to_explicit
from rsr_ros.core.symbolic.gr1 import export_strategy, solve, SymbolicStrategy, synthesize
from rsr_ros.core.symbolic.spec import (Add, And, Cmp, Const, Iff, Implies, IntConst, IntRef, Mul,
                                        Not, Or, Ref, Sub, SymbolicSpec, Var, Xor)
from rsr_ros.errors import Unrealizable, UsageError, VerificationError
from rsr_ros.specs import families


def _r(name, primed=False):
    return Ref(name, primed)


def _i(name, primed=False):
    return IntRef(name, primed)


def _c(v):
    return IntConst(v)


def arbiter(clients: int = 2) -> SymbolicSpec:
    """Requests r_k (inputs) held until granted; grants g_k mutually exclusive; GF served."""
    vs = [Var(f'r{k}', 'env') for k in range(clients)] + \
         [Var(f'g{k}', 'sys') for k in range(clients)]
    env_safety = And(tuple(Implies(And((_r(f'r{k}'), Not(_r(f'g{k}')))), _r(f'r{k}', True))
                           for k in range(clients)))
    mutex = And(tuple(Not(And((_r(f'g{a}', True), _r(f'g{b}', True))))
                      for a in range(clients) for b in range(a + 1, clients)))
    return SymbolicSpec(vars=tuple(vs), env_safety=env_safety, sys_safety=mutex,
                        sys_init=And(tuple(Not(_r(f'g{k}')) for k in range(clients))),
                        sys_liveness=tuple(Implies(_r(f'r{k}'), _r(f'g{k}'))
                                           for k in range(clients)),
                        name=f'arbiter{clients}')


def copycat(env_fair: bool) -> SymbolicSpec:
    """The system copies the input; GF g: realizable iff the env must raise r infinitely often."""
    return SymbolicSpec(vars=(Var('r', 'env'), Var('g', 'sys')),
                        sys_safety=Iff(_r('g', True), _r('r', True)),
                        env_liveness=(_r('r', True),) if env_fair else (),
                        sys_liveness=(_r('g'),), name=f'copycat{int(env_fair)}')


def counter() -> SymbolicSpec:
    """Integer arithmetic: c' = c + d' + 2·k' - 1 where that fits -2..3 (else c' is free)."""
    term = Sub(Add(Add(_i('c'), _i('d', True)), Mul(_i('k', True), _c(2))), _c(1))
    return SymbolicSpec(
        vars=(Var('d', 'env', 0, 2, False), Var('c', 'sys', -2, 3, False),
              Var('k', 'sys', 0, 1, False)),
        sys_init=Cmp('=', _i('c'), _c(0)),
        sys_safety=Or((Cmp('=', _i('c', True), term), Cmp('>', term, _c(3)),
                       Cmp('<', term, _c(-2)))),
        env_liveness=(Cmp('!=', _i('d', True), _c(1)),),
        sys_liveness=(Cmp('>=', _i('c'), _c(2)), Cmp('<', _i('c'), _c(0))),
        name='counter')


def chase() -> SymbolicSpec:
    """Primed liveness (as slugs' evasion example): the env moves q to 2 infinitely often;
    the system must match q' on a move out of q = 2, and visit p = 0, with p' <= p + 1."""
    return SymbolicSpec(
        vars=(Var('q', 'env', 0, 2, False), Var('p', 'sys', 0, 2, False)),
        env_safety=Or((Cmp('=', _i('q', True), _i('q')),
                       Cmp('=', _i('q', True), Add(_i('q'), _c(1))),
                       Cmp('=', _i('q', True), _c(0)))),
        sys_safety=Cmp('<=', Sub(_i('p', True), _i('p')), _c(1)),
        env_liveness=(Cmp('=', _i('q', True), _c(2)),),
        sys_liveness=(And((Cmp('=', _i('p', True), _i('q', True)), Cmp('=', _i('q'), _c(2)))),
                      Cmp('=', _i('p'), _c(0))),
        name='chase')


HAND_MADE = [arbiter(2), arbiter(3), copycat(True), copycat(False), counter(), chase()]


def random_spec(rng: random.Random) -> SymbolicSpec:
    """A small random spec (booleans and one integer per side, random safety and liveness)."""
    vs = [Var('a', 'env'), Var('b', 'env') if rng.random() < 0.5 else None,
          Var('n', 'env', rng.choice([0, -1]), rng.choice([1, 2]), False),
          Var('x', 'sys'), Var('y', 'sys'),
          Var('m', 'sys', rng.choice([0, 1]), rng.choice([2, 3]), False)]
    vs = tuple(v for v in vs if v is not None)

    def atom(owners, primed_owners):
        v = rng.choice([v for v in vs if v.owner in owners])
        p = v.owner in primed_owners and rng.random() < 0.6
        if v.boolean:
            return _r(v.name, p)
        other = rng.choice([_c(rng.randint(v.lo - 1, v.hi)),
                            Add(_i(v.name, p), _c(1)), _i(v.name, not p)
                            if v.owner in primed_owners else _c(v.lo)])
        return Cmp(rng.choice(['=', '!=', '<', '<=', '>', '>=']), _i(v.name, p), other)

    def expr(owners, primed_owners, depth=2):
        if depth == 0 or rng.random() < 0.3:
            e = atom(owners, primed_owners)
            return Not(e) if rng.random() < 0.4 else e
        op = rng.choice([And, Or, Implies, Iff, Xor])
        a = expr(owners, primed_owners, depth - 1)
        b = expr(owners, primed_owners, depth - 1)
        return op((a, b)) if op in (And, Or) else op(a, b)

    both = ('env', 'sys')
    return SymbolicSpec(
        vars=vs,
        env_init=expr(('env',), (), 1) if rng.random() < 0.5 else Const(True),
        sys_init=expr(both, (), 1) if rng.random() < 0.5 else Const(True),
        env_safety=Or((expr(both, ('env',)), expr(both, ('env',)))),
        sys_safety=Or((expr(both, both), expr(both, both))),
        env_liveness=tuple(expr(both, both, 1) for _ in range(rng.randint(0, 2))),
        sys_liveness=tuple(expr(both, both, 1) for _ in range(rng.randint(1, 2))),
        name='random')


def _agree(spec):
    """Symbolic and explicit winning regions coincide state by state; returns the solution."""
    sol = solve(spec)
    game, cond, dec = to_explicit(spec)
    win = gr1.solve(game, cond).win
    mask = explicit_mask(sol.enc, dec, sol.winning)
    assert np.array_equal(mask, win), spec
    assert sol.realizable == explicit_realizable(spec, dec, win), spec
    assert sol.num_winning_states == int(win.sum()) >> dec.num_flags
    return sol


@pytest.mark.parametrize('spec', HAND_MADE, ids=lambda s: s.name)
def test_hand_made_specs_agree_and_strategies_check(spec):
    sol = _agree(spec)
    expected = {'copycat0': False}
    assert sol.realizable == expected.get(spec.name, True)
    if sol.realizable:
        report = check_strategy(synthesize(spec, sol))
        assert report.reachable[0] > 0


def test_random_specs_agree_and_strategies_check():
    rng = random.Random(12)
    outcomes = set()
    for _ in range(60):
        spec = random_spec(rng)
        sol = _agree(spec)
        outcomes.add(sol.realizable)
        if sol.realizable:
            check_strategy(synthesize(spec, sol))
    assert outcomes == {True, False}


def test_optimisations_off_and_early_decision_agree():
    rng = random.Random(3)
    for _ in range(20):
        spec = random_spec(rng)
        a = solve(spec)
        for b in (solve(spec, recycle=False), solve(spec, safety_first=False),
                  solve(spec, recycle=False, safety_first=False)):
            assert (a.num_winning_states, a.realizable) == (b.num_winning_states, b.realizable)
        early = solve(spec, stop_when_lost=True)
        assert early.realizable == a.realizable
        assert early.num_winning_states >= a.num_winning_states
        assert early.exact or not early.realizable


def test_unrealizable_summary_names_an_initial_input():
    sol = solve(copycat(False))
    assert not sol.realizable
    line = sol.counter_summary()
    assert line.startswith('unrealizable: the environment wins from initial input r=')
    assert '2 of 2 initial inputs' in line
    with pytest.raises(Unrealizable):
        synthesize(copycat(False), sol)


def test_check_rejects_broken_strategies():
    spec = arbiter(2)
    good = synthesize(spec)
    enc = good.enc
    bdd = enc.bdd
    g0n, g1n = bdd.var("g0'"), bdd.var("g1'")

    def variant(pieces, advance=good.advance):
        return SymbolicStrategy(enc=enc, pieces=pieces, advance=advance, init=good.init)

    check_strategy(variant(tuple((good.relation(j),) for j in range(good.n))))
    with pytest.raises(VerificationError, match='violates the system safety'):
        check_strategy(variant(tuple(p + (g0n & g1n,) for p in good.pieces)))
    with pytest.raises(VerificationError, match='never reach goal'):
        check_strategy(variant(((enc.sys_trans & ~g0n & ~g1n,),) * 2, (bdd.false,) * 2))
    with pytest.raises(VerificationError, match='no allowed answer'):
        check_strategy(variant(((), ())))
    with pytest.raises(VerificationError, match='misses goal'):
        check_strategy(variant(good.pieces, (bdd.true, bdd.true)))


def test_explicit_export_follows_the_spec():
    spec = counter()
    strategy = synthesize(spec)
    data = export_strategy(strategy)
    nodes = data['nodes']
    assert data['format'] == 'rsr-gr1-strategy' and data['goals'] == 2
    assert all(nodes[k]['state']['c'] == 0 for k in data['initial'])
    for node in nodes:
        c = node['state']['c']
        ds = sorted(nodes[k]['state']['d'] for k in node['successors'])
        assert ds == [0, 1, 2]                      # every input answered
        for k in node['successors']:
            d, c2, k2 = (nodes[k]['state'][v] for v in 'dck')
            t = c + d + 2 * k2 - 1
            assert c2 == t or not -2 <= t <= 3
    with pytest.raises(UsageError, match='exceeds 2 nodes'):
        export_strategy(strategy, max_nodes=2)


def test_integer_encoding_matches_slugs_widths_and_limits():
    assert Var('b', 'env', 0, 10, False).bits == ('b@0', 'b@1', 'b@2', 'b@3')
    assert Var('c', 'sys', 2, 8, False).width == 3
    assert [signed_width(lo, hi) for lo, hi in [(0, 0), (-1, 0), (0, 1), (-3, 3), (0, 8)]] \
        == [1, 1, 2, 3, 5]
    spec = SymbolicSpec(vars=(Var('b', 'env', 0, 10, False), Var('c', 'sys', 2, 8, False)))
    enc = encode(spec)
    assert enc.count(enc.domain) == 11 * 7
    assert enc.count(enc.env_init, enc.env_bits) == 11


def test_too_large_for_explicit_is_a_usage_error():
    spec = SymbolicSpec(vars=tuple(Var(f'v{k}', 'env' if k % 2 else 'sys') for k in range(16)))
    with pytest.raises(UsageError, match='explicit game too large'):
        to_explicit(spec, max_entries=1000)


ARBITER_SLUGSIN = """[INPUT]
r0
r1
[OUTPUT]
g0
g1
[ENV_TRANS]
| ! & r0 ! g0 r0'
| ! & r1 ! g1 r1'
[SYS_INIT]
! g0
! g1
[SYS_TRANS]
! & g0' g1'
[SYS_LIVENESS]
| ! r0 g0
| ! r1 g1
"""

COPYCAT_STRUCTURED = """[INPUT]
r
[OUTPUT]
g
[SYS_TRANS]
g' <-> r'
[SYS_LIVENESS]
g
"""


def _cli(tmp_path, name, text, *argv, capsys):
    path = tmp_path / name
    path.write_text(text)
    rc = main([argv[0], str(path), *argv[1:]])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_realizable_json_and_exit_codes(tmp_path, capsys):
    rc, out, _ = _cli(tmp_path, 'arbiter.slugsin', ARBITER_SLUGSIN, 'realizable', '--json',
                      capsys=capsys)
    data = json.loads(out)
    assert rc == 0 and data['realizable'] is True and data['variables'] == 4
    assert data['winning_states'] == solve(arbiter(2)).num_winning_states
    assert data['seconds'] >= 0
    rc, out, _ = _cli(tmp_path, 'copy.structuredslugs', COPYCAT_STRUCTURED, 'realizable',
                      capsys=capsys)
    assert rc == 1 and out.startswith('unrealizable: the environment wins from initial input')
    rc, _, err = _cli(tmp_path, 'bad.slugsin', '[INPUT]\nx\n[SYS_TRANS]\n& x\n', 'realizable',
                      capsys=capsys)
    assert rc == 2 and err.count('\n') == 1 and 'bad.slugsin:4:' in err
    rc, _, err = _cli(tmp_path, 'arbiter.txt', ARBITER_SLUGSIN, 'realizable', '--format',
                      'slugsin', capsys=capsys)
    assert rc == 0


def test_cli_strategy_writes_checked_json(tmp_path, capsys):
    out_file = tmp_path / 'strategy.json'
    rc, out, _ = _cli(tmp_path, 'arbiter.slugsin', ARBITER_SLUGSIN, 'strategy', '--out',
                      str(out_file), capsys=capsys)
    assert rc == 0 and 'checked' in out
    data = json.loads(out_file.read_text())
    assert data['goals'] == 2 and data['check']['symbolic_check'] == 'passed'
    for node in data['nodes']:
        s = node['state']
        assert not (s['g0'] and s['g1'])
        inputs = {(data['nodes'][k]['state']['r0'], data['nodes'][k]['state']['r1'])
                  for k in node['successors']}
        need = {(r0, r1) for r0 in (False, True) for r1 in (False, True)
                if (r0 or not (s['r0'] and not s['g0'])) and (r1 or not (s['r1'] and not s['g1']))}
        assert inputs == need
    rc, _, err = _cli(tmp_path, 'copy.structuredslugs', COPYCAT_STRUCTURED, 'strategy', '--out',
                      str(out_file), capsys=capsys)
    assert rc == 1 and 'unrealizable' in err


def test_initial_states_follow_slugs_default_semantics():
    """As slugs' examples/semantics_diference.slugsin: G bit0 with a free initial output is
    realizable (the system starts with bit0), though a θ_e ∧ θ_s state loses."""
    spec = SymbolicSpec(vars=(Var('person', 'env'), Var('bit0', 'sys')), sys_safety=_r('bit0'),
                        env_liveness=(_r('person'), Not(_r('person'))))
    sol = _agree(spec)
    assert sol.realizable and sol.num_winning_states == 2 < sol.num_states
    check_strategy(synthesize(spec, sol))


def test_pure_python_fallback_warns_and_agrees(monkeypatch):
    monkeypatch.setattr(symbolic_encode, 'BACKEND', 'autoref')
    monkeypatch.setattr(symbolic_encode, '_bdd_module', dd.autoref)
    for spec in (counter(), chase()):
        with pytest.warns(RuntimeWarning, match='dd.cudd is not importable'):
            sol = _agree(spec)
        check_strategy(synthesize(spec, sol))


def test_cli_answers_on_a_26_variable_spec(tmp_path, capsys):
    rc, out, _ = _cli(tmp_path, 'arbiter13.slugsin', families.arbiter(13), 'realizable',
                      '--json', capsys=capsys)
    data = json.loads(out)
    assert rc == 0 and data['variables'] == 26 and data['realizable'] is True
    assert data['winning_states'] == 2 ** 13 * 14     # any requests, at most one grant


def test_plain_slugs_fixpoint_agrees_with_the_optimised_one():
    rng = random.Random(7)
    for spec in [chase(), counter(), families.FAMILIES['grid_evasion'].spec(5),
                 *(random_spec(rng) for _ in range(10))]:
        out = gr1_plain.compare(spec)
        assert out['agree'], out


@pytest.mark.parametrize('clients', [2, 3])
def test_exported_strategy_passes_the_explicit_checker(clients):
    """The JSON strategy as an explicit closed loop, checked by core.check (fair SCCs)."""
    spec = arbiter(clients)
    game, cond, dec = to_explicit(spec)
    data = export_strategy(synthesize(spec))
    index = {tuple(sorted(d.items())): k for k, d in enumerate(dec.env_values)}
    out_index = {tuple(sorted(d.items())): k for k, d in enumerate(dec.sys_values)}

    def split(state):
        env = {v.name: state[v.name] for v in spec.env_vars}
        sys_ = {v.name: state[v.name] for v in spec.sys_vars}
        return index[tuple(sorted(env.items()))], out_index[tuple(sorted(sys_.items()))]

    nodes = data['nodes']
    node_state = np.array([dec.index(*split(n['state'])) for n in nodes])
    src, dst = [], []
    for n in nodes:
        s = node_state[n['id']]
        answered = set()
        for k in n['successors']:
            e, a = split(nodes[k]['state'])
            assert cond.env_safe[s, e] and cond.sys_safe[s, e, a]
            answered.add(e)
            src.append(n['id'])
            dst.append(k)
        assert answered == set(np.flatnonzero(cond.env_safe[s]))
    init = np.zeros(len(nodes), dtype=bool)
    init[data['initial']] = True
    result = check_loop(cond, node_state, np.array(src), np.array(dst),
                        np.zeros(len(nodes), dtype=bool), init)
    assert result.ok, result.message
