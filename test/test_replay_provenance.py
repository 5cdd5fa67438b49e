"""Logs that say what made them (issue 19, item 4): the start record names the domain the
switcher really plays, its game fingerprint and its bundle's content digest; a plain
``rsr replay LOG`` rebuilds exactly that runtime, or refuses in one line (exit 2) a log
made by another domain or bundle, never with a traceback or a divergence report.
"""
import hashlib
import json

import pytest

from rsr_ros import domains
from rsr_ros.apps.cli import main as rsr
from rsr_ros.apps.loop.engine import Engine
from rsr_ros.apps.loop.record import encoder, write_run
from rsr_ros.bundle import format as bundles
from rsr_ros.errors import BundleError
from rsr_ros.logs import replay
from rsr_ros.logs.reader import open_log
from rsr_ros.logs.runlog import read_run
from rsr_ros.logs.writer import McapWriter
from rsr_ros.runtime.mission import MissionRuntime

ROBUST = 'service_robot_robust'


def start_record(path) -> dict:
    """The first /decision record of a log (the start record)."""
    run, _ = read_run(str(path))
    return json.loads(run.decisions[0][1])


def file_sha256(path) -> str:
    with open(path, 'rb') as f:
        return hashlib.sha256(f.read()).hexdigest()


def test_plain_replay_of_the_demos_own_log(demo_loop, capsys):
    """`rsr demo` (the ROS loop, one round) then the documented `rsr replay runs/<id>/run.mcap`
    with no other argument: the start record names the robust game and its bundle, and every
    decision is reproduced (the perfect-sensing runtime the old start record named would
    not reproduce them).  conftest's demo_loop runs the demo once for this test and
    test_library_ros; its seed (DEMO_LOOP_SEED) finds the human in the first room."""
    code, folder = demo_loop
    assert code == 0
    log = folder / 'run.mcap'
    path = bundles.default_path(ROBUST)
    start = start_record(log)
    assert start['kind'] == 'start' and start['domain'] == ROBUST
    assert start['fingerprint'] == bundles.load(path)['game']['fingerprint']
    assert start['bundle_sha256'] == file_sha256(path)
    capsys.readouterr()
    assert rsr(['replay', str(log), '--no-plot']) == 0
    out = capsys.readouterr().out
    assert 'decisions reproduced' in out and 'divergence' not in out
    perfect = MissionRuntime.from_files(bundles.default_path('service_robot'),
                                        restore_on_start=True)
    assert not replay.replay(str(log), runtime=perfect).ok


@pytest.fixture(scope='module')
def robust_log(tmp_path_factory):
    """A one-round in-process log of the robust game (start record as switcher_node's)."""
    result = Engine('switching', seed=3, rounds=1, domain=domains.get(ROBUST)).run()
    path = tmp_path_factory.mktemp('provenance') / 'robust.mcap'
    write_run(result, str(path))
    return path


def restarted(src, dst, **fields):
    """A copy of the log whose start record has ``fields`` set (None: removed)."""
    log = open_log(str(src))
    with McapWriter(str(dst)) as w:
        first = True
        for m in log.messages():
            w.add_topic(m.topic, m.schema)
            data = m.data
            if m.topic == '/decision' and first:
                first = False
                rec = start_record(src)
                for key, value in fields.items():
                    if value is None:
                        rec.pop(key, None)
                    else:
                        rec[key] = value
                data = encoder('std_msgs/msg/String')({'data': json.dumps(rec)})
            w.write(m.topic, data, m.log_time_ns)
    return dst


def refused(capsys, log, *needles) -> str:
    """`rsr replay LOG` exits 2 with one line naming every needle; no traceback, no
    divergence report."""
    capsys.readouterr()
    assert rsr(['replay', str(log), '--no-plot']) == 2
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in err and 'divergence' not in out, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def test_the_robust_log_names_its_bundle_and_replays(robust_log, capsys):
    start = start_record(robust_log)
    path = bundles.default_path(ROBUST)
    assert (start['domain'], start['bundle_sha256']) == (ROBUST, file_sha256(path))
    assert rsr(['replay', str(robust_log), '--no-plot']) == 0


@pytest.mark.parametrize('name, needles', [
    ('uam', ("'uam'", 'no mission runtime', ROBUST)),
    ('no_such_domain', ("'no_such_domain'", 'not a domain here')),
])
def test_a_log_of_another_domain_is_one_line(robust_log, tmp_path, capsys, name, needles):
    log = restarted(robust_log, tmp_path / 'other.mcap', domain=name)
    refused(capsys, log, str(log), *needles)


@pytest.mark.parametrize('field, what', [('bundle_sha256', 'bundle'), ('fingerprint', 'game')])
def test_a_log_of_another_bundle_names_both(robust_log, tmp_path, capsys, field, what):
    local = start_record(robust_log)[field]
    log = restarted(robust_log, tmp_path / 'other.mcap', **{field: '0123456789ab' * 5})
    refused(capsys, log, f'{what} 0123456789ab', f'{what} {local[:12]}', 'another')


def test_a_log_named_as_another_domain_is_a_mismatch_not_a_divergence(robust_log, tmp_path,
                                                                      capsys):
    """The robust game's bundle under the name service_robot (the old demo's start record):
    the local service_robot bundle is another one; named, not replayed into a divergence."""
    log = restarted(robust_log, tmp_path / 'renamed.mcap', domain='service_robot')
    local = bundles.content_digest(bundles.load(bundles.default_path('service_robot')))
    refused(capsys, log, 'service_robot', local[:12],
            start_record(robust_log)['bundle_sha256'][:12])


def test_a_log_whose_bundle_is_not_here(robust_log, tmp_path, capsys, monkeypatch):
    missing = str(tmp_path / 'nowhere' / 'bundle.json')
    monkeypatch.setattr(bundles, 'default_path', lambda domain, root=None: missing)
    refused(capsys, robust_log, 'not available', missing,
            start_record(robust_log)['bundle_sha256'][:12])


def test_a_start_record_with_odd_names(robust_log, tmp_path, capsys):
    log = restarted(robust_log, tmp_path / 'odd.mcap', domain=7)
    refused(capsys, log, 'not names')


def test_from_files_plays_the_domain_its_bundle_was_made_for():
    """switcher_node's loading path: the robust bundle (with its domain's packaged config)
    is the robust game and the start record says so; a UAM bundle has no runtime (one
    line); the plain bundle with the robust config is another game."""
    config = domains.get(ROBUST).config_path
    rt = MissionRuntime.from_files(bundles.default_path(ROBUST))
    assert rt.domain.name == ROBUST and rt.start.domain == ROBUST
    assert rt.start.as_dict()['bundle_sha256'] == file_sha256(bundles.default_path(ROBUST))
    with pytest.raises(BundleError, match="domain 'uam' has no mission runtime"):
        MissionRuntime.from_files(bundles.default_path('uam'), config)
    with pytest.raises(BundleError, match='fingerprint'):       # the robust config, another game
        MissionRuntime.from_files(bundles.default_path('service_robot'), config)
