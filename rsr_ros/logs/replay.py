"""Replay a closed-loop MCAP: re-run the mission runtime on the recorded inputs and check
that every recorded decision is reproduced exactly (re-publishing a log with its timing is
:mod:`rsr_ros.logs.playback`).

**Inputs** (what switcher_node consumes) are read in log order (= the recorder's receive
order): ``/amcl_pose`` → pose, ``/battery_state`` → percent, ``/human_observation`` → look,
``/belief`` → p (older logs: ``/odom`` and ``/battery``), each at its log time (sim time:
the recorder runs with ``use_sim_time``).  The log is streamed into a
:class:`~rsr_ros.logs.runlog.RunLog` of compact tuples.  **Decisions** are compared with
``/decision`` records (:func:`rsr_ros.runtime.wire.decision_record`, one JSON per runtime
decision, published by switcher_node) field by field — kind, g, e, a, g', the strategy
before/after, switched, the reason, the goal waypoint and the exact p used (with the strategy
library also its ids, adoptions and certificate: :mod:`~rsr_ros.logs.replay_library`, which
hands the runtime the logged strategies, re-checked, instead of a worker).  Logs without
``/decision`` are checked against the ``/goal_pose`` (older logs: ``/goal``) and
``/active_strategy`` sequences instead.

Why log order reproduces the switcher's own order: a step depends on the inputs only through
*which* waypoint/level/observation satisfied it (not when), and on p; p changes only after a
"seen" (belief_node's end of round), while the step that p first affects leaves the found
room seconds of sim time later (docs/demo.md).  A divergence is therefore a real one: exit 1
naming the recorded message (topic, index, log time).
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass, field
import math

import numpy as np

from rsr_ros.logs import replay_library
from rsr_ros.logs.reader import LogError
from rsr_ros.logs.runlog import input_events, OUTPUT_TOPICS, read_run, retimed, RunLog
from rsr_ros.runtime import wire
from rsr_ros.runtime.library import merge
from rsr_ros.runtime.wire import DECISION_TOPIC, INPUT_KINDS

#: /active_strategy carries the paper's 1-based strategy number ρ_i.
ACTIVE_BASE = 1
#: Goal positions are compared to this many metres (the runtime publishes waypoint
#: coordinates, float64 end to end: equal in practice to the last bit).
GOAL_TOL = 1e-9
#: Fields of a decision record that must be reproduced exactly.
EXACT_FIELDS = ('kind', 'g', 'e', 'a', 'g_next', 'previous', 'active', 'switched', 'reason',
                'p')


@dataclass
class Divergence:
    """The first recorded message the replay does not reproduce."""

    topic: str
    index: int              # 0-based index among that topic's messages
    log_time: float         # s
    field: str
    recorded: object
    replayed: object

    def __str__(self) -> str:
        return (f'{self.topic} message #{self.index} at t = {self.log_time:.3f} s: {self.field} '
                f'recorded {self.recorded!r}, replayed {self.replayed!r}')


@dataclass
class ReplayResult:
    """What a replay found; ``ok`` when nothing diverged."""

    path: str
    mode: str                       # 'decision' or 'outputs'
    inputs: int = 0
    decisions: list = field(default_factory=list)   # replayed Decision.as_dict()
    checked: int = 0                # recorded messages compared
    divergence: Divergence | None = None
    rejected: list = field(default_factory=list)    # (topic, index, reason)
    recovered: bool = False
    problem: str | None = None      # why reading stopped early (truncated/corrupt)
    stopped_at: int | None = None
    run: 'RunLog | None' = None     # what was read of the log
    runtime: object = None          # the MissionRuntime that was replayed

    @property
    def ok(self) -> bool:
        return self.divergence is None


#: Input kinds keyed by header stamp (``wire.message_key``): their keys rise in a log.
STAMPED_KINDS = ('pose', 'battery')
#: A belief reaches the recorder and the switcher at slightly different simulated times;
#: the one a decision used is the latest with its values logged up to this much after it.
BELIEF_SLACK_S = 0.5


def consumption_order(events: list, records, keys: dict | None = None) -> list:
    """The input events in the order the switcher consumed them.

    Each /decision record of a node says which message of each input kind it had seen
    last (``consumed``: :func:`message_key`) and which kind it was handling
    (``trigger``).  Before the record the events up to those messages are fed, the
    trigger's message last; inputs that made no decision only update the runtime's latest
    values, so their order among each other is immaterial.  Without the keys (in-process
    logs) this is the log order.

    ``records``: the parsed /decision records (None for one that is not a record: then
    the log order); ``keys``: {kind: the message key of each message index}
    (:attr:`RunLog.keys`); without them a message's key is its count.
    """
    records = list(records)
    if any(rec is None or 'consumed' not in rec for rec in records):
        return events
    named = {kind for rec in records for kind in rec['consumed']}
    loose = [ev for ev in events if ev[3] not in INPUT_KINDS and ev[3] not in named]
    if loose:       # a kind no record names (a library forecast): at its log time
        apart = {id(ev) for ev in loose}
        ordered = consumption_order([ev for ev in events if id(ev) not in apart], records, keys)
        return _merged(ordered, loose)
    by_kind: dict = {}
    for ev in events:
        by_kind.setdefault(ev[3], []).append(ev)
    found = {kind: _Keyed(evs, keys) for kind, evs in by_kind.items()}
    pos = dict.fromkeys(by_kind, 0)
    out = []
    for rec in sorted(records, key=lambda r: r.get('seq', 0)):
        batch, last = [], None
        for kind, evs in by_kind.items():
            want = rec['consumed'].get(kind)
            if want in (None, 0):
                continue
            match = found[kind].equal(want, pos[kind])
            if not match and kind in STAMPED_KINDS:
                # the recorder missed that reading of a fast stream: the ones logged
                # before it (stamps rise) were consumed before the decision all the same
                match = found[kind].last_below(want, pos[kind])
            if not match:
                continue            # not in the log (yet): the comparison will tell
            j = match[0]
            if kind == 'belief' and len(match) > 1:     # keyed by values (older logs): equal
                # values repeat (periodic republish); the latest
                before = [m for m in match if evs[m][0] <= rec.get('stamp', 0.0) + BELIEF_SLACK_S]
                j = before[-1] if before else j
            batch += evs[pos[kind]:j + 1]
            pos[kind] = j + 1
            if kind == rec.get('trigger'):
                last = evs[j]
        batch.sort(key=lambda e: (e is last, e[0]))
        out += batch
    tail = [ev for kind, evs in by_kind.items() for ev in evs[pos[kind]:]]
    return out + sorted(tail, key=lambda e: e[0])      # what came after the last decision


def _hashable(key):
    """A message key as a dict key with the same equality (belief values are lists)."""
    return tuple(_hashable(k) for k in key) if isinstance(key, (list, tuple)) else key


class _Keyed:
    """The message keys of one kind's events, indexed so that each decision record finds its
    messages in O(log n) instead of a scan of the rest of the log (a 30-round log has 10⁵
    readings and 10³ records: the scans took minutes).  A key is the message key
    (:attr:`RunLog.keys`) or, without them, the event's count."""

    def __init__(self, evs: list, keys: dict | None):
        self.keys = [ev[2] + 1 if keys is None else keys[ev[3]][ev[2]] for ev in evs]
        self.at: dict = {}
        for j, k in enumerate(self.keys):
            self.at.setdefault(_hashable(k), []).append(j)
        self.numbers = None         # the keys as int64 when all are integers (stamps, counts)
        if self.keys and all(type(k) is int for k in self.keys):
            self.numbers = np.array(self.keys, dtype=np.int64)

    def equal(self, want, lo: int) -> list:
        """The indices ≥ ``lo`` whose key equals ``want``, ascending."""
        try:
            at = self.at.get(_hashable(want), ())
        except TypeError:           # an unhashable key in a record: no message has it
            return []
        return list(at[bisect.bisect_left(at, lo):])

    def last_below(self, want, lo: int) -> list:
        """[the last index ≥ ``lo`` whose key is below ``want``], or []."""
        if self.numbers is not None and type(want) is int and \
                np.iinfo(np.int64).min <= want <= np.iinfo(np.int64).max:
            below = np.flatnonzero(self.numbers[lo:] < want)
            return [lo + int(below[-1])] if below.size else []
        return [j for j in range(lo, len(self.keys)) if self.keys[j] < want][-1:]


def _merged(ordered: list, loose: list) -> list:
    """``loose`` events (by log time) inserted into ``ordered`` before the first later one."""
    out, k = [], 0
    for ev in ordered:
        while k < len(loose) and loose[k][0] < ev[0]:
            out.append(loose[k])
            k += 1
        out.append(ev)
    return out + loose[k:]


#: The domain of a log whose start record names none (older logs): switcher_node's default.
DEFAULT_DOMAIN = 'service_robot'
#: What a start record says made the log: (field, what it is), beside ``domain``.
MADE_BY = (('fingerprint', 'game'), ('bundle_sha256', 'bundle'))


def library_kw(records: list, run: RunLog | None, domain) -> dict:
    """The MissionRuntime arguments that replay a log's strategy library: its settings and
    a :class:`~rsr_ros.runtime.worker.ReplaySource` of its re-checked outcomes ({} for a
    log without the library)."""
    settings = replay_library.settings(records)
    if settings is None:
        return {}
    return {'library': settings, 'library_source': replay_library.source(domain, run)}


def runtime_for(records: list, run: RunLog | None = None, domain=None, bundle=None,
                config: str | None = None, **kw):
    """A fresh MissionRuntime of what the log's first start record says made it: its domain
    (the packaged config and default bundle, as ``rsr demo`` and switcher_node load them),
    refused (LogError, one line naming both) when the record names a domain without a
    mission runtime, or the local bundle is missing or is not the one the log was made with
    (game fingerprint, content digest; older logs name neither: not compared); with the
    log's strategy library (``library_kw``) when ``run`` is given.  ``domain`` / ``bundle``
    replace the packaged ones (the bundle is compared with the log all the same); ``config``
    builds the log's domain from another config file."""
    from rsr_ros import domains
    from rsr_ros.bundle import format as bundles
    from rsr_ros.errors import BundleError
    from rsr_ros.runtime.mission import MissionRuntime, RUNTIME_DOMAINS
    start = next((r for r in records if r.get('kind') == 'start'), {})
    name = start.get('domain', DEFAULT_DOMAIN)
    made = {key: start.get(key) for key, _ in MADE_BY}
    if not isinstance(name, str) or not all(v is None or isinstance(v, str)
                                            for v in made.values()):
        raise LogError(f'the start record names domain {name!r}, fingerprint '
                       f'{made["fingerprint"]!r}, bundle {made["bundle_sha256"]!r}: not names')
    if name not in RUNTIME_DOMAINS:
        what = 'no mission runtime' if name in domains.REGISTRY else 'not a domain here'
        raise LogError(f'the log was made by domain {name!r} ({what}); rsr replay replays the '
                       f'mission runtime of {", ".join(RUNTIME_DOMAINS)}')
    path = bundles.default_path(name) if bundle is None else 'bundle given'
    logged = ', '.join(f'{what} {made[key][:12]}' for key, what in MADE_BY if made[key])
    if bundle is None:
        try:
            bundle = bundles.load(path)
        except BundleError as exc:
            raise LogError(f'the log was made by {name}{f" ({logged})" if logged else ""}, '
                           f'but its bundle is not available here: {exc}') from None
    local = {'fingerprint': bundle['game'].get('fingerprint'),
             'bundle_sha256': bundles.content_digest(bundle)}
    if any(made[key] is not None and made[key] != local[key] for key, _ in MADE_BY):
        here = ', '.join(f'{what} {str(local[key])[:12]}' for key, what in MADE_BY)
        raise LogError(f'the log was made by {name} ({logged}), the local {path} is another '
                       f'({here}): replay needs the bundle the switcher ran')
    domain = domain or domains.get(name, config)
    if run is not None:
        kw = {**library_kw(records, run, domain), **kw}
    try:
        return MissionRuntime(bundle, domain, **kw)
    except BundleError as exc:
        raise BundleError(f'{path}: {exc}') from None


def replay(path: str, runtime=None, **runtime_kw) -> ReplayResult:
    """Re-run ``runtime`` (default: a fresh MissionRuntime of the log's domain, ``runtime_for``
    with ``runtime_kw``) on the log's inputs and compare with its recorded decisions.

    With /decision records the replay stops at the first produced decision that differs
    from the record of its ``seq`` (a runtime off the recorded path would go on producing
    decisions for every further input); the comparison then names the first divergent
    record in log order, as for a complete replay when the records are in ``seq`` order.
    """
    run, log = read_run(path)       # a bad file fails before the bundle is loaded
    records = [_record(log.path, index, t, text) for index, (t, text) in
               enumerate(run.decisions)]
    if runtime is None:
        try:
            runtime = runtime_for(records, run, **runtime_kw)
        except LogError as exc:
            raise LogError(f'{log.path}: {exc}') from None
    res = ReplayResult(log.path, 'decision' if run.decisions else 'outputs', run=run,
                       runtime=runtime)
    first = {}                      # seq → the first record of it, for the early stop
    for index, rec in enumerate(records):
        seq = rec.get('seq', index)
        if isinstance(seq, int):
            first.setdefault(seq, rec)
    produced = [runtime.start.as_dict()]
    diverged = not _same_decision(first.get(0), produced[0])
    stamped = (first.get(0) or {}).get('clock') == wire.INPUT_CLOCK   # lock-step
    events = consumption_order(input_events(run, stamped), records, run.keys) \
        if not diverged else []
    if stamped:
        events = retimed(events, run)       # the switcher's clock was the inputs' stamps
    for t, topic, index, kind, args in events:
        update = runtime.feed(kind, t, *args)
        if getattr(runtime, 'holding', False):      # the log's outcome, handed out now
            update = merge([update, runtime.wait_library()])
        res.inputs += 1
        if update.rejected:
            res.rejected.append((topic, index, update.rejected))
        for d in update.decisions:
            produced.append(d.as_dict())
            if not _same_decision(first.get(len(produced) - 1), produced[-1]):
                diverged = True
        if diverged:
            break
    res.decisions = produced
    res.recovered, res.problem, res.stopped_at = log.recovered, log.problem, log.stopped_at
    if res.mode == 'decision':
        _compare_decisions(res, list(zip((t for t, _ in run.decisions), records)), produced)
    else:
        _compare_outputs(res, run, produced, runtime)
    return res


def _record(path: str, index: int, t: float, text: str) -> dict:
    """A /decision record; one that is not a record is a bad file, not a divergence."""
    try:
        return wire.parse_decision_record(text)
    except wire.WireError as exc:
        raise LogError(f'{path}: {DECISION_TOPIC} message #{index} at t = {t:.3f} s: '
                       f'{exc}') from None


def _same_decision(rec: dict | None, mine: dict) -> bool:
    """The produced decision ``mine`` is the recorded ``rec`` (True when none recorded)."""
    if rec is None:
        return True
    return all(rec.get(name) == mine.get(name) for name in EXACT_FIELDS) and \
        (rec.get('goal') or {}).get('node') == mine['goal']['node'] and \
        replay_library.differs(rec, mine) is None


def _compare_decisions(res: ReplayResult, recorded: list, produced: list) -> None:
    """``recorded``: (t, parsed record) in log order."""
    # the runtime's own start record before any input is decision #0 in both
    for index, (t, rec) in enumerate(recorded):
        seq = rec.get('seq', index)
        if not isinstance(seq, int) or not 0 <= seq < len(produced):
            res.divergence = Divergence(DECISION_TOPIC, index, t, 'seq', seq,
                                        f'{len(produced)} decisions')
            return
        mine = produced[seq]
        for name in EXACT_FIELDS:
            if rec.get(name) != mine.get(name):
                res.divergence = Divergence(DECISION_TOPIC, index, t, name, rec.get(name),
                                            mine.get(name))
                return
        if (rec.get('goal') or {}).get('node') != mine['goal']['node']:
            res.divergence = Divergence(DECISION_TOPIC, index, t, 'goal',
                                        (rec.get('goal') or {}).get('name'),
                                        mine['goal']['name'])
            return
        library = replay_library.differs(rec, mine)
        if library is not None:
            res.divergence = Divergence(DECISION_TOPIC, index, t, *library)
            return
        res.checked += 1
    _compare_outputs(res, res.run, produced, None, decisions_checked=True)


def _changes(values: list) -> list:
    """The values where the sequence changes."""
    out = []
    for v in values:
        if not out or out[-1] != v:
            out.append(v)
    return out


def _compare_outputs(res: ReplayResult, run: RunLog, produced: list, runtime,
                     decisions_checked: bool = False) -> None:
    """The goal and /active_strategy against the replayed decisions' goal / active strategy.

    Without /decision records the recorded sequence of values must equal the replay's
    sequence of changes (a prefix, when the run was cut).  With them — already compared
    field by field, goal and strategy included — these latched depth-1 topics are only
    checked to hold replayed values in replayed order: a recorder that subscribed during
    start-up does not see the values superseded before it joined.
    """
    goals = _changes([(d['goal']['x'], d['goal']['y']) for d in produced])
    active = _changes([d['active'] + ACTIVE_BASE for d in produced])
    checks = ((run.goal_topic, run.goals, goals, lambda a, b: math.dist(a, b) <= GOAL_TOL),
              (OUTPUT_TOPICS[1], run.active, active, lambda a, b: a == b))
    for topic, recorded, want, same in checks:
        k = -1
        for index, (t, v) in enumerate(recorded):
            if k >= 0 and same(v, want[k]):
                continue                 # latched topics may be re-sent
            k += 1
            if decisions_checked:        # values the recorder never saw may be skipped
                while k < len(want) and not same(v, want[k]):
                    k += 1
            if k >= len(want) or not same(v, want[k]):
                res.divergence = Divergence(topic, index, t, 'data', v,
                                            want[k] if k < len(want) else 'no further change')
                return
            res.checked += 1
