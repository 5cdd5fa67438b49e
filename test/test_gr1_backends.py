"""The three GR(1) backends of `rsr bench --gr1` agree on small family specs and examples."""
from pathlib import Path

import pytest

from rsr_ros.apps.benchmarks import gr1_backends
from rsr_ros.apps.experiments import gr1_backend_run, omega_gr1
from rsr_ros.core.symbolic import explicit as symbolic_explicit
from rsr_ros.core.symbolic import gr1 as gr1_symbolic
from rsr_ros.core.symbolic.spec import Bit, Ref, SymbolicSpec, Var
from rsr_ros.specs import formats
from rsr_ros.specs.families import FAMILIES

EXAMPLES = Path(__file__).resolve().parents[1] / 'specs' / 'examples'
SMALL = [('grid_evasion', 3), ('patrol', 3), ('arbiter', 3), ('patrol', 4),
         ('arbiter', 2)]


@pytest.mark.parametrize('family, n', SMALL)
def test_backends_agree_on_small_family_specs(family, n):
    answers = {b: gr1_backend_run.worker(b, family, n, max_entries=1 << 24)
               for b in ('symbolic', 'omega', 'explicit')}
    got = {(r['realizable'], r['winning_states']) for r in answers.values()}
    assert len(got) == 1, answers


def test_grid_evasion_is_lost_on_small_grids_and_won_on_larger():
    assert not gr1_symbolic.solve(FAMILIES['grid_evasion'].spec(4)).realizable
    sol = gr1_symbolic.solve(FAMILIES['grid_evasion'].spec(6))
    assert sol.realizable and 0 < sol.num_winning_states < sol.num_states


@pytest.mark.parametrize('name', ['lift.structuredslugs', 'lift.slugsin',
                                  'chase.structuredslugs'])
def test_omega_agrees_with_symbolic_on_examples(name):
    spec = formats.load(str(EXAMPLES / name))
    sym = gr1_symbolic.solve(spec)
    om = omega_gr1.solve(spec)
    assert (om['realizable'], om['winning_states']) == (sym.realizable,
                                                        sym.num_winning_states)


def test_omega_rejects_what_it_cannot_express():
    x = Var('x', 'env', 0, 3, boolean=False)
    a = Var('a', 'sys')
    primed_goal = SymbolicSpec(vars=(x, a), sys_liveness=(Ref('a', True),))
    with pytest.raises(omega_gr1.Unsupported, match='liveness reading next values'):
        omega_gr1.build(primed_goal)
    bit = SymbolicSpec(vars=(x, a), sys_safety=Bit('x', 1))
    with pytest.raises(omega_gr1.Unsupported, match='bit of an integer'):
        omega_gr1.build(bit)


def test_explicit_entries_match_the_explicit_game():
    for family, n in SMALL[:3]:
        spec = FAMILIES[family].spec(n)
        game, _, dec = symbolic_explicit.to_explicit(spec, max_entries=1 << 24)
        S, E, A = game.delta.shape
        assert gr1_backends.explicit_entries(spec) == S * E * A


def test_run_one_reports_results_and_timeouts():
    ok = gr1_backends.run_one('symbolic', 'arbiter', 2, timeout=120)
    assert ok['status'] == 'ok' and ok['realizable'] and ok['winning_states'] == 12
    late = gr1_backends.run_one('symbolic', 'arbiter', 2, timeout=0.01)
    assert late['status'] == 'timeout'
