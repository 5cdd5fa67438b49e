"""A bundle's claims are re-derived at load (issue 19, item 1): every consumer refuses a
bundle whose numbers or words its strategies and the game do not give, naming the field.

The two tamperings of the issue (ρ1's costs divided by 10, fingerprint intact; ρ1's and
ρ2's tables swapped, costs kept) against every consumer; then one tampering per field
(service robot and UAM); the cache of passed checks, keyed by content.
"""
import copy
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from rsr_ros import domains
from rsr_ros.apps.cli import main as rsr
from rsr_ros.apps.loop.engine import Engine
from rsr_ros.apps.loop.record import encoder, write_run
from rsr_ros.bundle import format as bundles
from rsr_ros.core import polytopes as pt
from rsr_ros.domains import integrity
from rsr_ros.domains.integrity import check_bundle
from rsr_ros.domains.rederive import CLAIM_ATOL
from rsr_ros.errors import BundleError
from rsr_ros.logs.reader import open_log
from rsr_ros.logs.writer import McapWriter
from rsr_ros.runtime.mission import MissionRuntime

#: Seconds a refused switcher_node may take to exit.
EXIT_S = 60
#: The field both tamperings of the issue are refused on: ρ1's cost row.
ISSUE_FIELD = 'strategies[0].costs[0]: file says'


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    """Each test checks in an empty cache of its own (and an empty in-process memo)."""
    monkeypatch.setenv(integrity.CACHE_ENV, str(tmp_path / 'cache'))
    monkeypatch.setattr(integrity, '_passed', set())


def divide_costs(data) -> None:
    """ρ1's costs divided by 10 (the matrix row, the entry's row and its expected cost)."""
    data['costs'][0] = [c / 10 for c in data['costs'][0]]
    s = data['strategies'][0]
    s['costs'] = [c / 10 for c in s['costs']]
    s['expected_cost'] /= 10


def swap_tables(data) -> None:
    """ρ1's and ρ2's strategy tables (and regions) swapped, every number kept."""
    a, b = data['strategies'][0], data['strategies'][1]
    for key in ('action', 'next_memory', 'initial_memory', 'memory', 'winning'):
        a[key], b[key] = b[key], a[key]


ISSUE_TAMPERINGS = {'costs_divided_by_10': divide_costs, 'tables_swapped': swap_tables}


def tampered(path, change, folder) -> str:
    """A copy of the bundle at ``path`` with ``change`` applied, saved (schema-valid)."""
    with open(path, encoding='utf-8') as f:
        data = json.load(f)
    change(data)
    out = os.path.join(str(folder), 'tampered.json')
    bundles.save(out, data)
    return out


def one_line(capsys, argv, needle) -> None:
    """``rsr argv`` exits 2 with one line on stderr that contains ``needle``."""
    assert rsr(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


@pytest.mark.parametrize('name', sorted(ISSUE_TAMPERINGS))
def test_the_issue_tamperings_are_refused_by_the_runtime_and_the_commands(
        files, loaded, tmp_path, capsys, name):
    config, good = files
    bundle, domain = loaded
    check_bundle(domain, bundle)                     # the untouched bundle passes
    bad = tampered(good, ISSUE_TAMPERINGS[name], tmp_path)
    with pytest.raises(BundleError, match=r'strategies\[0\]\.costs\[0\]: file says'):
        MissionRuntime(bundles.load(bad), domain)
    with pytest.raises(BundleError, match=rf'^{re.escape(bad)}: strategies\[0\]\.costs\[0\]'):
        MissionRuntime.from_files(bad, config)
    common = ['--domain', 'service_robot', '--config', config, '--bundle', bad]
    one_line(capsys, ['verify', *common, '--no-demo'], ISSUE_FIELD)
    for command in ('table', 'cover'):
        one_line(capsys, [command, *common, '--no-exact'], ISSUE_FIELD)
    out = tmp_path / 'partition.png'
    one_line(capsys, ['partition', *common, '--out', str(out)], ISSUE_FIELD)
    assert not out.exists()


@pytest.mark.parametrize('name', sorted(ISSUE_TAMPERINGS))
def test_switcher_node_refuses_the_issue_tamperings(files, tmp_path, name):
    config, good = files
    bad = tampered(good, ISSUE_TAMPERINGS[name], tmp_path)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run([sys.executable, '-m', 'rsr_ros.nodes.switcher_node', '--ros-args',
                           '-p', f'bundle:={bad}', '-p', f'config:={config}'],
                          capture_output=True, text=True, timeout=EXIT_S, env=env)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and ISSUE_FIELD in lines[0], proc.stderr


@pytest.fixture(scope='module')
def older_log(tmp_path_factory):
    """A one-round log of the packaged service robot whose start record names the domain
    only (an older log): replay then believes the local bundle, so it must check it."""
    result = Engine('switching', seed=2, rounds=1).run()
    folder = tmp_path_factory.mktemp('older')
    path = folder / 'run.mcap'
    write_run(result, str(path))
    out = folder / 'older.mcap'
    log = open_log(str(path))
    with McapWriter(str(out)) as w:
        count = 0
        for m in log.messages():
            w.add_topic(m.topic, m.schema)
            data = m.data
            if m.topic == '/decision' and count == 0:
                count += 1
                rec = json.loads(_text(data))
                assert rec['kind'] == 'start' and rec['bundle_sha256'] and rec['fingerprint']
                del rec['bundle_sha256'], rec['fingerprint']
                data = encoder('std_msgs/msg/String')({'data': json.dumps(rec)})
            w.write(m.topic, data, m.log_time_ns)
    return out


def _text(cdr: bytes) -> str:
    from mcap_ros2._dynamic import generate_dynamic

    from rsr_ros.logs import msgdefs
    dec = generate_dynamic('std_msgs/msg/String', msgdefs.full_definition('std_msgs/msg/String'))
    return dec['std_msgs/msg/String'](cdr).data


@pytest.mark.parametrize('name', sorted(ISSUE_TAMPERINGS))
def test_replay_refuses_a_tampered_local_bundle(older_log, tmp_path, monkeypatch, capsys, name):
    assert rsr(['replay', str(older_log), '--no-plot']) == 0
    capsys.readouterr()
    bad = tampered(bundles.default_path('service_robot'), ISSUE_TAMPERINGS[name], tmp_path)
    monkeypatch.setattr(bundles, 'default_path', lambda domain, root=None: bad)
    one_line(capsys, ['replay', str(older_log), '--no-plot'], ISSUE_FIELD)


# -- one tampering per field -----------------------------------------------------------------
def _scale(entry, key, factor):
    entry[key] = [v * factor for v in entry[key]] if isinstance(entry[key], list) \
        else entry[key] * factor


def _first_polytope_row(data, key):
    rows = data['polytopes'][1][key]
    if key == 'H':
        rows[0] = [v + 1.0 for v in rows[0]]
    else:
        rows[-1] += 1.0


SERVICE_ROBOT_FIELDS = {
    'domain': (lambda d: d.update(domain='service_robot_robust'), 'domain: file says'),
    'labels': (lambda d: d.update(labels=['R1', 'R8', 'R4']), 'labels: file says'),
    'candidates': (lambda d: d['candidates'].__setitem__(1, [0.2, 0.6, 0.2]),
                   'candidates[1][0]: file says'),
    'assumption2': (lambda d: d.update(assumption2=False), 'assumption2: file says'),
    'game.num_transitions': (lambda d: d['game'].update(num_transitions=1),
                             'game.num_transitions'),
    'game.spec': (lambda d: d['game'].update(spec='G(true)'), 'game.spec'),
    'game.initial': (lambda d: d['game'].update(initial=[1]), 'game.initial'),
    'game.round_start': (lambda d: d['game'].update(round_start=1), 'game.round_start'),
    'game.output_names': (lambda d: d['game']['output_names'].reverse(),
                          'game.output_names'),
    'index': (lambda d: d['strategies'][1].update(index=0), 'strategies[1].index'),
    'p': (lambda d: d['strategies'][1].update(p=[0.2, 0.6, 0.2]), 'strategies[1].p[0]'),
    'memory': (lambda d: d['strategies'][1].update(memory=2), 'strategies[1].memory'),
    'winning': (lambda d: d['strategies'][1]['winning'].pop(), 'strategies[1].winning'),
    'costs': (lambda d: d['costs'][2].__setitem__(1, d['costs'][2][1] + 1.0),
              'costs[2][1]: file says'),
    'strategy costs': (lambda d: _scale(d['strategies'][1], 'costs', 0.5),
                       'strategies[1].costs[0]: file says'),
    'expected_cost': (lambda d: _scale(d['strategies'][2], 'expected_cost', 0.5),
                      'strategies[2].expected_cost: file says'),
    'describe': (lambda d: d['strategies'][0].update(describe='R4 → R8 → R1'),
                 'strategies[0].describe'),
    'visit_order': (lambda d: d['strategies'][0]['visit_order'].reverse(),
                    'strategies[0].visit_order'),
    'worst_costs': (lambda d: d['strategies'][0].update(worst_costs=[1.0, 2.0, 3.0]),
                    'strategies[0].worst_costs[0]: file says'),
    'vertex_optimum': (lambda d: _scale(d, 'vertex_optimum', 0.9),
                       'vertex_optimum[0]: file says'),
    'epsilon': (lambda d: _scale(d, 'epsilon', 2.0), 'epsilon: file says'),
    'proposition1_epsilon': (lambda d: _scale(d, 'proposition1_epsilon', 2.0),
                             'proposition1_epsilon: file says'),
    'given epsilon below Proposition 1': (
        lambda d: d.update(epsilon_source='given', epsilon=d['epsilon'] / 2),
        'epsilon (given): epsilon='),
    'given epsilon without its polytopes': (
        lambda d: d.update(epsilon_source='given', epsilon=d['epsilon'] + 5.0),
        'polytopes[0].b[3]: file says'),
    'epsilon_source': (lambda d: d.update(epsilon_source='guessed'), 'epsilon_source'),
    'polytopes.H': (lambda d: _first_polytope_row(d, 'H'), 'polytopes[1].H[0]'),
    'polytopes.b': (lambda d: _first_polytope_row(d, 'b'), 'polytopes[1].b[3]'),
    'recovery.winning': (lambda d: d['recovery']['winning'].pop(), 'recovery.winning'),
    'recovery.min_level': (lambda d: d['recovery']['min_level'].update(R1_look=1),
                           'recovery.min_level'),
    'recovery.nodes': (lambda d: d['recovery']['nodes'].reverse(), 'recovery.nodes'),
    'recovery.resolution': (lambda d: d['recovery'].update(resolution=2.0),
                            'recovery.resolution'),
    'recovery.target': (lambda d: d['recovery'].update(target='R1_look'), 'recovery.target'),
}


@pytest.mark.parametrize('field', sorted(SERVICE_ROBOT_FIELDS))
def test_each_service_robot_field_is_re_derived(loaded, field):
    bundle, domain = loaded
    change, needle = SERVICE_ROBOT_FIELDS[field]
    data = copy.deepcopy(dict(bundle))
    change(data)
    with pytest.raises(BundleError) as info:
        check_bundle(domain, bundles.validate(data))
    assert needle in str(info.value), str(info.value)


def consistent(domain, data, tables) -> dict:
    """``data`` with strategy i's tables replaced by ``tables[i]``'s entry and every number
    and word rewritten to match: only a claim that needs exact synthesis can tell."""
    out = copy.deepcopy(data)
    for i, k in enumerate(tables):
        out['strategies'][i] = {**copy.deepcopy(data['strategies'][k]), 'index': i,
                                'p': data['strategies'][i]['p']}
    checked, C = bundles.validate(out), []
    for i, s in enumerate(out['strategies']):
        st = checked.strategy(i)
        C.append(domain.costs(st))
        s.update(costs=C[-1].tolist(), expected_cost=float(C[-1] @ np.asarray(s['p'])),
                 describe=domain.describe(st), **domain.details(st))
    C, ell, P = np.array(C), np.asarray(out['vertex_optimum']), np.asarray(out['candidates'])
    eps = pt.proposition1_epsilon(C, ell, P)
    out.update(costs=C.tolist(), epsilon=eps, proposition1_epsilon=eps,
               polytopes=[{'H': H.tolist(), 'b': b.tolist()}
                          for H, b in pt.halfspaces(C, ell, eps)])
    return out


def test_a_candidate_that_is_not_optimal_is_refused(loaded):
    """ρ3's table filed as ρ1, every number made consistent: C_1·p_1 > C*(p_1)."""
    bundle, domain = loaded
    data = consistent(domain, dict(bundle), [2, 1, 2])
    with pytest.raises(BundleError, match=r'strategies\[0\] \(ρ1\) is not optimal at its '
                                          r'candidate p_1'):
        check_bundle(domain, bundles.validate(data))
    check_bundle(domain, bundles.validate(consistent(domain, dict(bundle), [0, 1, 2])))


def test_honest_optional_claims_pass(loaded):
    """A given ε (with its polytopes) and correct worst-case rows are accepted."""
    bundle, domain = loaded
    data = copy.deepcopy(dict(bundle))
    eps = data['epsilon'] + 5.0
    C, ell = np.asarray(data['costs']), np.asarray(data['vertex_optimum'])
    data.update(epsilon_source='given', epsilon=eps,
                polytopes=[{'H': H.tolist(), 'b': b.tolist()}
                           for H, b in pt.halfspaces(C, ell, eps)])
    for i, s in enumerate(data['strategies']):
        s['worst_costs'] = domain.worst_costs(bundle.strategy(i)).tolist()
    check_bundle(domain, bundles.validate(data))
    data['strategies'][0]['costs'][1] += CLAIM_ATOL / 10        # within the tolerance
    check_bundle(domain, bundles.validate(data))


@pytest.fixture(scope='module')
def uam():
    """(packaged UAM bundle, domain)."""
    return bundles.load(bundles.default_path('uam')), domains.get('uam')


UAM_FIELDS = {
    'costs': (lambda d: d['costs'][1].__setitem__(0, d['costs'][1][0] * 2), 'costs[1][0]'),
    'cost': (lambda d: _scale(d['strategies'][0], 'cost', 2.0), 'strategies[0].cost'),
    'lower_bound': (lambda d: _scale(d['strategies'][0], 'lower_bound', 0.5),
                    'strategies[0].lower_bound'),
    'gap': (lambda d: _scale(d['strategies'][2], 'gap', 100.0), 'strategies[2].gap'),
    'performance': (lambda d: _scale(d['strategies'][1]['performance'], 'queue', 2.0),
                    'strategies[1].performance.queue[0]'),
    'uninformed.costs': (lambda d: _scale(d['uninformed'], 'costs', 0.5), 'uninformed.costs'),
    'uninformed.describe': (lambda d: d['uninformed'].update(describe='FIFO'),
                            'uninformed.describe'),
    'switched_loop': (lambda d: d['switched_loop'].update(edges=1), 'switched_loop.edges'),
    'game.hub': (lambda d: d['game']['hub'].update(diversion_minutes=1.0),
                 'game.hub.diversion_minutes'),
    'exact': (lambda d: d['exact'].update(d_max=9), 'exact.d_max'),
    'cost reading': (lambda d: d.update(cost='worst_case'), 'cost: file says'),
    'params': (lambda d: d['strategies'][0]['params'].update(d=[9, 9, 9]),
               'strategies[0].params.d[0]'),
}


@pytest.mark.parametrize('field', sorted(UAM_FIELDS))
def test_each_uam_field_is_re_derived(uam, field):
    bundle, domain = uam
    change, needle = UAM_FIELDS[field]
    data = copy.deepcopy(dict(bundle))
    change(data)
    with pytest.raises(BundleError) as info:
        check_bundle(domain, bundles.validate(data))
    assert needle in str(info.value), str(info.value)


# -- the cache of passed checks -----------------------------------------------------------
def test_a_pass_is_cached_by_content_never_by_a_field(loaded, tmp_path, monkeypatch):
    bundle, domain = loaded
    digest = check_bundle(domain, bundle)
    assert digest == bundles.content_digest(bundle)
    folder = integrity.cache_dir()
    assert os.listdir(folder) == [f'{integrity.check_key(domain, digest)}.json']
    calls = []
    monkeypatch.setattr(integrity, 'rederive', lambda d, b: calls.append(b) or None)
    monkeypatch.setattr(integrity, '_passed', set())       # a new process: the disk hit
    check_bundle(domain, bundle)
    assert calls == []
    data = copy.deepcopy(dict(bundle))
    divide_costs(data)
    data['config_sha256'] = bundle['config_sha256']        # whatever it says of itself
    check_bundle(domain, bundles.validate(data))            # another content: checked again
    assert len(calls) == 1
    monkeypatch.setattr(integrity, '_code', ['other code'])
    check_bundle(domain, bundle)                            # other code: checked again
    assert len(calls) == 2
    monkeypatch.setenv(integrity.CACHE_ENV, 'none')
    monkeypatch.setattr(integrity, '_passed', set())
    assert integrity.cache_dir() is None
    check_bundle(domain, bundle)
    assert len(calls) == 3 and len(os.listdir(folder)) == 3     # nothing written with none


def test_a_failure_is_never_cached(loaded):
    bundle, domain = loaded
    data = copy.deepcopy(dict(bundle))
    swap_tables(data)
    for _ in range(2):
        with pytest.raises(BundleError, match=r'strategies\[0\]\.costs'):
            check_bundle(domain, bundles.validate(data))
    assert not os.path.isdir(integrity.cache_dir()) or not os.listdir(integrity.cache_dir())
