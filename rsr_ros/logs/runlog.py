"""What replay and the run report keep of a loop log: a stream of decoded messages reduced
to compact tuples (:class:`RunLog`: a pose is (t, x, y) and its stamp), so memory grows by
about a hundred bytes per input message, not by a decoded message object each.

Inputs are read under their current names (:data:`rsr_ros.runtime.wire.INPUT_TOPICS`) or,
in older logs, their legacy ones (``wire.LEGACY_INPUT_TOPICS``; the goal on
:data:`LEGACY_GOAL_TOPIC`).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
import math

from rsr_ros.logs.reader import LogError, open_log
from rsr_ros.runtime import wire
from rsr_ros.runtime.wire import DECISION_TOPIC, INPUT_TOPICS, LEGACY_INPUT_TOPICS

#: Output topics checked when no /decision record exists.
OUTPUT_TOPICS = (wire.GOAL_POSE.absolute, wire.ACTIVE_STRATEGY.absolute)
#: The goal topic of logs from before issue 11.
LEGACY_GOAL_TOPIC = '/goal'
#: The human's true room (evaluation only).
TRUTH_TOPIC = wire.HUMAN_TRUTH.absolute
#: The strategy library's outcomes, and its forecast input (kind 'forecast').
LIBRARY_TOPIC = wire.STRATEGY_LIBRARY.absolute
FORECAST_TOPIC = wire.BELIEF_FORECAST.absolute


def _secs(ns: int) -> float:
    return ns * 1e-9


#: The topics replay and its report read; only these are decoded (a demo log's /clock,
#: /markers and /map are more than half of its messages and none of its decisions).
REPLAY_TOPICS = frozenset({*INPUT_TOPICS, *LEGACY_INPUT_TOPICS.values(), DECISION_TOPIC,
                           *OUTPUT_TOPICS, LEGACY_GOAL_TOPIC, wire.GOAL_ROOM.absolute,
                           TRUTH_TOPIC, LIBRARY_TOPIC, FORECAST_TOPIC})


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
    ``beliefs``: ``(t, values)`` of every /belief message; ``library``: ``(t, text)`` of
    the strategy library's messages; ``forecasts``: ``(t, topic, index, 'forecast',
    (rows, labels))`` input events of the library's forecast; ``stamps``: {(kind, index):
    s} the sender's stamp of each pose, battery reading and stamped observation (what a
    lock-stepped switcher's clock reads, :func:`retimed`).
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
    library: list = field(default_factory=list)
    forecasts: list = field(default_factory=list)
    stamps: dict = field(default_factory=dict)
    counts: Counter = field(default_factory=Counter)    # messages read per topic
    last: dict = field(default_factory=dict)            # topic → its last log time

    @property
    def end(self) -> float:
        """The latest of the topics' last log times (0 for an empty log)."""
        return max(self.last.values(), default=0.0)

    def series(self, kind: str, at_stamps: bool = False) -> list:
        """``(t, *args)`` of every ``kind`` input (pose: t, x, y; battery: t, percent,
        stamp; observation: t, room, seen; belief: t, p); t the log time, or with
        ``at_stamps`` the sender's stamp where the message has one (in stamp order)."""
        if not at_stamps:
            return [(ev[0], *ev[4]) for ev in self.inputs[kind]]
        out = [(self.stamps.get((kind, ev[2]), ev[0]), *ev[4]) for ev in self.inputs[kind]]
        return sorted(out, key=lambda row: row[0])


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
            stamp = _sender_stamp(kind, msg)
            if stamp is not None:
                run.stamps[(kind, index)] = stamp
        if kind == 'belief':
            run.beliefs.append((t, tuple(_field(wire.belief_values, msg, topic, index, t))))
    elif topic == DECISION_TOPIC:
        run.decisions.append((t, _field(lambda m: m.data, msg, topic, index, t)))
    elif topic == LIBRARY_TOPIC:
        run.library.append((t, _field(lambda m: m.data, msg, topic, index, t)))
    elif topic == FORECAST_TOPIC:
        _field(lambda m: (m.layout.dim, m.data), msg, topic, index, t)
        run.keys.setdefault('forecast', []).append(index + 1)
        try:
            rows, labels = wire.decode_forecast(msg)
        except wire.WireError:
            return                  # the switcher does not take it either
        run.forecasts.append((t, topic, index, 'forecast', (rows, list(labels))))
    elif topic in (OUTPUT_TOPICS[0], LEGACY_GOAL_TOPIC):
        if topic == OUTPUT_TOPICS[0] and index == 0:
            run.goals.clear()       # a log with both: the current one is compared
        if topic == OUTPUT_TOPICS[0] or OUTPUT_TOPICS[0] not in run.counts:
            run.goals.append((t, _field(lambda m: (m.pose.position.x, m.pose.position.y),
                                        msg, topic, index, t)))
    elif topic == OUTPUT_TOPICS[1]:
        run.active.append((t, _field(lambda m: int(m.data), msg, topic, index, t)))
    elif topic == TRUTH_TOPIC:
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
    except wire.WireError:
        return None


def input_events(run: RunLog, at_stamps: bool = False) -> list:
    """The runtime inputs of a log, in log order: (t, topic, index, kind, args); with
    ``at_stamps`` each stamped input at its sender's stamp instead (a lock-stepped
    switcher handled them merged in that order, rsr_ros.runtime.input_order)."""
    events = [ev for kind in INPUT_TOPICS.values() for ev in run.inputs[kind]] + run.forecasts
    if at_stamps:
        events = [(run.stamps.get((ev[3], ev[2]), ev[0]), *ev[1:]) for ev in events]
    events.sort(key=lambda e: (e[0], _order(e[1]), e[2]))
    return events


def _sender_stamp(kind: str, msg) -> float | None:
    """The sender's stamp (s) of a pose, battery reading or stamped observation; None for
    another kind, an unstamped one, or one that is not a time."""
    try:
        if kind in ('pose', 'battery'):
            stamp = wire.stamp_ns(msg) * 1e-9
        elif kind == 'observation':
            stamp = wire.parse_stamped_observation(msg.data).stamp
        else:
            return None
    except (AttributeError, TypeError, ValueError):
        return None
    return stamp if stamp is not None and math.isfinite(stamp) else None


def retimed(events: list, run: RunLog) -> list:
    """``events`` (in consumption order) at the clock of a lock-stepped switcher: the
    newest sender stamp handled so far (rsr_ros.runtime.input_order: under lock-step the
    inputs' own stamps are its clock, a belief at the time of the inputs before it)."""
    out, now = [], 0.0
    for t, topic, index, kind, args in events:
        now = max(now, run.stamps.get((kind, index), now))
        out.append((now, topic, index, kind, args))
    return out


def _field(read, msg, topic: str, index: int, t: float):
    """``read(msg)``; a message of another type than the topic's is a bad log (LogError)."""
    try:
        return read(msg)
    except (AttributeError, TypeError, ValueError) as exc:
        raise LogError(f'{topic} message #{index} at t = {t:.3f} s: not the message type '
                       f'replay reads there ({exc})') from None


#: Messages with the same log time: the recorder's file order per topic, and the topics in
#: sim_node's publishing order (observation before pose and battery), then the belief.
_ORDER = {wire.HUMAN_OBSERVATION.absolute: 0, wire.AMCL_POSE.absolute: 1,
          LEGACY_INPUT_TOPICS[wire.AMCL_POSE.absolute]: 1, wire.BATTERY_STATE.absolute: 2,
          LEGACY_INPUT_TOPICS[wire.BATTERY_STATE.absolute]: 2, wire.BELIEF.absolute: 3,
          FORECAST_TOPIC: 4}


def _order(topic: str) -> int:
    return _ORDER[topic]
