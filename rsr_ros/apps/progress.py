"""Progress of long work a person can read: rounds done, simulated time, real-time factor, ETA.

On a terminal it is a rich bar on the shared console (``rsr_ros.apps.console``: what the
command prints there goes above it; several bars share one display: ``rsr bench`` shows
its benchmarks and, below, the sweep or loop running); off a terminal (CI, logs, pipes) it
is plain lines on stderr, so that stdout (tables, JSON) stays clean: at most one every
PLAIN_EVERY_S seconds unless another tenth of the work is done, and the last.  No thread is
started (the bar is redrawn when an update comes), so worker processes forked while it
shows inherit no held lock.

Work that runs in worker processes reports with :func:`report`, which reaches the
:class:`Progress` that the parent :func:`install` ed (``rsr_ros.apps.executor`` relays
it); elsewhere it does nothing.  Updates are absolute and keyed (one key per task: a
policy, an episode), so repeated or late reports cannot double-count.
"""
from __future__ import annotations

import time

#: Off a terminal: a plain line at most this often (s), unless a new tenth is done.
PLAIN_EVERY_S = 10.0
#: Off a terminal: a plain line each time this fraction more of the total is done.
PLAIN_EVERY_FRACTION = 0.1
#: On a terminal: the bar is redrawn at most this often (s).
REDRAW_EVERY_S = 0.1

_live: dict = {}        # the rich display the terminal bars share, while one is open
_sink = None            # where report() sends: a Progress, a queue's put, or None


def clock(seconds: float | None) -> str:
    """``h:mm:ss`` (or ``m:ss``) of a duration; '?' when unknown."""
    if seconds is None or seconds != seconds or seconds == float('inf'):
        return '?'
    s = int(round(seconds))
    h, rest = divmod(s, 3600)
    return f'{h}:{rest // 60:02d}:{rest % 60:02d}' if h else f'{rest // 60}:{rest % 60:02d}'


class Progress:
    """Progress of ``total`` ``unit`` of ``what``; ``update(done, sim_seconds, key)``.

    Also a callback: ``progress(done, total, sim_seconds)`` is how the loop runners call it.
    ``console``: a rich Console (default: the shared console on a terminal, else stderr);
    ``terminal``: bar or lines (default: whether ``console`` is an interactive terminal);
    ``now``: the wall clock (tests).
    """

    def __init__(self, what: str, total: int, unit: str = 'rounds', *, console=None,
                 terminal: bool | None = None, every_s: float = PLAIN_EVERY_S,
                 every_fraction: float = PLAIN_EVERY_FRACTION, now=time.monotonic):
        if console is None:
            console = _default_console()
        self.what, self.total, self.unit = what, max(0, int(total)), unit
        self.console, self.now = console, now
        self.terminal = (console.is_terminal and not console.is_dumb_terminal
                         if terminal is None else terminal)
        self.every_s, self.every_fraction = float(every_s), float(every_fraction)
        self.t0 = now()
        self.done_by: dict = {}
        self.sim_by: dict = {}
        self.lines = 0                      # plain lines written
        self._last = (self.t0, 0, 0)         # plain: (time, done, tenths done) of the last line
        self._drawn = -float('inf')
        self._task = None
        self.closed = False
        if self.terminal:
            self._open_bar()

    # -- the numbers ---------------------------------------------------------------------
    @property
    def done(self) -> int:
        return int(sum(self.done_by.values()))

    @property
    def sim_seconds(self) -> float | None:
        return float(sum(self.sim_by.values())) if self.sim_by else None

    @property
    def elapsed(self) -> float:
        return self.now() - self.t0

    def eta(self) -> float | None:
        """Seconds left at the rate so far (None before anything is done)."""
        done, elapsed = self.done, self.elapsed
        if done <= 0 or elapsed <= 0:
            return None
        return max(0.0, (self.total - done) * elapsed / done)

    def real_time_factor(self) -> float | None:
        sim, elapsed = self.sim_seconds, self.elapsed
        return sim / elapsed if sim is not None and elapsed > 0 else None

    def summary(self) -> str:
        """``12/30 rounds (40 %), sim 0:31:10, 41× real time, 0:45 elapsed, ETA 1:08``."""
        pct = 100.0 * self.done / self.total if self.total else 100.0
        parts = [f'{self.done}/{self.total} {self.unit} ({pct:.0f} %)']
        if self.sim_seconds is not None:
            parts.append(f'sim {clock(self.sim_seconds)}')
            rtf = self.real_time_factor()
            if rtf is not None:
                parts.append(f'{rtf:.0f}× real time' if rtf >= 10 else f'{rtf:.1f}× real time')
        parts.append(f'{clock(self.elapsed)} elapsed')
        if self.done < self.total:
            parts.append(f'ETA {clock(self.eta())}')
        return ', '.join(parts)

    # -- updates ---------------------------------------------------------------------------
    def update(self, done: float, sim_seconds: float | None = None, key=None) -> None:
        """``done`` units (and ``sim_seconds`` simulated) so far for ``key``."""
        if self.closed:
            return
        self.done_by[key] = done
        if sim_seconds is not None:
            self.sim_by[key] = float(sim_seconds)
        self.show()

    def __call__(self, done: float, total: int | None = None,
                 sim_seconds: float | None = None, key=None) -> None:
        if total is not None and key is None:
            self.total = int(total)
        self.update(done, sim_seconds, key)

    def show(self, force: bool = False) -> None:
        """Redraw the bar, or write a plain line if one is due (``force``: if anything
        changed since the last)."""
        if self.terminal:
            now = self.now()
            if force or now - self._drawn >= REDRAW_EVERY_S or self.done >= self.total:
                self._drawn = now
                _live['progress'].update(self._task, total=self.total, completed=self.done,
                                         info=self.summary())
                _live['progress'].refresh()
            return
        now, done = self.now(), self.done
        tenth = int(done / self.total / self.every_fraction) if self.total else 0
        last_t, last_done, last_tenth = self._last
        if done == last_done:
            return
        if force or done >= self.total or tenth != last_tenth or now - last_t >= self.every_s:
            self._last = (now, done, tenth)
            self.lines += 1
            self.console.print(f'{self.what}: {self.summary()}', markup=False, highlight=False,
                               soft_wrap=True)

    def close(self) -> None:
        if self.closed:
            return
        self.show(force=True)
        self.closed = True
        if self.terminal:
            bars = _live['progress']
            _live['users'] -= 1
            if not _live['users']:
                bars.stop()             # the last bar stays on the screen
                _live.clear()
            else:                       # an inner bar: its last state, above the others
                bars.remove_task(self._task)
                bars.console.print(f'{self.what}: {self.summary()}', markup=False,
                                   highlight=False)
                bars.refresh()

    def __enter__(self) -> 'Progress':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _open_bar(self) -> None:
        from rich.progress import BarColumn, Progress as Bars, TextColumn
        if 'progress' not in _live:
            bars = Bars(TextColumn('{task.description}'), BarColumn(),
                        TextColumn('{task.fields[info]}'), console=self.console,
                        auto_refresh=False, redirect_stdout=False, redirect_stderr=False)
            bars.start()
            _live.update(progress=bars, users=0)
        _live['users'] += 1
        self._task = _live['progress'].add_task(self.what, total=self.total,
                                                info=self.summary())


def _default_console():
    from rsr_ros.apps.console import console     # rich: only when progress is shown
    if console.is_terminal and not console.is_dumb_terminal:
        return console
    from rich.console import Console
    return Console(stderr=True, highlight=False)


# -- reports from where the Progress is not -----------------------------------------------------
def install(sink) -> None:
    """Where :func:`report` sends from this process: a Progress, a ``put((key, done, sim))``
    callable (a worker's queue), or None."""
    global _sink
    _sink = sink


def report(key):
    """A callback ``(done, total=None, sim_seconds=None)`` that reports for ``key`` to the
    installed sink (nothing when none is)."""
    def send(done, total=None, sim_seconds=None):
        sink = _sink
        if sink is None:
            return
        if isinstance(sink, Progress):
            sink.update(done, sim_seconds, key)
        else:
            sink((key, done, sim_seconds))
    return send
