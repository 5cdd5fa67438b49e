"""Replay a closed-loop MCAP: re-run the mission runtime on the recorded inputs and check
that every recorded decision is reproduced exactly; or re-publish the log with its timing.

**Inputs** (what switcher_node consumes) are read in log order (= the recorder's receive
order): ``/odom`` → pose, ``/battery`` → percent, ``/human_observation`` → look, ``/belief`` →
p, each at its log time (sim time: the recorder runs with ``use_sim_time``).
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
    messages: dict = field(default_factory=dict)    # topic → list of (t, decoded)

    @property
    def ok(self) -> bool:
        return self.divergence is None


def _secs(ns: int) -> float:
    return ns * 1e-9


#: The topics replay and its report read; only these are decoded (a demo log's /clock,
#: /markers and /map are more than half of its messages and none of its decisions).
REPLAY_TOPICS = frozenset({*INPUT_TOPICS, *LEGACY_INPUT_TOPICS.values(), DECISION_TOPIC,
                           *OUTPUT_TOPICS, LEGACY_GOAL_TOPIC, '/goal_room', '/human_truth'})


def read_run(path: str, topics=REPLAY_TOPICS) -> tuple[dict, object]:
    """Decode the messages of ``topics`` (None: all) of a loop log: ({topic: [(t, msg)]},
    the McapLog)."""
    log = open_log(path)
    messages: dict = {}
    try:
        for m in log.decoded(topics, installed_only=True):
            messages.setdefault(m.topic, []).append((_secs(m.log_time_ns), m.message))
    except LogError:
        raise
    except Exception as exc:  # noqa: BLE001 - an undecodable message: report, keep the rest
        log.problem = log.problem or f'undecodable message ({exc})'
    log.check_readable()
    return messages, log


def input_events(messages: dict) -> list:
    """The runtime inputs of a log, in log order: (t, topic, index, kind, args)."""
    events = []
    for topic, kind in INPUT_TOPICS.items():
        topic = wire.log_topic(messages, topic)     # older logs: /odom, /battery
        for index, (t, msg) in enumerate(messages.get(topic, ())):
            if kind == 'pose':
                args = _field(wire.pose_xy, msg, topic, index, t)
            elif kind == 'battery':     # with its stamp, as switcher_node feeds it
                args = (_field(wire.battery_percent, msg, topic, index, t),
                        _field(wire.battery_stamp, msg, topic, index, t))
            elif kind == 'observation':
                try:
                    args = wire.parse_observation(
                        _field(lambda m: m.data, msg, topic, index, t))
                except wire.BeliefError:
                    continue        # the switcher ignored it before the runtime saw it
            else:
                try:
                    args = (_field(wire.decode_belief, msg, topic, index, t),)
                except wire.BeliefError:
                    continue        # likewise: never reached the runtime
            events.append((t, _order(topic), index, topic, kind, args))
    events.sort(key=lambda e: e[:3])
    return [(t, topic, index, kind, args) for t, _, index, topic, kind, args in events]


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


def consumption_order(events: list, decisions, messages: dict | None = None) -> list:
    """The input events in the order the switcher consumed them.

    Each /decision record of a node says which message of each input kind it had seen
    last (``consumed``: :func:`message_key`) and which kind it was handling
    (``trigger``).  Before the record the events up to those messages are fed, the
    trigger's message last; inputs that made no decision only update the runtime's latest
    values, so their order among each other is immaterial.  Without the keys (in-process
    logs) this is the log order.
    """
    records = []
    for _, msg in decisions:
        try:
            rec = wire.parse_decision_record(msg.data)
        except wire.BeliefError:
            return events
        if 'consumed' not in rec:
            return events
        records.append(rec)
    topic_of = {kind: wire.log_topic(messages or {}, topic)
                for topic, kind in INPUT_TOPICS.items()}
    by_kind: dict = {}
    for ev in events:
        by_kind.setdefault(ev[3], []).append(ev)

    def key(ev):
        if messages is None:        # keys are counts when only the events are known
            return ev[2] + 1
        return wire.message_key(ev[3], messages[topic_of[ev[3]]][ev[2]][1], ev[2] + 1)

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


def replay(path: str, runtime=None) -> ReplayResult:
    """Re-run ``runtime`` (default: a fresh MissionRuntime from the packaged domain and
    bundle) on the log's inputs and compare with its recorded decisions."""
    messages, log = read_run(path)       # a bad file fails before the bundle is loaded
    if runtime is None:
        from rsr_ros.runtime.mission import MissionRuntime
        runtime = MissionRuntime.from_files()
    res = ReplayResult(log.path, 'decision' if DECISION_TOPIC in messages else 'outputs',
                       messages=messages)
    produced = [runtime.start.as_dict()]
    events = consumption_order(input_events(messages), messages.get(DECISION_TOPIC, ()),
                               messages)
    for t, topic, index, kind, args in events:
        update = runtime.feed(kind, t, *args)
        res.inputs += 1
        if update.rejected:
            res.rejected.append((topic, index, update.rejected))
        produced += [d.as_dict() for d in update.decisions]
    res.decisions = produced
    res.recovered, res.problem, res.stopped_at = log.recovered, log.problem, log.stopped_at
    if res.mode == 'decision':
        _compare_decisions(res, messages[DECISION_TOPIC], produced)
    else:
        _compare_outputs(res, messages, produced, runtime)
    return res


def _compare_decisions(res: ReplayResult, recorded: list, produced: list) -> None:
    # the runtime's own start record before any input is decision #0 in both
    by_seq = {}
    for index, (t, msg) in enumerate(recorded):
        try:
            rec = wire.parse_decision_record(msg.data)
        except wire.BeliefError as exc:     # not a record at all: a bad file, not a divergence
            raise LogError(f'{res.path}: {DECISION_TOPIC} message #{index} at t = {t:.3f} s: '
                           f'{exc}') from None
        by_seq[index] = (t, rec)
    for index, (t, rec) in by_seq.items():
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
    _compare_outputs(res, res.messages, produced, None, decisions_checked=True)


def _changes(values: list) -> list:
    """The values where the sequence changes."""
    out = []
    for v in values:
        if not out or out[-1] != v:
            out.append(v)
    return out


def _compare_outputs(res: ReplayResult, messages: dict, produced: list, runtime,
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
    goal_topic = OUTPUT_TOPICS[0] if OUTPUT_TOPICS[0] in messages else LEGACY_GOAL_TOPIC
    checks = ((goal_topic, goals, lambda m: (m.pose.position.x, m.pose.position.y),
               lambda a, b: math.dist(a, b) <= GOAL_TOL),
              ('/active_strategy', active, lambda m: int(m.data), lambda a, b: a == b))
    for topic, want, value, same in checks:
        k = -1
        for index, (t, m) in enumerate(messages.get(topic, ())):
            v = _field(value, m, topic, index, t)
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
