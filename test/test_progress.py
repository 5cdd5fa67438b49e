"""Progress a person can read (issue 18, item 3) and the executor that relays it.

Off a terminal: plain lines at a modest rate with rounds done, simulated time, real-time
factor and ETA; on a terminal: a rich bar (several share one display).  The executor
returns results in task order from local processes or a Dask cluster, and relays the
reports tasks make from worker processes.
"""
import io
import re

import pytest
from rich.console import Console

from rsr_ros.apps import executor, progress


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def plain(total, **kw):
    out, clock = io.StringIO(), Clock()
    bar = progress.Progress('campaign', total, console=Console(file=out, width=200),
                            now=clock, **kw)
    return bar, out, clock


def test_off_a_terminal_it_writes_plain_lines_at_a_modest_rate():
    bar, out, clock = plain(1000)
    assert not bar.terminal
    for k in range(1, 1001):                # 0.37 s and 50 simulated s per round
        clock.t = 0.37 * k
        bar(k, 1000, 50.0 * k)
    bar.close()
    lines = out.getvalue().splitlines()
    assert lines == [line for line in lines if line.startswith('campaign: ')]
    assert bar.lines == len(lines)
    # 370 s of work: at most one line per 10 s, plus one per tenth, plus the last
    assert 10 <= len(lines) <= 370 / progress.PLAIN_EVERY_S + 10 + 1
    times = [clock_of(line) for line in lines]
    assert all(b >= a for a, b in zip(times, times[1:]))
    assert re.match(r'campaign: \d+/1000 rounds \(\d+ %\), sim [\d:]+, 135× real time, '
                    r'\d+:\d\d elapsed, ETA \d+:\d\d$', lines[0]), lines[0]
    assert lines[-1] == 'campaign: 1000/1000 rounds (100 %), sim 13:53:20, 135× real time, ' \
                        '6:10 elapsed'
    # halfway the ETA is the time so far
    half = [line for line in lines if line.startswith('campaign: 500/')]
    assert half and half[0].endswith('3:05 elapsed, ETA 3:05')


def clock_of(line):
    m, s = re.search(r'(\d+):(\d\d) elapsed', line).groups()
    return 60 * int(m) + int(s)


def test_fast_work_writes_one_line_per_tenth_and_slow_work_one_per_interval():
    bar, out, clock = plain(100)
    for k in range(1, 101):                 # all within one second
        clock.t = k / 100
        bar.update(k)
    bar.close()
    assert bar.lines == 10                  # each tenth; the last is the tenth tenth
    bar, out, clock = plain(10)
    for k in range(1, 41):                  # a report every 25 s, a unit every 100 s
        clock.t = 25.0 * k
        bar.update(k // 4)
    bar.close()
    assert bar.lines == 10                  # a line when something more is done
    bar, out, clock = plain(1000)
    for k in range(1, 100):                 # 99 updates over 99 s, under a tenth done
        clock.t = float(k)
        bar.update(k)
    assert bar.lines == 9                   # one per 10 s, not one per update
    assert 'ETA' in out.getvalue().splitlines()[-1]


def test_nothing_done_writes_nothing_and_a_repeated_report_counts_once():
    bar, out, clock = plain(10)
    clock.t = 60.0
    bar.show()
    assert out.getvalue() == ''
    for _ in range(3):
        bar.update(4, 100.0, key='fixed')   # absolute per key: no double counting
    bar.update(2, 50.0, key='switching')
    assert bar.done == 6 and bar.sim_seconds == 150.0
    assert bar.eta() == pytest.approx(40.0) and bar.real_time_factor() == pytest.approx(2.5)


def test_on_a_terminal_it_is_a_bar_and_bars_share_one_display():
    out = io.StringIO()
    console = Console(file=out, force_terminal=True, width=150)
    clock = Clock()
    outer = progress.Progress('bench', 2, 'benchmarks', console=console, now=clock)
    assert outer.terminal
    inner = progress.Progress('scaling', 4, 'points', console=console, now=clock)
    assert progress._live['users'] == 2
    for k in range(1, 5):
        clock.t = float(k)
        inner.update(k)
    inner.close()
    outer.update(2)
    outer.close()
    assert progress._live == {}
    text = re.sub(r'\x1b\[[0-9;?]*[A-Za-z]', '', out.getvalue())
    assert 'scaling: 4/4 points (100 %), 0:04 elapsed' in text
    assert 'bench' in text and '2/2 benchmarks (100 %)' in text
    assert '━' in text                      # the bar itself


def test_report_reaches_the_installed_progress_or_nothing():
    bar, _, _ = plain(10)
    progress.report('a')(3, 10, 30.0)       # nothing installed: nothing happens
    assert bar.done == 0
    progress.install(bar)
    try:
        progress.report('a')(3, 10, 30.0)
        progress.report('b')(2)
    finally:
        progress.install(None)
    assert bar.done_by == {'a': 3, 'b': 2} and bar.sim_seconds == 30.0


def _count_to(n):
    """A task that reports as it goes (from a worker process)."""
    report = progress.report(f'task {n}')
    for k in range(1, n + 1):
        report(k, n, 10.0 * k)
    return n * n


@pytest.mark.parametrize('jobs', [1, 2])
def test_the_executor_keeps_task_order_and_relays_reports(jobs):
    bar, _, _ = plain(10)
    seen = []
    ran = executor.run(_count_to, [4, 1, 3, 2], jobs=jobs, progress=bar,
                       done=lambda i, r: seen.append((i, r)))
    assert ran.results == [16, 1, 9, 4] and ran.where == 'local' and ran.workers == jobs
    assert sorted(seen) == [(0, 16), (1, 1), (2, 9), (3, 4)]
    assert bar.done == 10 and bar.sim_seconds == 100.0      # every report arrived
    assert progress._sink is None


def test_the_executor_on_a_dask_cluster_keeps_task_order():
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        ran = executor.run(_count_to, [4, 1, 3, 2], scheduler=cluster.scheduler_address)
    assert ran.results == [16, 1, 9, 4] and ran.workers == 2
    assert ran.where == cluster.scheduler_address


def test_an_unreachable_scheduler_is_a_usage_error(monkeypatch):
    monkeypatch.setattr(executor, 'CONNECT_TIMEOUT_S', 1)
    with pytest.raises(executor.UsageError, match='--scheduler tcp://127.0.0.1:9: cannot'):
        executor.run(_count_to, [1], scheduler='tcp://127.0.0.1:9')


def _deaf(path):
    """A task that, if ``path`` ends in 'deaf', ignores SIGTERM; it says it started in
    ``path`` and works on."""
    import signal
    import time
    if path.endswith('deaf'):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    with open(path, 'w') as f:
        f.write('started')
    time.sleep(120)


def test_cancel_kills_a_worker_that_outlives_sigterm(tmp_path, monkeypatch):
    """``Batch.cancel`` returns with every worker gone: one that ignores SIGTERM is killed
    after CANCEL_GRACE_S, the others end on SIGTERM, and each exit code is known."""
    import signal
    import time
    monkeypatch.setattr(executor, 'CANCEL_GRACE_S', 0.5)
    flags = [tmp_path / 'deaf', tmp_path / 'plain']
    batch = executor.Batch(_deaf, [str(f) for f in flags], 2)
    workers = batch.processes()
    t0 = time.monotonic()
    while not all(f.exists() for f in flags):
        assert time.monotonic() - t0 < 30, 'the tasks never started'
        time.sleep(0.05)
    batch.cancel()
    codes = sorted(proc.exitcode for proc in workers)
    assert codes == sorted([-signal.SIGKILL, -signal.SIGTERM])
