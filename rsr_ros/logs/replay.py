"""Replay a closed-loop MCAP: re-run the mission runtime on the recorded inputs and check
that every recorded decision is reproduced exactly; or re-publish the log with its timing.

**Inputs** (what switcher_node consumes) are read in log order (= the recorder's receive
order): ``/odom`` → pose, ``/battery`` → percent, ``/human_observation`` → look, ``/belief`` →
p, each at its log time (sim time: the recorder runs with ``use_sim_time``).  The log is
streamed: each message is decoded, reduced to the few numbers replay and the report use
(:class:`RunLog`: a pose is (t, x, y) and its stamp) and dropped, so memory grows by
about a hundred bytes per input message, not by a decoded message object each.
**Decisions** are compared with ``/decision`` records (:func:`decision_record`, one JSON per
runtime decision, published by switcher_node) field by field — kind, g, e, a, g', the strategy
before/after, switched, the reason, the goal waypoint and the exact p used.  Logs without
``/decision`` are checked against the ``/goal`` and ``/active_strategy`` sequences instead.

Why log order reproduces the switcher's own order: a step depends on the inputs only through
*which* waypoint/level/observation satisfied it (not when), and on p; p changes only after a
"seen" (belief_node's end of round), while the step that p first affects leaves the found
room seconds of sim time later (docs/demo.md).  A divergence is therefore a real one: exit 1
naming the recorded message (topic, index, log time).
"""
from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import dataclass, field
import math

from rsr_ros.errors import UsageError
from rsr_ros.logs.reader import LogError, open_log
from rsr_ros.runtime import wire
from rsr_ros.runtime.wire import DECISION_TOPIC, INPUT_TOPICS, LEGACY_INPUT_TOPICS

#: Output topics checked when no /decision record exists.
OUTPUT_TOPICS = ('/goal_pose', '/active_strategy')
#: The goal topic of logs from before issue 11.
LEGACY_GOAL_TOPIC = '/goal'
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


def _secs(ns: int) -> float:
    return ns * 1e-9


#: The topics replay and its report read; only these are decoded (a demo log's /clock,
#: /markers and /map are more than half of its messages and none of its decisions).
REPLAY_TOPICS = frozenset({*INPUT_TOPICS, *LEGACY_INPUT_TOPICS.values(), DECISION_TOPIC,
                           *OUTPUT_TOPICS, LEGACY_GOAL_TOPIC, '/goal_room', '/human_truth'})


@dataclass
class RunLog:
    """What replay and the run report keep of a log, as compact tuples (no decoded
    message objects).

    ``inputs``: per input kind, the events the runtime is fed, ``(t, topic, index, kind,
    args)`` (``index`` among the topic's messages; observations and beliefs the switcher
    could not parse are left out, as it never fed them); ``keys``: per kind, the
    :func:`~rsr_ros.runtime.wire.message_key` of every message by index (what /decision
    records name); ``decisions``: ``(t, text)`` of ``/decision``; ``goals``: ``(t, (x, y))``
    of ``goal_topic``; ``active``: ``(t, ρ number)``; ``truths``: ``(t, room)``;
    ``beliefs``: ``(t, values)`` of every /belief message.
    """

    path: str
    inputs: dict = field(default_factory=lambda: {k: [] for k in INPUT_TOPICS.values()})
    keys: dict = field(default_factory=lambda: {k: [] for k in INPUT_TOPICS.values()})
    topics: dict = field(default_factory=dict)      # kind → the topic read for it
    decisions: list = field(default_factory=list)
    goal_topic: str = OUTPUT_TOPICS[0]
    goals: list = field(default_factory=list)
    active: list = field(default_factory=list)
    truths: list = field(default_factory=list)
    beliefs: list = field(default_factory=list)
    counts: Counter = field(default_factory=Counter)    # messages read per topic
    last: dict = field(default_factory=dict)            # topic → its last log time

    @property
    def end(self) -> float:
        """The latest of the topics' last log times (0 for an empty log)."""
        return max(self.last.values(), default=0.0)

    def series(self, kind: str) -> list:
        """``(t, *args)`` of every ``kind`` input (pose: t, x, y; battery: t, percent,
        stamp; observation: t, room, seen; belief: t, p)."""
        return [(ev[0], *ev[4]) for ev in self.inputs[kind]]


#: Input kind of each input topic, current names and LEGACY_INPUT_TOPICS alike.
_KIND_OF = {**INPUT_TOPICS, **{old: INPUT_TOPICS[new] for new, old in LEGACY_INPUT_TOPICS.items()}}
_CURRENT = {kind: topic for topic, kind in INPUT_TOPICS.items()}


def read_run(path: str) -> tuple[RunLog, object]:
    """Stream the messages replay reads (REPLAY_TOPICS) of a loop log into a
    :class:`RunLog`; returns it and the McapLog.  A message of another type than its
    topic's is a LogError; an undecodable one ends the reading (``log.problem``)."""
    log = open_log(path)
    run = RunLog(log.path)
    try:
        for m in log.decoded(REPLAY_TOPICS, installed_only=True):
            _take(run, m.topic, _secs(m.log_time_ns), m.message)
    except LogError:
        raise
    except Exception as exc:  # noqa: BLE001 - an undecodable message: report, keep the rest
        log.problem = log.problem or f'undecodable message ({exc})'
    log.check_readable()
    if OUTPUT_TOPICS[0] not in run.counts and LEGACY_GOAL_TOPIC in run.counts:
        run.goal_topic = LEGACY_GOAL_TOPIC
    return run, log


def _take(run: RunLog, topic: str, t: float, msg) -> None:
    """Keep what replay and the report need of one decoded message."""
    index = run.counts[topic]
    run.counts[topic] += 1
    run.last[topic] = t
    kind = _KIND_OF.get(topic)
    if kind is not None:
        if run.topics.get(kind, topic) != topic:
            if topic != _CURRENT[kind]:
                return          # the log has the current topic: its legacy one is not read
            run.inputs[kind].clear()        # the current topic after legacy messages
            run.keys[kind].clear()
        run.topics[kind] = topic
        run.keys[kind].append(_field(lambda m: wire.message_key(kind, m, index + 1), msg,
                                     topic, index, t))
        args = _input_args(kind, msg, topic, index, t)
        if args is not None:
            run.inputs[kind].append((t, topic, index, kind, args))
        if kind == 'belief':
            run.beliefs.append((t, tuple(_field(wire.belief_values, msg, topic, index, t))))
    elif topic == DECISION_TOPIC:
        run.decisions.append((t, _field(lambda m: m.data, msg, topic, index, t)))
    elif topic in (OUTPUT_TOPICS[0], LEGACY_GOAL_TOPIC):
        if topic == OUTPUT_TOPICS[0] and index == 0:
            run.goals.clear()       # a log with both: the current one is compared
        if topic == OUTPUT_TOPICS[0] or OUTPUT_TOPICS[0] not in run.counts:
            run.goals.append((t, _field(lambda m: (m.pose.position.x, m.pose.position.y),
                                        msg, topic, index, t)))
    elif topic == '/active_strategy':
        run.active.append((t, _field(lambda m: int(m.data), msg, topic, index, t)))
    elif topic == '/human_truth':
        run.truths.append((t, str(msg.data)))


def _input_args(kind: str, msg, topic: str, index: int, t: float):
    """The runtime's ``feed`` arguments of an input message; None for an observation or
    belief the switcher rejects before the runtime sees it."""
    if kind == 'pose':
        return _field(wire.pose_xy, msg, topic, index, t)
    if kind == 'battery':           # with its stamp, as switcher_node feeds it
        return (_field(wire.battery_percent, msg, topic, index, t),
                _field(wire.battery_stamp, msg, topic, index, t))
    try:
        if kind == 'observation':
            return wire.parse_observation(_field(lambda m: m.data, msg, topic, index, t))
        return (_field(wire.decode_belief, msg, topic, index, t),)
    except wire.BeliefError:
        return None


def input_events(run: RunLog) -> list:
    """The runtime inputs of a log, in log order: (t, topic, index, kind, args)."""
    events = [ev for kind in INPUT_TOPICS.values() for ev in run.inputs[kind]]
    events.sort(key=lambda e: (e[0], _order(e[1]), e[2]))
    return events


def _field(read, msg, topic: str, index: int, t: float):
    """``read(msg)``; a message of another type than the topic's is a bad log (LogError)."""
    try:
        return read(msg)
    except (AttributeError, TypeError, ValueError) as exc:
        raise LogError(f'{topic} message #{index} at t = {t:.3f} s: not the message type '
                       f'replay reads there ({exc})') from None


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
    by_kind: dict = {}
    for ev in events:
        by_kind.setdefault(ev[3], []).append(ev)

    def key(ev):
        if keys is None:            # keys are counts when only the events are known
            return ev[2] + 1
        return keys[ev[3]][ev[2]]

    pos = dict.fromkeys(by_kind, 0)
    out = []
    for rec in sorted(records, key=lambda r: r.get('seq', 0)):
        batch, last = [], None
        for kind, evs in by_kind.items():
            want = rec['consumed'].get(kind)
            if want in (None, 0):
                continue
            match = [j for j in range(pos[kind], len(evs)) if key(evs[j]) == want]
            if not match and kind in STAMPED_KINDS:
                # the recorder missed that reading of a fast stream: the ones logged
                # before it (stamps rise) were consumed before the decision all the same
                match = [j for j in range(pos[kind], len(evs)) if key(evs[j]) < want][-1:]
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


def _order(topic: str) -> int:
    # messages with the same log time: keep the recorder's file order per topic, and take
    # the topics in sim_node's publishing order (observation before odom/battery), then belief
    return {'/human_observation': 0, '/amcl_pose': 1, '/odom': 1, '/battery_state': 2,
            '/battery': 2, '/belief': 3}[topic]


#: The domain of a log whose start record names none (older logs): switcher_node's default.
DEFAULT_DOMAIN = 'service_robot'


def runtime_for(records: list, **kw):
    """A fresh MissionRuntime of the domain the log's first start record names (its packaged
    config and default bundle, as ``rsr demo`` and switcher_node load them)."""
    from rsr_ros import domains
    from rsr_ros.bundle import format as bundles
    from rsr_ros.runtime.mission import MissionRuntime
    name = next((r.get('domain') for r in records if r.get('kind') == 'start'), None)
    if name is not None and not isinstance(name, str):
        raise LogError(f'the start record names domain {name!r}, not a domain name')
    domain = domains.get(name or DEFAULT_DOMAIN)
    return MissionRuntime(bundles.load(bundles.default_path(domain.name)), domain, **kw)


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
        runtime = runtime_for(records, **runtime_kw)
    res = ReplayResult(log.path, 'decision' if run.decisions else 'outputs', run=run,
                       runtime=runtime)
    first = {}                      # seq → the first record of it, for the early stop
    for index, rec in enumerate(records):
        seq = rec.get('seq', index)
        if isinstance(seq, int):
            first.setdefault(seq, rec)
    produced = [runtime.start.as_dict()]
    diverged = not _same_decision(first.get(0), produced[0])
    events = consumption_order(input_events(run), records, run.keys) if not diverged else []
    for t, topic, index, kind, args in events:
        update = runtime.feed(kind, t, *args)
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
    except wire.BeliefError as exc:
        raise LogError(f'{path}: {DECISION_TOPIC} message #{index} at t = {t:.3f} s: '
                       f'{exc}') from None


def _same_decision(rec: dict | None, mine: dict) -> bool:
    """The produced decision ``mine`` is the recorded ``rec`` (True when none recorded)."""
    if rec is None:
        return True
    return all(rec.get(name) == mine.get(name) for name in EXACT_FIELDS) and \
        (rec.get('goal') or {}).get('node') == mine['goal']['node']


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
    """/goal and /active_strategy against the replayed decisions' goal / active strategy.

    Without /decision records the recorded sequence of values must equal the replay's
    sequence of changes (a prefix, when the run was cut).  With them — already compared
    field by field, goal and strategy included — these latched depth-1 topics are only
    checked to hold replayed values in replayed order: a recorder that subscribed during
    start-up does not see the values superseded before it joined.
    """
    goals = _changes([(d['goal']['x'], d['goal']['y']) for d in produced])
    active = _changes([d['active'] + ACTIVE_BASE for d in produced])
    checks = ((run.goal_topic, run.goals, goals, lambda a, b: math.dist(a, b) <= GOAL_TOL),
              ('/active_strategy', run.active, active, lambda a, b: a == b))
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


@dataclass
class PlayItem:
    """One message to re-publish: when (s after the first), topic, type, QoS, CDR bytes."""

    delay: float
    topic: str
    type_name: str
    qos: list
    data: bytes
    log_time_ns: int = 0


def add_play_args(parser: argparse.ArgumentParser) -> None:
    """The playback options of ``player_node`` and ``rsr replay --publish`` (ros2 bag play's)."""
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor (default %(default)s)')
    parser.add_argument('--loop', action='store_true', help='play again from the start, '
                        'until interrupted')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='play only these topics (default: all)')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='start S seconds after the first message')
    parser.add_argument('--delay', type=float, default=0.0, metavar='S',
                        help='sleep S seconds before playing (after the subscriber wait)')
    parser.add_argument('--clock', type=float, nargs='?', const=DEFAULT_CLOCK_HZ, default=None,
                        metavar='HZ', help='publish /clock at HZ (default '
                        f'{DEFAULT_CLOCK_HZ:g}) with the log time; the recorded /clock is '
                        'not played')
    parser.add_argument('--wait-for-subscribers', type=float, default=DEFAULT_WAIT_S,
                        metavar='S', help='wait up to S s until every topic has a matched '
                        'subscriber before publishing (default %(default)s; 0: no wait)')


#: rosbag2's default --clock frequency (Hz).
DEFAULT_CLOCK_HZ = 40.0
#: How long playback waits for every topic to have a matched subscriber, seconds.
DEFAULT_WAIT_S = 5.0


def check_play_args(args) -> None:
    """Reject playback options that make no sense (UsageError names the option)."""
    def finite(name, value, low, strict):
        if not (math.isfinite(value) and (value > low if strict else value >= low)):
            raise UsageError(f'--{name} must be a finite number {">" if strict else ">="} '
                             f'{low:g}, got {value!r}')
    finite('rate', args.rate, 0.0, True)
    finite('start-offset', args.start_offset, 0.0, False)
    finite('delay', args.delay, 0.0, False)
    finite('wait-for-subscribers', args.wait_for_subscribers, 0.0, False)
    if args.clock is not None:
        finite('clock', args.clock, 0.0, True)


def iter_schedule(log, rate: float = 1.0, topics=None, start_offset: float = 0.0,
                  qos: dict | None = None):
    """The messages of ``log`` with their re-publishing delays, streamed (bounded memory).

    Delay = (log time - first log time - ``start_offset``) / ``rate``; earlier messages are
    skipped.  ``qos``: {topic: offered profiles} (default: :meth:`McapLog.topics`).
    """
    if not (rate > 0 and math.isfinite(rate)):
        raise UsageError(f'--rate must be a finite number > 0, got {rate!r}')
    qos = {t: q for t, (_, q) in log.topics().items()} if qos is None else qos
    t0 = None
    for m in log.messages(topics):
        t0 = m.log_time_ns if t0 is None else t0
        offset = (m.log_time_ns - t0) * 1e-9 - start_offset
        if offset < 0:
            continue
        yield PlayItem(offset / rate, m.topic, m.schema, qos.get(m.topic, []), m.data,
                       m.log_time_ns)


def play_schedule(path: str, rate: float = 1.0, topics=None) -> tuple[list, object]:
    """The messages of a log with their re-publishing delays (log time / rate), and the log
    (``recovered``/``problem`` say whether it was cut).  No rclpy here: the node publishes."""
    log = open_log(path)
    return list(iter_schedule(log, rate, topics)), log
