"""The Domain protocol: both domains implement it, one fingerprint helper, no import cycle."""
import ast
import inspect
import json
import subprocess
import sys

from conftest import REPO
import numpy as np
import pytest

from rsr_ros import domains
from rsr_ros.apps import cli
from rsr_ros.bundle import format as bundles
from rsr_ros.core.game import Game
from rsr_ros.domains.protocol import Domain, game_fingerprint, LinearDomain
from rsr_ros.domains.service_robot import ServiceRobot
from rsr_ros.domains.uam import UAM
from rsr_ros.errors import UsageError

#: Data members of the protocol and the methods (properties: ``win``).
DATA = list(Domain.__annotations__)
METHODS = ['fingerprint', 'synthesize', 'costs', 'evaluate', 'describe', 'details',
           'build_bundle', 'from_config']
#: Every domain lives in one of these modules, its packages' included (none may import
#: rsr_ros.apps).
DOMAIN_ROOT = REPO / 'rsr_ros' / 'domains'
DOMAIN_MODULES = sorted(DOMAIN_ROOT.rglob('*.py'))


def committed(name: str) -> dict:
    return json.loads((REPO / 'strategies' / name / 'bundle.json').read_text())


@pytest.fixture(scope='module', params=['service_robot', 'uam'])
def domain(request):
    return domains.get(request.param)


def test_protocol_lists_the_members_of_the_brief():
    assert set(DATA) == {'name', 'labels', 'candidates', 'config_path', 'game', 'spec',
                         'spec_text', 'round_start', 'assumption2', 'costs_meaning'}
    assert isinstance(vars(Domain)['win'], property)
    for name in METHODS:
        assert callable(getattr(Domain, name)), name


def test_both_domains_declare_and_satisfy_the_protocol(domain):
    assert isinstance(domain, Domain)
    assert Domain in type(domain).__mro__                   # declared, not duck-typed
    for name in DATA:
        assert hasattr(domain, name), name
    for name in METHODS:
        assert callable(getattr(domain, name)), name
    assert domains.get(domain.name) is domain
    assert type(domain) is {'service_robot': ServiceRobot, 'uam': UAM}[domain.name]
    assert isinstance(domain.name, str) and isinstance(domain.spec_text, str)
    assert isinstance(domain.game, Game) and domain.spec.validate(domain.game) is None
    cand = np.asarray(domain.candidates)
    assert cand.ndim == 2 and cand.shape[1] == len(domain.labels)
    assert np.allclose(cand.sum(axis=1), 1.0) and (cand >= 0).all()
    win = domain.win
    assert win.dtype == bool and win.shape == (domain.game.num_states,)
    assert domain.game.init[domain.round_start] and win[domain.round_start]
    assert domain.config_path.endswith(f'{domain.name}.yaml')
    assert type(domain).from_config(domain.config_path).fingerprint() == domain.fingerprint()
    warm = inspect.signature(domain.synthesize).parameters['warm']    # optional, everywhere
    assert warm.default is None and warm.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD


def test_cost_model_says_whether_assumption2_holds(domain):
    assert domain.assumption2 == isinstance(domain, LinearDomain)
    assert domain.assumption2 == (type(domain) is ServiceRobot)
    b = bundles.load(bundles.default_path(domain.name))
    assert bool(b.get('assumption2', True)) == domain.assumption2
    st = b.strategy(0)
    row = np.asarray(domain.costs(st), dtype=float)
    assert np.allclose(row, b['costs'][0], atol=1e-8)           # the bundle's row C[0]
    p = np.asarray(domain.candidates[0], dtype=float)
    if domain.assumption2:                                      # C(ρ, e_j), linear in p
        assert row.shape == (len(domain.labels),)
        assert domain.evaluate(st, p) == pytest.approx(row @ p)
    else:                                                       # C(ρ, p_j) at candidates
        assert row.shape == (len(domain.candidates),)
        assert domain.evaluate(st, p) == pytest.approx(row[0])
    assert isinstance(domain.describe(st), str) and isinstance(domain.details(st), dict)
    json.dumps(domain.details(st))


def test_service_robot_details_and_optimum_agree_with_its_strategy():
    robot = domains.get('service_robot')
    st = robot.synthesize(robot.candidates[0])
    order = robot.details(st)['visit_order']
    assert sorted(order) == sorted(robot.labels)
    assert ' → '.join(x for x in robot.describe(st).split(' → ') if x in robot.labels) == \
        ' → '.join(order)
    assert robot.optimum(robot.candidates[0]) == pytest.approx(
        robot.evaluate(st, robot.candidates[0]))
    again = robot.synthesize(robot.candidates[0], warm=[st])     # ignored: the same strategy
    assert np.array_equal(again.action, st.action) and np.array_equal(again.memory, st.memory)


def test_a_domain_missing_a_member_cannot_be_built():
    class Half(Domain):
        name = 'half'

        def describe(self, strategy):
            return 'half'

    with pytest.raises(TypeError, match='abstract'):
        Half()


def test_one_fingerprint_helper_matches_both_committed_bundles(domain):
    fp = domain.fingerprint()
    assert fp == game_fingerprint(domain.game, domain.spec)
    assert len(fp) == 64 and fp == committed(domain.name)['game']['fingerprint']


def test_service_robot_fingerprint_is_the_committed_value():
    assert domains.get('service_robot').fingerprint() == (
        '505833e912fea52dc6b084a065073c4141364c4215b67225b3521795e608c0cd')


def test_fingerprint_sees_every_hashed_array():
    robot = domains.get('service_robot')
    game, spec = robot.game, robot.spec
    delta = game.delta.copy()
    delta[0, 0, 0] = (delta[0, 0, 0] + 1) % game.num_states
    moved = Game(delta, game.init, game.state_names, game.input_names, game.output_names)
    assert game_fingerprint(moved, spec) != game_fingerprint(game, spec)
    env = spec.env_safe.copy()
    env[0, 0] = ~env[0, 0]
    other = type(spec)(env_safe=env, sys_safe=spec.sys_safe, guarantees=spec.guarantees,
                       guarantee_names=spec.guarantee_names)
    assert game_fingerprint(game, other) != game_fingerprint(game, spec)
    assert game_fingerprint(game, spec) == game_fingerprint(game, spec)


def test_unknown_domain_is_a_one_line_usage_error():
    with pytest.raises(UsageError) as exc:
        domains.get('nope')
    msg = str(exc.value)
    assert '\n' not in msg and "'nope'" in msg
    assert 'service_robot' in msg and 'uam' in msg


def test_uam_refuses_options_that_need_assumption2(capsys):
    uam = domains.get('uam')
    with pytest.raises(UsageError, match='not linear'):
        uam.build_bundle(epsilon=1.0)
    assert cli.main(['optimum', '--domain', 'uam', '--p', '0.25,0.25,0.25,0.25']) == 2
    assert 'Assumption 2' in capsys.readouterr().err


@pytest.mark.parametrize('first, second', [
    ('rsr_ros.domains.uam', 'rsr_ros.apps.experiments.uam'),
    ('rsr_ros.apps.experiments.uam', 'rsr_ros.domains.uam'),
    ('rsr_ros.domains.uam.bundle', 'rsr_ros.domains.uam'),
    ('rsr_ros.domains.synthesis', 'rsr_ros.domains.service_robot'),
    ('rsr_ros.domains.integrity', 'rsr_ros.domains.service_robot'),
    ('rsr_ros.domains.service_robot.floorplan', 'rsr_ros.domains.service_robot'),
    ('rsr_ros.domains.service_robot.knowledge_dp', 'rsr_ros.domains.service_robot'),
    ('rsr_ros.domains.service_robot.domain', 'rsr_ros.runtime.mission'),
])
def test_domain_and_experiment_modules_import_without_a_cycle(first, second):
    code = f'import {first}\nimport {second}\nprint("ok")\n'
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=REPO, timeout=120)
    assert res.returncode == 0 and res.stdout.strip() == 'ok', res.stderr


@pytest.mark.parametrize('path', DOMAIN_MODULES, ids=lambda p: str(p.relative_to(DOMAIN_ROOT)))
def test_domains_never_import_apps(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):                       # module- and function-level imports
        if isinstance(node, ast.ImportFrom):
            names = [node.module or '']
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            assert not name.startswith(('rsr_ros.apps', 'rsr_ros.nodes', 'rsr_ros.runtime')), \
                f'{path.name}:{node.lineno} imports {name}'
