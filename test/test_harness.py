"""The shared test harness (conftest.py) fails where it should: the clean-exit assertion on
a process that exits non-zero, prints a traceback or ignores the signal, and the switcher
parameters' one set of defaults."""
import subprocess
import sys

import conftest
from conftest import assert_stops, switcher_args, switcher_parameters
import pytest

#: A child that prints 'ready' and then handles SIGINT as the given Python statement.
CHILD = ('import signal, sys, time\n'
         'def on_sigint(*_):\n'
         '    {}\n'
         'signal.signal(signal.SIGINT, on_sigint)\n'
         'print("ready", flush=True)\n'
         'time.sleep(60)\n')


def child(statement: str) -> tuple[subprocess.Popen, str]:
    """The CHILD process with ``statement`` as its SIGINT handler, once it is ready."""
    proc = subprocess.Popen([sys.executable, '-c', CHILD.format(statement)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    return proc, conftest.read_until(proc, 'ready', 30.0)


@pytest.mark.parametrize('statement, words', [
    ('sys.exit(0)', None),
    ('sys.exit(3)', 'exited 3'),
    ('raise RuntimeError("boom")', 'exited 1'),
    ('print("Traceback (most recent call last):", flush=True); sys.exit(0)', 'Traceback'),
    ('pass', 'to stop'),                    # ignores SIGINT: killed, and reported as slow
])
def test_assert_stops_fails_on_a_bad_exit(monkeypatch, statement, words):
    monkeypatch.setattr(conftest, 'SIGINT_EXIT_SECONDS', 1.0)
    monkeypatch.setattr(conftest, 'KILL_GRACE_SECONDS', 0.5)
    proc, seen = child(statement)
    try:
        if words is None:
            assert 'ready' in assert_stops(proc, seen=seen)
        else:
            with pytest.raises(AssertionError, match=words):
                assert_stops(proc, seen=seen)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.poll() is not None             # never left running


def test_switcher_defaults_are_set_once_and_overridable():
    files = ('cfg.yaml', 'bundle.json')
    values = switcher_parameters(files, belief_timeout=2.0, pose_source='map')
    assert values == {'bundle': 'bundle.json', 'config': 'cfg.yaml', 'belief_timeout': 2.0,
                      'restore_on_start': False, 'pose_source': 'map'}
    assert switcher_parameters(files, restore_on_start=True)['restore_on_start'] is True
    assert switcher_args(files) == ['-p', 'bundle:=bundle.json', '-p', 'config:=cfg.yaml',
                                    '-p', 'belief_timeout:=0.0', '-p', 'restore_on_start:=false']
