"""Where the runtime library's strategies come from: a synthesis worker process, or a log.

:class:`SynthesisWorker` runs the domain's own ``synthesize(p)`` in a separate process (the
multiprocessing ``spawn`` context: a process that has rclpy/DDS threads is never forked),
then the independent checker (``rsr_ros.core.check``) on the strategy's region W, the cost
row ``domain.costs`` and, where the domain has one, the worst-case row ``worst_costs``.  It
returns the strategy in the bundle's format (:func:`rsr_ros.bundle.format.strategy_entry`,
zlib+base64 tables) with its content hash.  One synthesis runs at a time; a request set may
supersede the queued ones; a worker that crashes, or runs past its time limit, is killed and
the request fails (restarted for the next).  Nothing here blocks unless asked to
(:meth:`SynthesisWorker.wait`).

:class:`ReplaySource` has the same surface and hands out the outcomes a log recorded, each at
the decision it was applied at: replay never re-synthesizes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import hashlib
import multiprocessing
from multiprocessing.connection import wait as wait_ready
import time

import numpy as np

from rsr_ros import domains
from rsr_ros.bundle import format as bundles
from rsr_ros.core.check import check_strategy, strategy_region
from rsr_ros.core.game import Strategy
from rsr_ros.core.library import strategy_hash
from rsr_ros.errors import BundleError, VerificationError

#: Default seconds one synthesis (with its check and cost rows) may take before the worker
#: is killed and the request fails.
DEFAULT_TIME_LIMIT_S = 120.0
#: Seconds a worker process may take to start (imports, building the domain's game).
STARTUP_LIMIT_S = 300.0
#: Seconds a closing worker gets to exit before it is killed.
CLOSE_GRACE_S = 2.0
#: The multiprocessing start method: never fork a process with rclpy/DDS threads.
START_METHOD = 'spawn'
#: Outcome statuses: a strategy, or why there is none.
OK, FAILED, TIMEOUT, CRASHED, SUPERSEDED = 'ok', 'failed', 'timeout', 'crashed', 'superseded'
STATUSES = (OK, FAILED, TIMEOUT, CRASHED, SUPERSEDED)
#: A logged cost row (and worst-case row) must equal the recomputed one within this (cost
#: units): the rows are float64 sums of the same terms in the same order, so equal in practice.
LOGGED_COST_TOL = 1e-6
#: Library message events that carry a strategy (the others say why there is none).
WITH_STRATEGY = ('adopted', 'duplicate', 'full')


@dataclass(frozen=True)
class WorkerSpec:
    """How to build the worker: the domain's registry name and config file, the time limit
    (s) per synthesis and an artificial latency added before each (tests and benchmarks:
    deterministic mode must not depend on it)."""

    domain: str
    config: str | None = None
    time_limit: float = DEFAULT_TIME_LIMIT_S
    delay_s: float = 0.0


@dataclass(frozen=True)
class Request:
    """Synthesize ρ_p: serial (0, 1, …, in the runtime's request order), p, and why."""

    serial: int
    p: tuple
    kind: str = 'trigger'           # 'trigger' (the belief now) or 'forecast'


@dataclass
class Outcome:
    """What became of a request.  ``message``: the strategy's JSON-able record (id, hash,
    p, the bundle-format entry, cost row ``costs``, worst-case row ``worst``, W's size and
    sha256) when status is OK; ``strategy`` and ``winning`` its decoded tables and W;
    ``seq``: in a log, the decision it was applied at."""

    serial: int
    p: tuple
    status: str
    reason: str = ''
    message: dict = field(default_factory=dict)
    strategy: object = None
    winning: np.ndarray | None = None
    seconds: float = 0.0            # wall time of the synthesis, check and cost rows
    seq: int | None = None
    cpu_seconds: float = 0.0        # the worker process's CPU time for it


def mask_sha256(mask: np.ndarray) -> str:
    """sha256 of a state mask (W), as its packed bits: the log's check of a recomputed W."""
    return hashlib.sha256(np.packbits(np.asarray(mask, dtype=bool)).tobytes()).hexdigest()


def synthesize_checked(domain, p,
                       fingerprint: str | None = None) -> tuple[dict, object, np.ndarray]:
    """ρ_p by ``domain.synthesize``, checked: (message, strategy, W).

    W is the strategy's winning region in its initial memory; the independent checker must
    accept every play from W, and W must hold the domain's start state (the cost rows are
    from there).  VerificationError otherwise.  The message names the game's ``fingerprint``
    (computed when not given), so that a runtime never adopts a strategy of another game.
    """
    q = np.asarray(p, dtype=float)
    strategy = domain.synthesize(q)
    win = strategy_region(domain.game, domain.spec, strategy)
    result = check_strategy(domain.game, domain.spec, strategy, win)
    if not result.ok:
        raise VerificationError(f'ρ_p at p = {q.tolist()} fails the checker: {result.message}')
    if not win[domain.round_start]:
        raise VerificationError(f'ρ_p at p = {q.tolist()} does not win from the start state')
    costs = np.asarray(domain.costs(strategy), dtype=float)
    worst = getattr(domain, 'worst_costs', None)
    worst = None if worst is None else np.asarray(worst(strategy), dtype=float)
    entry = bundles.strategy_entry(-1, q, strategy, np.zeros(0, dtype=bool),
                                   describe=domain.describe(strategy),
                                   **domain.details(strategy))
    del entry['winning'], entry['index']         # W by its hash: the checker recomputes it
    h = strategy_hash(strategy)
    message = {'id': h, 'hash': h, 'p': q.tolist(), 'strategy': entry,
               'costs': costs.tolist(), 'worst': None if worst is None else worst.tolist(),
               'winning_size': int(win.sum()), 'winning_sha256': mask_sha256(win),
               'fingerprint': fingerprint or domain.fingerprint()}
    return message, strategy, win


def outcome_from_message(domain, msg: dict, where: str = 'strategy library message') -> Outcome:
    """A logged library message as the outcome it was, its strategy re-checked independently.

    The tables are decoded from the bundle format, hashed (= the logged id), W recomputed
    by the checker (its sha256 = the logged one) and checked from every state of it, and
    the cost row and worst-case row recomputed and compared within LOGGED_COST_TOL.
    BundleError (one line, naming ``where`` and the field) on any mismatch.
    """
    try:
        event, serial, p, seq = msg['event'], int(msg['request']), tuple(msg['p']), msg['seq']
        if isinstance(seq, bool) or not isinstance(seq, int):
            raise ValueError(f'seq {seq!r} is not a decision number')
    except (KeyError, TypeError, ValueError) as exc:
        raise BundleError(f'{where}: not a library message ({exc})') from None
    seconds = (float(msg.get('seconds', 0.0)), float(msg.get('cpu_seconds', 0.0)))
    if event not in WITH_STRATEGY:
        status = event if event in STATUSES else FAILED
        return Outcome(serial, p, status, str(msg.get('reason', '')), seconds=seconds[0],
                       seq=seq, cpu_seconds=seconds[1])
    try:
        entry = msg['strategy']
        strategy = Strategy(action=bundles.decode_table(entry['action'], f'{where}.action'),
                            memory=bundles.decode_table(entry['next_memory'],
                                                        f'{where}.next_memory'),
                            initial_memory=int(entry['initial_memory']))
        logged = {k: msg[k] for k in ('id', 'hash', 'costs', 'worst', 'winning_sha256')}
    except (KeyError, TypeError, ValueError) as exc:
        raise BundleError(f'{where}: malformed strategy ({exc})') from None
    if strategy.action.shape[1:] != domain.game.delta.shape[:2]:
        raise BundleError(f'{where}: strategy tables {strategy.action.shape} do not fit the game')
    h = strategy_hash(strategy)
    if logged['id'] != h or logged['hash'] != h:
        raise BundleError(f'{where}: content hash {h[:12]} differs from the logged id '
                          f'{str(logged["id"])[:12]}')
    win = strategy_region(domain.game, domain.spec, strategy)
    if mask_sha256(win) != logged['winning_sha256'] or not win[domain.round_start]:
        raise BundleError(f'{where}: W recomputed by the checker differs from winning_sha256')
    result = check_strategy(domain.game, domain.spec, strategy, win)
    if not result.ok:
        raise BundleError(f'{where}: strategy {h[:8]} fails the checker: {result.message}')
    rows = [('costs', domain.costs)]
    if getattr(domain, 'worst_costs', None) is not None and logged['worst'] is not None:
        rows.append(('worst', domain.worst_costs))
    for key, recompute in rows:
        mine, theirs = np.asarray(recompute(strategy), float), np.asarray(logged[key], float)
        if mine.shape != theirs.shape or np.max(np.abs(mine - theirs)) > LOGGED_COST_TOL:
            raise BundleError(f'{where}: {key} {theirs.tolist()} differ from the recomputed '
                              f'{mine.tolist()}')
    return Outcome(serial, p, OK, '', dict(msg), strategy, win, seconds[0], seq, seconds[1])


def _serve(spec: WorkerSpec, conn) -> None:
    """The worker process: build the domain once, then answer (serial, p) until None."""
    domain = domains.get(spec.domain, spec.config)
    domain.win                                      # once, before the first request
    fingerprint = domain.fingerprint()
    conn.send(('ready',))
    while True:
        job = conn.recv()
        if job is None:
            return
        serial, p = job
        t0, c0 = time.perf_counter(), time.process_time()
        if spec.delay_s > 0:
            time.sleep(spec.delay_s)
        try:
            message, strategy, win = synthesize_checked(domain, p, fingerprint)
        except Exception as exc:  # noqa: BLE001 - any failure is the request's outcome
            conn.send((FAILED, serial, f'{type(exc).__name__}: {exc}'[:300],
                       (time.perf_counter() - t0, time.process_time() - c0)))
            continue
        conn.send((OK, serial, (message, strategy.action, strategy.memory,
                                int(strategy.initial_memory), win),
                   (time.perf_counter() - t0, time.process_time() - c0)))


class SynthesisWorker:
    """One synthesis process for one domain; requests queue, one runs at a time.

    ``submit(requests)`` adds a request set (with ``supersede``, the queued requests that
    have not started are dropped, each reported SUPERSEDED); ``collect()`` returns the
    outcomes that arrived (never blocks; it also enforces the time limit and notices a
    crashed process); ``wait(timeout)`` blocks until one arrives; ``close()`` ends it.
    """

    def __init__(self, spec: WorkerSpec, supersede: bool = True):
        self.spec, self.supersede = spec, bool(supersede)
        self._ctx = multiprocessing.get_context(START_METHOD)
        self._proc = self._conn = None
        self._ready = False
        self._started = 0.0             # process start (monotonic s)
        self._queue: list[Request] = []
        self._busy: tuple[Request, float] | None = None     # the request running, since
        self._done: list[Outcome] = []
        self.restarts = 0

    # -- the process ---------------------------------------------------------------------------
    def start(self) -> None:
        """Start the process now (it builds the domain while the robot plays)."""
        if self._proc is not None:
            return
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(target=_serve, args=(self.spec, child), daemon=True,
                                       name=f'rsr-synthesis-{self.spec.domain}')
        self._proc.start()
        child.close()
        self._conn, self._ready, self._started = parent, False, time.monotonic()

    def _kill(self) -> None:
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        self._ready = False
        if conn is not None:
            conn.close()
        if proc is not None:
            proc.kill()
            proc.join(CLOSE_GRACE_S)
        self.restarts += 1

    def close(self) -> None:
        """Ask the process to end, kill it when it does not; queued requests are dropped."""
        self._queue.clear()
        if self._proc is None:
            return
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        self._proc.join(CLOSE_GRACE_S)
        self._kill()
        self.restarts -= 1

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def ready(self) -> bool:
        """The process has built its domain and takes requests (never blocks)."""
        self._pump()
        return self._ready

    # -- requests ------------------------------------------------------------------------------
    def submit(self, requests) -> None:
        """A new request set (see the class); starts the process if needed."""
        requests = list(requests)
        if self.supersede and requests:
            self._done += [Outcome(r.serial, r.p, SUPERSEDED, 'a newer request set came first')
                           for r in self._queue]
            self._queue.clear()
        self._queue += requests
        self.start()
        self._pump()

    @property
    def pending(self) -> list[int]:
        """Serials queued or running (not reported yet)."""
        busy = [] if self._busy is None else [self._busy[0].serial]
        return busy + [r.serial for r in self._queue]

    def _fail_busy(self, status: str, reason: str) -> None:
        request, since = self._busy
        self._busy = None
        self._done.append(Outcome(request.serial, request.p, status, reason,
                                  seconds=time.monotonic() - since))

    def _pump(self) -> None:
        """Read what the process sent, enforce the limits, hand it the next request."""
        while self._proc is not None and self._conn is not None:
            try:
                if not self._conn.poll():
                    break
                msg = self._conn.recv()
            except (EOFError, OSError):
                break
            if msg[0] == 'ready':
                self._ready = True
                continue
            self._take(msg)
        now = time.monotonic()
        if self._proc is not None and not self._proc.is_alive():
            exitcode = self._proc.exitcode
            if self._busy is not None:
                self._fail_busy(CRASHED, f'the synthesis process died (exit code {exitcode})')
            elif not self._ready and self._queue:
                r = self._queue.pop(0)
                self._done.append(Outcome(r.serial, r.p, CRASHED, f'the synthesis process '
                                          f'died while starting (exit code {exitcode})'))
            self._kill()
        elif self._busy is not None and now - self._busy[1] > self.spec.time_limit:
            self._fail_busy(TIMEOUT, f'no strategy within the time limit '
                                     f'{self.spec.time_limit:g} s')
            self._kill()
        elif self._proc is not None and not self._ready and \
                now - self._started > STARTUP_LIMIT_S and self._queue:
            r = self._queue.pop(0)
            self._done.append(Outcome(r.serial, r.p, CRASHED, f'the synthesis process did not '
                                      f'start within {STARTUP_LIMIT_S:g} s'))
            self._kill()
        if self._busy is None and self._queue:
            if self._proc is None:
                self.start()
            if self._ready:
                request = self._queue.pop(0)
                self._conn.send((request.serial, list(request.p)))
                self._busy = (request, time.monotonic())

    def _take(self, msg) -> None:
        """A result from the process for the running request."""
        status, serial, payload, (seconds, cpu) = msg
        request = self._busy[0] if self._busy is not None else None
        if request is None or request.serial != serial:
            return                      # a killed request's late answer
        self._busy = None
        if status != OK:
            self._done.append(Outcome(serial, request.p, status, payload, seconds=seconds,
                                      cpu_seconds=cpu))
            return
        message, action, memory, initial, win = payload
        strategy = Strategy(action=action, memory=memory, initial_memory=initial)
        self._done.append(Outcome(serial, request.p, OK, '', message, strategy,
                                  np.asarray(win, dtype=bool), seconds, cpu_seconds=cpu))

    def pump(self) -> None:
        """Hand the process its next request and read what it sent (never blocks)."""
        self._pump()

    def collect(self, seq: int | None = None) -> list[Outcome]:
        """The outcomes that arrived since the last call (``seq`` is a log's business)."""
        self._pump()
        out, self._done = self._done, []
        return out

    def _deadline(self) -> float | None:
        if self._busy is not None:
            return self._busy[1] + self.spec.time_limit
        if self._proc is not None and not self._ready:
            return self._started + STARTUP_LIMIT_S
        return None

    def wait(self, timeout: float | None = None) -> list[Outcome]:
        """Block until an outcome arrives (or ``timeout`` s pass; the time limit always
        ends a wait for a running request)."""
        end = None if timeout is None else time.monotonic() + float(timeout)
        while True:
            out = self.collect()
            if out or not self.pending:
                return out
            limits = [t for t in (end, self._deadline()) if t is not None]
            left = max(0.0, min(limits) - time.monotonic()) if limits else None
            if end is not None and time.monotonic() >= end:
                return []
            if self._conn is not None and self._proc is not None:
                wait_ready([self._conn, self._proc.sentinel],
                           None if left is None else left + 1e-3)


class ReplaySource:
    """A log's outcomes (each with the ``seq`` it was applied at) as the library's source:
    ``collect(seq)`` returns those applied at decision ``seq``; nothing is synthesized."""

    def __init__(self, outcomes):
        self._left = sorted(outcomes, key=lambda o: (o.seq, o.serial))
        self.submitted: list[Request] = []
        self.restarts = 0

    def start(self) -> None:
        """Nothing to start."""

    def pump(self) -> None:
        """Nothing runs."""

    def close(self) -> None:
        """Nothing to end."""

    @property
    def pending(self) -> list[int]:
        return [o.serial for o in self._left]

    def submit(self, requests) -> None:
        self.submitted += list(requests)

    def collect(self, seq: int | None = None) -> list[Outcome]:
        out = [o for o in self._left if o.seq == seq]
        self._left = [o for o in self._left if o.seq != seq]
        return out

    def wait(self, timeout: float | None = None) -> list[Outcome]:
        """A runtime off the recorded path waits for an outcome the log has later: hand out
        the next one (the decision comparison names the divergence)."""
        if not self._left:
            return []
        seq = self._left[0].seq
        return self.collect(seq)
