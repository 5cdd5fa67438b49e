"""Every node exits 0 without a traceback on SIGINT and on SIGTERM (issue 11, item 6).

The colcon-installed executables (what ``ros2 run`` starts) are run two ways: as a direct
child, and as a background job of a non-interactive shell, where SIGINT is inherited as
ignored (``bash -c 'exe & wait'``: POSIX shells ignore SIGINT in asynchronous commands
when job control is off).  systemd, ``docker stop`` and launch's escalation send SIGTERM.
Each case starts every node once per signal, all at once (startup dominates the time).
"""
import itertools
import os
import shlex
import signal
import subprocess
import sys

from conftest import install_env, read_until
import pytest

#: node → (extra --ros-args, the line it logs once it spins).
NODES = {
    'sim_node': ((), 'sim_node ready'),
    'belief_node': ((), 'belief_node ready'),
    'switcher_node': ((), 'switcher_node ready'),
    'recorder_node': (('-p', 'topics:=[/belief]'), 'recording'),
}
#: Seconds a node may take to start or to stop on a busy 2-core machine (not a timing
#: requirement: a node that ignores the signal is killed after this and fails).
START_S = 120.0
STOP_S = 30.0
SIGNALS = (signal.SIGINT, signal.SIGTERM)


def command(install, exe):
    path = install / 'rsr_ros' / 'lib' / 'rsr_ros' / exe
    share = install / 'rsr_ros' / 'share' / 'rsr_ros' / 'config'
    return [str(path), '--ros-args', '--params-file', str(share / f'{exe}.yaml'),
            *NODES[exe][0]]


def background(cmd):
    """``cmd`` as a background job of a non-interactive shell that prints its pid."""
    return ['bash', '-c', f'{shlex.join(cmd)} & echo "pid=$!"; wait $!']


def default_sigint():
    """In the child: SIGINT as an interactive shell leaves it, whatever this process got
    (a CI runner or ``nohup`` may start pytest with SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_a_background_job_of_a_script_inherits_sigint_ignored():
    probe = [sys.executable, '-c',
             'import signal; print(signal.getsignal(signal.SIGINT) == signal.SIG_IGN)']
    out = subprocess.run(background(probe), capture_output=True, text=True, timeout=60)
    assert out.stdout.split()[-1] == 'True', out
    direct = subprocess.run(probe, capture_output=True, text=True, timeout=60,
                            preexec_fn=default_sigint)
    assert direct.stdout.split()[-1] == 'False', direct


@pytest.mark.parametrize('way', ['direct', 'background'])
def test_every_node_exits_0_on_sigint_and_sigterm(colcon_install, tmp_path, way):
    env = {**install_env(colcon_install), 'PYTHONUNBUFFERED': '1'}
    runs = []
    for k, (exe, sig) in enumerate(itertools.product(NODES, SIGNALS)):
        cmd = command(colcon_install, exe)
        cwd = tmp_path / str(k)
        cwd.mkdir()
        proc = subprocess.Popen(background(cmd) if way == 'background' else cmd, env=env,
                                cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                preexec_fn=None if way == 'background' else default_sigint)
        runs.append((exe, sig, proc))
    results, targets = [], []
    try:
        for exe, sig, proc in runs:
            seen, target = '', proc.pid
            if way == 'background':
                seen = read_until(proc, 'pid=', START_S, seen)
                seen = read_until(proc, '\n', START_S, seen)
                target = int(seen.split('pid=')[1].split()[0])
                targets.append(target)
            seen = read_until(proc, NODES[exe][1], START_S, seen)
            os.kill(target, sig)
            results.append([exe, sig, proc, seen])
        for result in results:
            proc = result[2]
            proc.wait(timeout=STOP_S)
            result[3] += proc.stdout.read().decode(errors='replace')
    finally:
        for _, _, proc in runs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        for pid in targets:         # a job the shell left behind
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    bad = [f'{exe} on {sig.name}: exit {proc.returncode}\n{seen[-1500:]}'
           for exe, sig, proc, seen in results
           if proc.returncode != 0 or 'Traceback' in seen]
    assert len(results) == len(runs) and not bad, '\n\n'.join(bad)
