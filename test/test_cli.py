"""The `rsr` command line: synth reproduces the committed bundle, optimum, and bad input.

No test writes to the committed bundle: they write temporary copies (conftest checks).
"""
import json
import math
import shutil
import subprocess
import sys

from conftest import REPO
import numpy as np
import pytest

from rsr_ros import domains
from rsr_ros.apps import cli
from rsr_ros.bundle import format as bundles
from rsr_ros.core.game import GR1

BUNDLE = REPO / 'strategies' / 'service_robot' / 'bundle.json'
CONFIG = REPO / 'config' / 'service_robot.yaml'
#: Relative tolerance for the bundle's float values against a fresh synthesis: numpy's
#: SIMD summation differs by CPU, so a cost can come out one ulp apart on another machine
#: (57.22813181207169 vs 57.228131812071695 seen); actions, states and counts stay exact.
FLOAT_RTOL = 1e-12


def same(a, b) -> bool:
    """``a == b``, floats within FLOAT_RTOL, recursively through lists and dicts."""
    if isinstance(a, float) or isinstance(b, float):
        return isinstance(a, (int, float)) and isinstance(b, (int, float)) \
            and math.isclose(a, b, rel_tol=FLOAT_RTOL, abs_tol=0.0)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


def run(capsys, *argv):
    rc = cli.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_synth_reproduces_the_committed_bundle(tmp_path, capsys):
    out = tmp_path / 'bundle.json'
    rc, text, _ = run(capsys, 'synth', '--domain', 'service_robot', '--out', str(out))
    assert rc == 0
    assert 'schema_version=1' in text and 'ℓ = C*(e_j)' in text
    new, old = bundles.load(str(out)), bundles.load(str(BUNDLE))
    volatile = {'generated_by'}
    for key in set(old) | set(new):
        if key in volatile:
            continue
        a, b = old.get(key), new.get(key)
        if key == 'strategies':
            assert len(a) == len(b)
            for sa, sb in zip(a, b):
                sa, sb = dict(sa), dict(sb)
                sa.pop('synthesis_seconds'), sb.pop('synthesis_seconds')
                assert same(sa, sb), f'strategy {sa.get("index")} differs from a fresh synth'
        else:
            assert same(a, b), f'bundle key {key} differs from a fresh `rsr synth`'


def test_synth_if_stale_skips_a_current_bundle(tmp_path, capsys):
    copy = tmp_path / 'bundle.json'
    shutil.copyfile(BUNDLE, copy)
    rc, text, _ = run(capsys, 'synth', '--domain', 'service_robot', '--if-stale',
                      '--out', str(copy))
    assert rc == 0 and 'up to date' in ' '.join(text.split())     # the console wraps lines
    assert copy.read_bytes() == BUNDLE.read_bytes()


def test_every_subcommand_registers_and_a_missing_one_is_an_import_error(monkeypatch):
    parser = cli.build_parser()
    for name in cli.COMMANDS:
        with pytest.raises(SystemExit) as stop:
            parser.parse_args([name, '--help'])
        assert stop.value.code == 0, name
    monkeypatch.setattr(cli, 'COMMANDS', {**cli.COMMANDS, 'nowhere': 'no such module'})
    with pytest.raises(ImportError, match='nowhere'):
        cli.build_parser()
    with pytest.raises(ImportError, match='nowhere'):
        cli.main(['nowhere'])


def test_the_help_table_is_each_commands_own_help():
    """``rsr --help`` shows COMMANDS' one-liners without importing the modules: each must be
    the help its module registers (and no module registers a name outside the table)."""
    sub = cli.build_parser()._subparsers._group_actions[0]
    registered = {a.dest: a.help for a in sub._choices_actions}
    assert registered == cli.COMMANDS


def python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                          text=True, timeout=120)


#: What the light commands must not import (scipy and numpy: the games; rich: the console;
#: networkx: dd's graph export).
HEAVY = ('numpy', 'scipy', 'rich', 'networkx')


@pytest.mark.parametrize('argv, code, loads', [
    (['--help'], 0, ()),
    (['nowhere'], 2, ()),
    (['realizable', 'specs/examples/lift.slugsin'], 0, ('dd.cudd',)),
])
def test_a_command_imports_only_what_it_needs(argv, code, loads):
    """``rsr --help`` lists every command and imports no command module; ``rsr realizable``
    loads the symbolic engine but none of HEAVY (issue 18: start-up in <= 0.3 s)."""
    out = python('import json, sys\nfrom rsr_ros.apps import cli\ntry:\n'
                 f'    rc = cli.main({argv!r})\nexcept SystemExit as stop:\n    rc = stop.code\n'
                 'print(json.dumps([rc, sorted(m for m in sys.modules if m.split(".")[0] in '
                 f'{HEAVY + ("dd",)!r} or m.startswith("rsr_ros.apps.commands."))]))')
    rc, loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert rc == code, out.stderr
    assert not [m for m in loaded if m.split('.')[0] in HEAVY], loaded
    for module in loads:
        assert module in loaded, loaded
    commands = [m for m in loaded if m.startswith('rsr_ros.apps.commands.')]
    assert commands == ([f'rsr_ros.apps.commands.{argv[0]}'] if loads else []), commands
    if argv == ['--help']:
        for name, text in cli.COMMANDS.items():
            assert name in out.stdout and ' '.join(text.split()) in ' '.join(
                out.stdout.split()), name
    if code == 2:
        assert "invalid choice: 'nowhere'" in out.stderr
        assert len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_optimum_json_reports_p_optimum_and_executed_costs(capsys):
    rc, text, _ = run(capsys, 'optimum', '--domain', 'service_robot', '--p', '0.6,0.3,0.1',
                      '--json')
    assert rc == 0
    res = json.loads(text)
    assert res['p'] == [0.6, 0.3, 0.1]
    assert res['optimum'] == pytest.approx(np.dot(res['costs'], res['p']))
    assert res['optimum'] == pytest.approx(domains.get('service_robot').optimum(res['p']))
    assert res['visit_order'][0] == 'R1'


@pytest.mark.parametrize('argv, needle', [
    (['optimum', '--p', '0.5,0.6,0.1'], 'sums to 1.2'),
    (['optimum', '--p', '0.5,nan,0.5'], 'NaN'),
    (['optimum', '--p', '1.2,-0.2,0'], 'negative'),
    (['optimum', '--p', '0.5,0.5'], 'expected 3'),
    (['optimum', '--p', 'a,b,c'], 'not a comma-separated list'),
    (['optimum', '--domain', 'nowhere', '--p', '1'], "unknown domain 'nowhere'"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    rc, _, err = run(capsys, *argv)
    assert rc == 2
    assert needle in err and len(err.strip().splitlines()) == 1


def config_variant(tmp_path, old, new):
    text = CONFIG.read_text()
    assert old in text
    path = tmp_path / 'variant.yaml'
    path.write_text(text.replace(old, new))
    return str(path)


@pytest.mark.parametrize('old, new, needle', [
    ('  drain_per_metre: 7.0', '  drain_per_metre_typo: 7.0',
     'battery.drain_per_metre is missing'),
    ('  capacity: 100.0 ', '  capacity: full ', 'battery.capacity must be float'),
    ('  dock: [7.0, 3.0]', '  dock: [7.0]', 'floorplan.dock must be [x, y]'),
])
def test_config_key_missing_or_mistyped_names_it(tmp_path, capsys, old, new, needle):
    rc, _, err = run(capsys, 'synth', '--config', config_variant(tmp_path, old, new),
                     '--out', str(tmp_path / 'b.json'))
    assert rc == 2
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / 'b.json').exists()


@pytest.mark.parametrize('mutate, needle', [
    (lambda b: b.pop('costs'), "missing top-level key 'costs'"),
    (lambda b: b.update(schema_version=7), 'schema_version'),
    (lambda b: b['candidates'].__setitem__(0, [0.9, 0.9, 0.9]), 'candidates[0]'),
    (lambda b: b['strategies'][1]['winning'].append(10 ** 7), 'strategies[1].winning'),
    (lambda b: b['polytopes'][2].update(H=[[1.0]]), 'polytopes[2].H'),
])
def test_malformed_bundle_names_the_field(tmp_path, capsys, mutate, needle):
    data = json.loads(BUNDLE.read_text())
    mutate(data)
    path = tmp_path / 'bad.json'
    path.write_text(json.dumps(data))
    with pytest.raises(bundles.BundleError, match=needle.replace('[', r'\[')):
        bundles.load(str(path))
    rc, _, err = run(capsys, 'verify', '--domain', 'service_robot', '--bundle', str(path),
                     '--no-demo')
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1


def test_not_json_bundle(tmp_path, capsys):
    path = tmp_path / 'bad.json'
    path.write_text('{"schema_version": 1,')
    rc, _, err = run(capsys, 'verify', '--bundle', str(path), '--no-demo')
    assert rc == 2 and 'not valid JSON' in err


def test_unrealizable_spec_names_the_initial_state_and_exits_1(capsys, monkeypatch):
    """A mission the environment wins (here: the goal set emptied) is reported, exit 1."""
    real = domains.get('service_robot')
    dom = type(real).from_config(str(CONFIG))
    no_goal = np.zeros_like(dom.spec.guarantees[0])
    dom.spec = GR1(env_safe=dom.spec.env_safe, sys_safe=dom.spec.sys_safe,
                   guarantees=(no_goal,), guarantee_names=('found',))
    monkeypatch.setattr(domains, 'get', lambda name, config=None: dom)
    rc, _, err = run(capsys, 'synth', '--out', '/nonexistent/never-written.json')
    assert rc == 1
    assert 'unrealizable' in err and 'dock' in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize('bad', [['--fail-abort', '2'], ['--fail-stall', '-0.1'],
                                 ['--in-process', '--fail-detour', '0.1']])
def test_demo_navigation_failure_flags_are_checked_first(capsys, bad):
    rc, _, err = run(capsys, 'demo', *bad)
    assert rc == 2 and '--fail-' in err and len(err.strip().splitlines()) == 1, err
