"""The runtime strategy library: requests for ρ_p, the worker's outcomes, adoption at a legal
switching point (docs/switching.md "The strategy library").

A part of the mission runtime ``rt`` (as :mod:`~rsr_ros.runtime.anchoring` is), enabled by
``MissionRuntime(..., library=LibrarySettings(...))``; without it the runtime is exactly the
offline one.  The maths (S_k over the current set, certificates, dedupe, eviction order) is
:mod:`rsr_ros.core.library`; the strategies come from a :mod:`~rsr_ros.runtime.worker`
source: a synthesis process, or a log's outcomes in replay.

* **Requests.**  At a legal switching point (θ's V full) the belief p is requested when
  ``StrategyLibrary.wanted`` says so (certified gap above ``gap_threshold``, p not near a
  known point); :meth:`RuntimeLibrary.forecast` requests the beliefs that can hold at the
  next round start at once, so that they are ready when the belief gets there.
* **Checkpoints.**  Before every step at a legal switching point the outcomes delivered are
  applied: a checked strategy is adopted (its S_k and W_k join θ/τ) unless its cost row
  duplicates a held one; over the cap the least recently active learned strategy is
  evicted.  θ's rule is untouched: V and the active strategy's memory carry over.
* **Modes.**  DETERMINISTIC (lock-step, in-process): every request is answered at the first
  checkpoint after it; if it is not, the runtime holds — it queues its inputs and decides
  nothing — until :meth:`poll` / :meth:`wait` get the outcome (a strategy, or the worker's
  failure or time-out), so decisions do not depend on CPU load.  FREE (a real robot): what
  has arrived is applied at the checkpoint, the robot never waits.  Every outcome is a
  library message (``Update.library``) with the decision ``seq`` it was applied at, so a
  replay delivers each at the same decision without synthesizing.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import functools
import math
import time

import numpy as np

from rsr_ros.core.library import (DEFAULT_CAP, DEFAULT_GAP_THRESHOLD, Held, LibraryFull,
                                  offline_held, short_id, strategy_hash, StrategyLibrary)
from rsr_ros.core.simplex import validate_distribution
from rsr_ros.errors import ConfigError, UsageError
from rsr_ros.runtime.records import Update
from rsr_ros.runtime.worker import (DEFAULT_TIME_LIMIT_S, OK, Request, SUPERSEDED, SynthesisWorker,
                                    WorkerSpec)

#: The two modes (docs/switching.md): answered at the next checkpoint, or adopted when ready.
DETERMINISTIC, FREE = 'deterministic', 'free'
MODES = (DETERMINISTIC, FREE)
#: Library message events: a strategy adopted, a duplicate (its point still counts), no room
#: (the cap with nothing evictable), or the worker's failure kinds.
EVENTS = ('adopted', 'duplicate', 'full', 'failed', 'timeout', 'crashed', SUPERSEDED)


@dataclass(frozen=True)
class LibrarySettings:
    """How the runtime library runs: ``mode``, the certified-gap ``gap_threshold`` above
    which ρ_p is requested, the ``cap`` on strategies held (offline included), the worker's
    ``time_limit`` (s) per synthesis and its artificial ``delay_s`` (tests, benchmarks)."""

    mode: str = DETERMINISTIC
    gap_threshold: float = DEFAULT_GAP_THRESHOLD
    cap: int = DEFAULT_CAP
    time_limit: float = DEFAULT_TIME_LIMIT_S
    delay_s: float = 0.0

    def __post_init__(self):
        if self.mode not in MODES:
            raise ConfigError(f'library mode {self.mode!r} is not one of {", ".join(MODES)}')
        for name in ('gap_threshold', 'time_limit', 'delay_s'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < 0 or (name == 'time_limit' and v == 0):
                raise ConfigError(f'library {name} must be a finite number '
                                  f'{"> 0" if name == "time_limit" else ">= 0"}, got {v!r}')
        if isinstance(self.cap, bool) or not isinstance(self.cap, int) or self.cap < 1:
            raise ConfigError(f'library cap must be a positive integer, got {self.cap!r}')

    def as_dict(self) -> dict:
        """JSON-able (the start record carries it, so that replay runs the same library)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> 'LibrarySettings':
        """From a start record's ``library.settings``; ConfigError naming a bad field."""
        try:
            return cls(**{k: d[k] for k in ('mode', 'gap_threshold', 'cap', 'time_limit',
                                            'delay_s') if k in d})
        except TypeError as exc:
            raise ConfigError(f'library settings {d!r}: {exc}') from None


def held_input(method):
    """An input of the runtime: queued, not processed, while the library holds."""
    @functools.wraps(method)
    def wrapper(rt, *args, **kw):
        lib = rt._library
        if lib is not None and lib.holding:
            lib.queue.append((wrapper, args, kw))
            return Update()
        return method(rt, *args, **kw)
    return wrapper


class RuntimeLibrary:
    """The library of the runtime ``rt`` (see the module).  ``source``: where outcomes come
    from (default a :class:`~rsr_ros.runtime.worker.SynthesisWorker` for the domain's
    name and config path, started at once)."""

    def __init__(self, rt, settings: LibrarySettings, source=None):
        bundle, domain = rt.bundle, rt.domain
        if not bundle.get('assumption2', True) or 'epsilon' not in bundle \
                or 'vertex_optimum' not in bundle:
            raise UsageError('the strategy library needs a bundle with ℓ and ε (Assumption 2)')
        self._rt, self.settings = rt, settings
        self._strategies = list(rt._controller.strategies)
        self._winning = [bundle.winning(i) for i in range(len(self._strategies))]
        ids = [strategy_hash(s) for s in self._strategies]
        held = offline_held(bundle.C, bundle.P, ids,
                            [w[domain.round_start] for w in self._winning])
        self.set = StrategyLibrary(held, bundle.ell, float(bundle['epsilon']), settings.cap)
        self.worst: list = [None] * len(held)       # worst-case rows W(ρ, e_j) of learned ones
        #: every strategy ever held, evicted ones too: short id → (cost row, worst row or
        #: None for an offline one), so that records naming an id can be costed later
        self.rows = {short_id(h.id): (h.row.copy(), None) for h in held}
        self.source = source if source is not None else SynthesisWorker(
            WorkerSpec(domain.name, domain.config_path, settings.time_limit,
                       settings.delay_s), supersede=settings.mode == FREE)
        self.source.start()
        self._fingerprint = domain.fingerprint()
        self.open: dict = {}                # serial → Request not applied yet
        self._serial = 0
        self._failed: list = []             # points whose request failed (not retried)
        self._arrived: dict = {}            # serial → Outcome, to apply at a checkpoint
        self._considered = None
        self.holding = False
        self.resume = None                  # the held input's steps, run again on release
        self.queue: list = []               # inputs received while holding
        self.events: list = []              # library messages for the next Update
        self.warnings: list = []
        self.adopted_now: list = []         # short ids adopted at this checkpoint
        self.added = 0
        self.size_max = len(held)
        self.cpu_seconds = self.wall_seconds = 0.0
        self.last_adoption: str | None = None
        self.last_failure: str | None = None    # the latest outcome's failure, else None

    # -- state ---------------------------------------------------------------------------------
    def legal(self) -> bool:
        """θ's V is full: the next transition may switch (a legal switching point)."""
        sw = self._rt._controller.switcher
        return sw is not None and sw.state is not None and sw.state.visited == sw.tables.full

    def stats(self) -> dict:
        """What the comparison reports: strategies added, sizes, requests, synthesis time."""
        return {'strategies_added': self.added, 'library_size': len(self.set.held),
                'library_size_max': self.size_max, 'requests': self._serial,
                'failures': len(self._failed), 'synthesis_cpu_seconds': self.cpu_seconds,
                'synthesis_wall_seconds': self.wall_seconds}

    def status(self) -> dict:
        """For ``/diagnostics``: the size, the open requests, the last adoption, a hold."""
        return {'size': len(self.set.held), 'cap': self.settings.cap,
                'pending': [r.p for r in self.open.values()], 'holding': self.holding,
                'last_adoption': self.last_adoption, 'last_failure': self.last_failure,
                'mode': self.settings.mode}

    def certificate(self, p):
        """The certified interval at p (:meth:`StrategyLibrary.certificate`), or None."""
        return None if p is None else self.set.certificate(p)

    def record(self, kind: str, p, previous: int, active: int) -> dict:
        """A decision record's ``library`` entry: the strategies' stable ids (``from``/``to``
        index the set as it stands after this decision's adoptions), the ids adopted just
        before it, the set's size and the certificate at the p used."""
        ids = self.set.ids
        cert = self.certificate(p)
        d = {'from_id': short_id(ids[previous]), 'to_id': short_id(ids[active]),
             'adopted': list(self.adopted_now), 'size': len(ids),
             'certificate': None if cert is None else cert.as_dict()}
        self.adopted_now = []
        if kind == 'start':
            d['settings'] = self.settings.as_dict()
        return d

    # -- requests ------------------------------------------------------------------------------
    def _known(self) -> list:
        return [r.p for r in self.open.values()] + self._failed

    def _key(self, p) -> tuple:
        return (np.asarray(p, dtype=float).tobytes(), self.set.version, self._serial,
                len(self._failed))

    def settled(self, p) -> bool:
        """No request is open and ``p`` was considered with this library already: a step at
        a legal switching point applies nothing and requests nothing (the lock-step's free
        charges, :func:`rsr_ros.runtime.horizon.free_charges`)."""
        return not self.open and not self._arrived and self._considered == self._key(p)

    def consider(self, p) -> None:
        """At a legal switching point, request ρ_p when the library wants p."""
        if p is None or self._rt._controller.fixed or not self.legal():
            return
        key = self._key(p)
        if key == self._considered:
            return                  # the same p and library as last time: nothing new
        self._considered = key
        if self.set.wanted(p, self.settings.gap_threshold, self._known()):
            self._request([p], 'trigger')

    def forecast(self, points, labels=None) -> int:
        """Request the beliefs that can hold at the next round start (each as for
        :meth:`consider`, without waiting for the legal switching point); returns how many
        were requested.  UsageError for a point that is not a distribution over p's labels
        (``labels``: the points' order, default the runtime's)."""
        mine = list(self._rt.labels)
        labels = mine if labels is None else [str(x) for x in labels]
        if sorted(labels) != sorted(mine):
            raise UsageError(f'forecast labels {labels} do not match the rooms {mine}')
        order = [labels.index(r) for r in mine]
        wanted = []
        for k, q in enumerate(points):
            q = validate_distribution(q, len(mine), f'forecast[{k}]')[order]
            if self.set.wanted(q, self.settings.gap_threshold, self._known() + wanted):
                wanted.append(tuple(float(v) for v in q))
        self._request(wanted, 'forecast')
        return len(wanted)

    def _request(self, points, kind: str) -> None:
        reqs = []
        for p in points:
            reqs.append(Request(self._serial, tuple(float(v) for v in p), kind))
            self.open[self._serial] = reqs[-1]
            self._serial += 1
        if reqs:
            self.source.submit(reqs)

    # -- checkpoints ---------------------------------------------------------------------------
    def checkpoint(self) -> bool:
        """Before a step: at a legal switching point apply the outcomes delivered; False when
        deterministic and a request is unanswered (the runtime holds its inputs)."""
        if not self.open or self._rt._controller.fixed or not self.legal():
            return True
        seq = self._rt._records
        for o in self.source.collect(seq):
            self._arrived[o.serial] = o
        if self.settings.mode == DETERMINISTIC and any(s not in self._arrived for s in self.open):
            self.holding = True
            left = [s for s in self.open if s not in self._arrived]
            self._rt._waits.stop('strategy', f'#{left[0]}', (
                f'the strategy library: request #{left[0]} (p = '
                f'{_fmt(self.open[left[0]].p)}) is due at this switching point'))
            return False
        if self._arrived:
            self._apply(seq)
        return True

    def after_step(self) -> None:
        """After a step: the active strategy's recency, and a request if V is full."""
        rt = self._rt
        self.set.touch(rt.active, rt._records)
        self.consider(rt.current_p())
        if self.open and self.settings.mode == FREE:
            self.source.pump()

    def _apply(self, seq: int) -> None:
        """Apply the arrived outcomes at checkpoint ``seq``, in request order."""
        rt = self._rt
        active_id = self.set.ids[rt.active]
        changed = False
        for serial in sorted(self._arrived):
            o = self._arrived.pop(serial)
            req = self.open.pop(serial, None)
            if req is None:
                continue
            msg = {'event': o.status, 'request': serial, 'kind': req.kind, 'p': list(req.p),
                   'seq': seq, 'seconds': o.seconds, 'cpu_seconds': o.cpu_seconds}
            self.cpu_seconds += o.cpu_seconds
            self.wall_seconds += o.seconds
            self.last_failure = None
            if o.status != OK:
                msg['reason'] = o.reason
                if o.status != SUPERSEDED:
                    self.last_failure = f'request #{serial} {o.status}: {o.reason}'
                    self._failed.append(req.p)
                    self.warnings.append(f'strategy library: request #{serial} at p = '
                                         f'{_fmt(req.p)} {o.status}: {o.reason}; playing on '
                                         f'with the strategies held')
                self.events.append(msg)
                continue
            msg.update(o.message)
            if o.message.get('fingerprint') != self._fingerprint:
                msg.update(event='failed', reason='the worker synthesized for another game '
                                                  '(fingerprint differs)')
                self.last_failure = f'request #{serial} failed: {msg["reason"]}'
                self._failed.append(req.p)
                self.warnings.append(f'strategy library: request #{serial} {msg["reason"]}')
                self.events.append(msg)
                continue
            row = np.asarray(o.message['costs'], dtype=float)
            self.set.note(req.p, row)           # C*(p) = row·p is known now, kept or not
            dup = self.set.duplicate(row)
            if dup is not None:
                msg.update(event='duplicate', duplicate_of=short_id(self.set.ids[dup]))
                self.events.append(msg)
                continue
            before = self.set.ids
            held = Held(o.message['id'], np.asarray(req.p, dtype=float), row, False,
                        bool(o.winning[rt.domain.round_start]), serial, seq)
            try:
                _, evicted = self.set.add(held, self.set.index(active_id))
            except LibraryFull as exc:
                msg.update(event='full', reason=str(exc))
                self.events.append(msg)
                continue
            keep = [before.index(i) for i in self.set.ids[:-1]]
            self._strategies = [self._strategies[k] for k in keep] + [o.strategy]
            self._winning = [self._winning[k] for k in keep] + [o.winning]
            self.worst = [self.worst[k] for k in keep] + [o.message.get('worst')]
            self.rows[short_id(held.id)] = (row, o.message.get('worst'))
            msg.update(event='adopted', evicted=[short_id(i) for i in evicted])
            self.events.append(msg)
            self.adopted_now.append(short_id(held.id))
            self.last_adoption = f'{short_id(held.id)} at p = {_fmt(req.p)} (decision {seq})'
            self.added += 1
            self.size_max = max(self.size_max, len(self.set.held))
            changed = True
        if changed:
            sw = rt._controller.switcher.regrown(self._winning, self.set.C, self.set.chooser)
            rt._controller.regrow(self._strategies, sw, self.set.index(active_id))
            rt._goals.clear()               # memoised plans are keyed by strategy index

    # -- holding -------------------------------------------------------------------------------
    def _answered(self) -> bool:
        seq = self._rt._records
        for o in self.source.collect(seq):
            self._arrived[o.serial] = o
        return all(s in self._arrived for s in self.open)

    def poll(self) -> Update:
        """Non-blocking (a node's timer): while holding, release when the outcome is in."""
        if not self.holding:
            self.source.pump()
            return Update()
        return self._release() if self._answered() else Update()

    def wait(self, timeout: float | None = None) -> Update:
        """Blocking (the in-process engine): until the hold is released (the worker's time
        limit bounds it) or ``timeout`` s pass."""
        end = None if timeout is None else time.monotonic() + float(timeout)
        while self.holding:
            if self._answered():
                return self._release()
            left = None if end is None else end - time.monotonic()
            if left is not None and left <= 0:
                break
            got = self.source.wait(left)
            if not got and not self.source.pending:
                break                       # nothing more can come (a replay off its log)
            for o in got:
                self._arrived[o.serial] = o
        return Update()

    def _release(self) -> Update:
        """The hold ends: the held input's steps run again, then the queued inputs (until a
        new hold); one Update for all of it."""
        self.holding = False
        tail, self.resume = self.resume, None
        updates = [tail()] if tail is not None else []
        while self.queue and not self.holding:
            method, args, kw = self.queue.pop(0)
            updates.append(method(self._rt, *args, **kw))
        return merge(updates)

    def close(self) -> None:
        """End the worker process."""
        self.source.close()


def merge(updates) -> Update:
    """One Update for several: decisions and library messages in order, texts joined."""
    def join(name):
        return '; '.join(t for t in (getattr(u, name) for u in updates) if t) or None
    return Update(tuple(d for u in updates for d in u.decisions), join('rejected'),
                  join('notice'), join('warning'), tuple(m for u in updates for m in u.library))


def _fmt(p) -> str:
    return '[' + ', '.join(f'{v:.3f}' for v in p) + ']'
