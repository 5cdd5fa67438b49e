"""The wire formats of the loop, parsed in one place with one strictness, and its topic names.

The topics (:data:`TOPICS`: every name a node creates, with its message type, and which
of them the recorder logs), beliefs (``std_msgs/Float64MultiArray`` with one dimension
labelled "R1|R4|R8"), observations (``std_msgs/String``: the stamped JSON ``{"stamp",
"room", "seen", "confidence"}``, or the older unstamped "R4:seen" / "R4:not_seen", both
accepted), ``/decision`` records (JSON in a ``std_msgs/String``) and the identities of
input messages that decision records carry so that replay feeds the switcher's inputs in
the order it consumed them.  The nodes, replay and the report all use these functions;
messages are duck-typed (``msg.data``, ``msg.layout``, ``msg.header.stamp``) so this
module needs no ROS import.
"""
from __future__ import annotations

from dataclasses import dataclass
import json
import math

import numpy as np

from rsr_ros.core.simplex import validate_distribution
from rsr_ros.errors import ConfigError, UsageError

#: Separates room names in the ``MultiArrayDimension.label`` of a published belief.
LAYOUT_SEPARATOR = '|'
#: Separates room and outcome in an observation string ("R4:seen").
OBSERVATION_SEPARATOR = ':'
SEEN = 'seen'
NOT_SEEN = 'not_seen'


# -- topics ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Topic:
    """A topic of the loop: ``name`` as the nodes create it (a relative name resolves in the
    node's namespace and remaps with ``-r``; a "/" name is global), its message type
    (``pkg/msg/Type``), and whether the recorder logs it by default."""

    name: str
    msg_type: str
    recorded: bool = True

    @property
    def absolute(self) -> str:
        """The name in a log and in the recorder's topic list ("/goal_pose")."""
        return self.name if self.name.startswith('/') else f'/{self.name}'


CLOCK = Topic('/clock', 'rosgraph_msgs/msg/Clock')
ODOM = Topic('odom', 'nav_msgs/msg/Odometry')
AMCL_POSE = Topic('amcl_pose', 'geometry_msgs/msg/PoseWithCovarianceStamped')
BATTERY_STATE = Topic('battery_state', 'sensor_msgs/msg/BatteryState')
HUMAN_OBSERVATION = Topic('human_observation', 'std_msgs/msg/String')
HUMAN_TRUTH = Topic('human_truth', 'std_msgs/msg/String')
BELIEF = Topic('belief', 'std_msgs/msg/Float64MultiArray')
BELIEF_POSTERIOR = Topic('belief_posterior', 'std_msgs/msg/Float64MultiArray')
GOAL_POSE = Topic('goal_pose', 'geometry_msgs/msg/PoseStamped')
GOAL_ROOM = Topic('goal_room', 'std_msgs/msg/String')
ACTIVE_STRATEGY = Topic('active_strategy', 'std_msgs/msg/Int32')
BOUNDS = Topic('bounds', 'std_msgs/msg/Float64MultiArray')
SWITCH_EVENT = Topic('switch_event', 'std_msgs/msg/String')
DECISION = Topic('decision', 'std_msgs/msg/String')
#: A navigator's report of its goals' outcomes (sim_node publishes it).
NAVIGATION_STATUS = Topic('navigation_status', 'std_msgs/msg/String')
DIAGNOSTICS = Topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', recorded=False)
#: Lock-step acknowledgements (docs/demo.md "Lock-step").
LOCK_STEP = Topic('/lock_step', 'std_msgs/msg/String', recorded=False)
CMD_VEL = Topic('cmd_vel', 'geometry_msgs/msg/Twist')
SCAN = Topic('scan', 'sensor_msgs/msg/LaserScan')
MAP = Topic('map', 'nav_msgs/msg/OccupancyGrid')
MAP_MARKERS = Topic('map_markers', 'visualization_msgs/msg/MarkerArray')
MARKERS = Topic('markers', 'visualization_msgs/msg/MarkerArray')
TF = Topic('/tf', 'tf2_msgs/msg/TFMessage')
TF_STATIC = Topic('/tf_static', 'tf2_msgs/msg/TFMessage')
#: The strategy library's outcomes (JSON records, :func:`library_record`; switcher_node) and
#: the beliefs that can hold at the next round start (a c × n array, :func:`forecast_fields`;
#: belief_node): recorded, so that replay re-checks the strategies and feeds the forecasts.
STRATEGY_LIBRARY = Topic('strategy_library', 'std_msgs/msg/String')
BELIEF_FORECAST = Topic('belief_forecast', 'std_msgs/msg/Float64MultiArray')
#: Every topic of the loop (README.md "Topics" and docs/ros.md table them; test_names.py
#: checks the docs and the nodes' endpoints against this table).
TOPICS = (CLOCK, ODOM, AMCL_POSE, BATTERY_STATE, HUMAN_OBSERVATION, HUMAN_TRUTH, BELIEF,
          BELIEF_POSTERIOR, GOAL_POSE, GOAL_ROOM, ACTIVE_STRATEGY, BOUNDS, SWITCH_EVENT,
          DECISION, NAVIGATION_STATUS, DIAGNOSTICS, LOCK_STEP, CMD_VEL, SCAN, MAP, MAP_MARKERS,
          MARKERS, TF, TF_STATIC, STRATEGY_LIBRARY, BELIEF_FORECAST)
#: What the recorder logs by default (absolute names): every topic of the loop but the
#: diagnostics and the lock-step acknowledgements.
RECORDED_TOPICS = tuple(t.absolute for t in TOPICS if t.recorded)
#: Topic of the decision records in a log.
DECISION_TOPIC = DECISION.absolute
#: Input topics of the switcher in a log (its default names: the map-frame pose of
#: ``pose_source`` amcl, REP 105), with the runtime's ``feed`` kinds.
INPUT_TOPICS = {AMCL_POSE.absolute: 'pose', BATTERY_STATE.absolute: 'battery',
                HUMAN_OBSERVATION.absolute: 'observation', BELIEF.absolute: 'belief'}
#: The input kinds of the runtime, in INPUT_TOPICS order.
INPUT_KINDS = tuple(INPUT_TOPICS.values())
#: Older names of input topics (logs from before issue 11: a map-frame ``/odom``, and
#: ``/battery``), read where a log lacks the current one.
LEGACY_INPUT_TOPICS = {AMCL_POSE.absolute: ODOM.absolute, BATTERY_STATE.absolute: '/battery'}
#: Keys of a stamped observation (JSON): stamp (s, ROS time of the look), room, seen
#: (bool), confidence (0..1, the detector's; optional).
OBSERVATION_KEYS = ('stamp', 'room', 'seen', 'confidence')
#: Longest observation text parsed (a JSON observation is under 100 characters).
MAX_OBSERVATION_CHARS = 1024
#: Longest navigation status parsed (a goal, a status and a navigator's one-line reason).
MAX_NAVIGATION_CHARS = 4096
#: A decision record nested deeper than this is rejected (it is flat: depth 3 at most).
MAX_RECORD_DEPTH = 8
#: Longest observation / record text quoted in an error message.
QUOTE = 40
#: Label prefix of a belief's identity dimension: "seq:17" (belief_node's publication count).
BELIEF_SEQ_PREFIX = 'seq:'
#: A sequence number has at most this many digits (int64).
MAX_SEQ_DIGITS = 18
#: Nanoseconds per second: a header stamp's ``nanosec`` is below it.
NS_PER_S = 1_000_000_000


class WireError(UsageError, ValueError):
    """A message not in its wire format (observation, belief, decision record, navigation
    status, lock-step message); the message names the problem."""


def room_labels(labels) -> tuple[str, ...]:
    """Validated room names: non-empty, unique, free of separators and whitespace."""
    if isinstance(labels, str) or not hasattr(labels, '__iter__'):
        raise ConfigError(f'rooms must be a list of room names, got {labels!r}')
    labels = tuple(labels)
    if not labels:
        raise ConfigError('rooms must name at least one room')
    for label in labels:
        if not isinstance(label, str) or not label:
            raise ConfigError(f'rooms: {label!r} is not a non-empty string')
        bad = [c for c in label if c in LAYOUT_SEPARATOR + OBSERVATION_SEPARATOR or c.isspace()]
        if bad:
            raise ConfigError(f'rooms: {label!r} contains the reserved character {bad[0]!r}')
    for label in labels:
        if labels.count(label) > 1:
            raise ConfigError(f'rooms: {label!r} is listed twice')
    return labels


# -- observations ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Observation:
    """A look into a room: seen or not, when (s; None for the unstamped form), how sure."""

    room: str
    seen: bool
    stamp: float | None = None
    confidence: float | None = None


def format_observation(room: str, seen: bool) -> str:
    """The unstamped observation text: "R4:seen" or "R4:not_seen" (still accepted)."""
    return f'{room}{OBSERVATION_SEPARATOR}{SEEN if seen else NOT_SEEN}'


def format_stamped_observation(room: str, seen: bool, stamp: float,
                               confidence: float = 1.0) -> str:
    """The stamped observation (``std_msgs/String.data``): JSON with OBSERVATION_KEYS,
    e.g. ``{"confidence": 0.95, "room": "R4", "seen": true, "stamp": 12.5}``."""
    return json.dumps({'stamp': float(stamp), 'room': str(room), 'seen': bool(seen),
                       'confidence': float(confidence)}, sort_keys=True, allow_nan=False)


def _number(rec: dict, key: str, text: str, low: float, high: float) -> float | None:
    value = rec.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or not low <= value <= high:
        raise WireError(f'observation {text[:QUOTE]!r}: {key} must be a number in '
                        f'[{low:g}, {high:g}], got {str(value)[:20]}')
    return float(value)


def parse_stamped_observation(text) -> Observation:
    """An :class:`Observation` from the stamped JSON or the unstamped "ROOM:seen" form;
    WireError naming the problem."""
    if not isinstance(text, str):
        raise WireError(f'observation must be a string, got {type(text).__name__}')
    if len(text) > MAX_OBSERVATION_CHARS:
        raise WireError(f'observation {text[:QUOTE]!r}… is longer than '
                        f'{MAX_OBSERVATION_CHARS} characters')
    if not text.lstrip().startswith('{'):
        return Observation(*parse_observation(text))
    if json_depth(text) > 1:
        raise WireError(f'observation {text[:QUOTE]!r} is not a flat JSON object')
    try:
        rec = json.loads(text)
    except ValueError as exc:
        raise WireError(f'observation {text[:QUOTE]!r} is not JSON: {exc}') from None
    unknown = sorted(set(rec) - set(OBSERVATION_KEYS))
    if unknown:
        raise WireError(f'observation {text[:QUOTE]!r}: unknown key {unknown[0][:20]!r} '
                        f'(keys: {", ".join(OBSERVATION_KEYS)})')
    room, seen = rec.get('room'), rec.get('seen')
    if not isinstance(room, str) or not room or not isinstance(seen, bool):
        raise WireError(f'observation {text[:QUOTE]!r} needs "room" (a name) and "seen" '
                        f'(true/false)')
    return Observation(room, seen, _number(rec, 'stamp', text, 0.0, math.inf),
                       _number(rec, 'confidence', text, 0.0, 1.0))


def parse_observation(text) -> tuple[str, bool]:
    """(room, seen) from "ROOM:seen" / "ROOM:not_seen" or the stamped JSON; WireError
    naming the problem."""
    if not isinstance(text, str):
        raise WireError(f'observation must be a string, got {type(text).__name__}')
    if text.lstrip().startswith('{'):
        obs = parse_stamped_observation(text)
        return obs.room, obs.seen
    parts = text.strip().split(OBSERVATION_SEPARATOR)
    if len(parts) != 2 or not parts[0]:
        raise WireError(f'observation {text[:QUOTE]!r} is not "ROOM:{SEEN}" or '
                        f'"ROOM:{NOT_SEEN}"')
    room, outcome = parts
    if outcome not in (SEEN, NOT_SEEN):
        raise WireError(f'observation {text[:QUOTE]!r}: outcome {outcome[:20]!r} is not '
                        f'{SEEN!r} or {NOT_SEEN!r}')
    return room, outcome == SEEN


def log_topic(topics, topic: str) -> str:
    """The topic a log (``topics``: its topic names) holds for input ``topic``: the topic
    itself, else its LEGACY_INPUT_TOPICS name if the log has that one."""
    legacy = LEGACY_INPUT_TOPICS.get(topic)
    return legacy if topic not in topics and legacy in topics else topic


# -- beliefs --------------------------------------------------------------------------------
def encode_layout(labels) -> str:
    """The ``MultiArrayDimension.label`` naming the rooms of a belief: "R1|R4|R8"."""
    return LAYOUT_SEPARATOR.join(room_labels(labels))


def decode_layout(label: str, size: int | None = None) -> tuple[str, ...]:
    """Room names from an ``encode_layout`` string; checks ``size`` if given."""
    if not isinstance(label, str):
        raise WireError(f'belief layout label must be a string, got {type(label).__name__}')
    try:
        labels = room_labels(label.split(LAYOUT_SEPARATOR))
    except ConfigError as exc:
        raise WireError(f'belief layout label {label[:60]!r}: {exc}') from None
    if size is not None and size != len(labels):
        raise WireError(f'belief layout label {label[:60]!r} names {len(labels)} rooms '
                        f'but the dimension size is {size}')
    return labels


def decode_belief(msg) -> dict[str, float]:
    """{room: probability} from a belief ``Float64MultiArray``: the one belief parser.

    Checks one dimension, size = stride = #rooms = len(data), offset 0, and a probability
    vector by :func:`rsr_ros.core.simplex.validate_distribution` (the runtime's test)."""
    dims = list(msg.layout.dim)
    if len(dims) == 2:
        belief_seq(msg)             # the identity dimension: checked, not a value
    elif len(dims) != 1:
        raise WireError(f'belief layout must have one dimension (rooms) and optionally a '
                        f'second "{BELIEF_SEQ_PREFIX}N" one, got {len(dims)}')
    dim = dims[0]
    labels = decode_layout(dim.label, dim.size)
    if dim.stride != dim.size or msg.layout.data_offset != 0:
        raise WireError(f'belief layout: stride {dim.stride} / data_offset '
                        f'{msg.layout.data_offset} must be {dim.size} / 0')
    data = [float(x) for x in msg.data]
    if len(data) != len(labels):
        raise WireError(f'belief has {len(data)} values for {len(labels)} rooms')
    try:
        values = validate_distribution(data, len(labels), 'belief')
    except UsageError as exc:
        raise WireError(f'belief is not a probability vector: {exc}') from None
    return dict(zip(labels, (float(v) for v in values)))


def belief_seq_dimension(seq: int) -> dict:
    """The fields of the belief's identity dimension: label "seq:N", size 1, stride 1 (a
    trailing size-1 dimension: the array's shape [rooms, 1] is the same data)."""
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 1:
        raise WireError(f'belief sequence number must be an integer >= 1, got {seq!r}')
    return {'label': f'{BELIEF_SEQ_PREFIX}{seq}', 'size': 1, 'stride': 1}


def belief_seq(msg) -> int | None:
    """The sequence number belief_node carries in a belief's second layout dimension
    ("seq:N", size 1, stride 1); None for a belief with only the rooms dimension."""
    dims = list(msg.layout.dim)
    if len(dims) < 2:
        return None
    dim = dims[1]
    label = dim.label if isinstance(dim.label, str) else ''
    digits = label[len(BELIEF_SEQ_PREFIX):]
    if (len(dims) != 2 or not label.startswith(BELIEF_SEQ_PREFIX) or not digits.isdigit()
            or len(digits) > MAX_SEQ_DIGITS or dim.size != 1 or dim.stride != 1
            or int(digits) < 1):
        raise WireError(f'belief identity dimension {label[:QUOTE]!r} (size {dim.size}, '
                        f'stride {dim.stride}) is not "{BELIEF_SEQ_PREFIX}N" with N >= 1, '
                        f'size 1, stride 1')
    return int(digits)


def forecast_fields(points, labels) -> dict:
    """A forecast's ``Float64MultiArray`` fields: rows "forecast" (one per room found), columns
    labelled like a belief."""
    rows = [[float(v) for v in q] for q in points]
    n = len(room_labels(labels))
    return {'layout': {'dim': [{'label': 'forecast', 'size': len(rows), 'stride': len(rows) * n},
                               {'label': encode_layout(labels), 'size': n, 'stride': n}],
                       'data_offset': 0}, 'data': [v for q in rows for v in q]}


def decode_forecast(msg) -> tuple[list, tuple[str, ...]]:
    """(rows, labels) of a forecast message; WireError when its shape is not c × n."""
    dims = list(msg.layout.dim)
    if len(dims) != 2 or dims[0].label != 'forecast':
        raise WireError('forecast layout must be two dimensions, "forecast" × rooms')
    labels = decode_layout(dims[1].label, dims[1].size)
    data, n = [float(x) for x in msg.data], len(labels)
    if len(data) != dims[0].size * n or msg.layout.data_offset != 0:
        raise WireError(f'forecast has {len(data)} values for {dims[0].size} × {n}')
    return [data[k:k + n] for k in range(0, len(data), n)], labels


def belief_values(msg) -> list[float]:
    """The raw values of a belief message (for plots of what was published)."""
    return [float(v) for v in msg.data]


# -- other inputs ---------------------------------------------------------------------------
def pose_xy(msg) -> tuple[float, float]:
    """(x, y) in metres of a ``nav_msgs/Odometry`` or ``PoseWithCovarianceStamped``."""
    p = msg.pose.pose.position
    return float(p.x), float(p.y)


def battery_percent(msg) -> float:
    """Percent of capacity of a ``sensor_msgs/BatteryState`` (``percentage`` is 0..1)."""
    return 100.0 * float(msg.percentage)


def stamp_ns(msg) -> int:
    """A header stamp in integer nanoseconds."""
    return int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)


def stamp_parts(seconds: float) -> tuple[int, int]:
    """(sec, nanosec) of a ``builtin_interfaces/Time`` for ``seconds`` (the simulator's
    stamps: a time in a JSON message maps to the same nanoseconds as its header stamp)."""
    sec = int(math.floor(seconds))
    return sec, min(999_999_999, int(round((seconds - sec) * 1e9)))


def seconds_ns(seconds: float) -> int:
    """:func:`stamp_parts` as integer nanoseconds."""
    sec, nanosec = stamp_parts(seconds)
    return sec * NS_PER_S + nanosec


def battery_stamp(msg) -> float | None:
    """A ``BatteryState``'s header stamp (s), which the battery gate checks against the
    receiver's clock; None when unstamped, NaN when it is not a time (nanosec ≥ 10⁹: the
    gate rejects it, live and in replay alike)."""
    if not 0 <= int(msg.header.stamp.nanosec) < NS_PER_S:
        return math.nan
    return stamp_ns(msg) * 1e-9 or None


def message_key(kind: str, msg, count: int):
    """What identifies an input message in both the node and the log (JSON-able).

    Odometry and battery readings by their header stamp (ns; the recorder may miss a
    reading of a fast stream, so counts would not do), observations by their count (a
    reliable low-rate event stream), beliefs by the sequence number belief_node carries
    in them (:func:`belief_seq`; equal values repeat, so values do not identify one),
    by their values for a belief without one (older logs, other publishers) or with a
    malformed one (counted before it is parsed, so it must not raise: decode_belief rejects
    it).
    """
    if kind in ('pose', 'battery'):
        return stamp_ns(msg)
    if kind in ('observation', 'forecast'):
        return int(count)
    try:
        seq = belief_seq(msg)
    except WireError:
        seq = None
    return belief_values(msg) if seq is None else seq


# -- decision records -----------------------------------------------------------------------
#: A start record's ``clock`` when the switcher ran lock-stepped: its clock was the inputs'
#: own stamps (replay feeds them at those, ``rsr_ros.logs.runlog.retimed``).
INPUT_CLOCK = 'inputs'


def decision_record(decision, seq: int, stamp: float | None = None, consumed=None,
                    trigger: str | None = None, clock: str | None = None) -> str:
    """The JSON text of ``/decision`` for one runtime ``Decision`` (std_msgs/String.data):
    ``seq`` (0-based count of decisions), ``stamp`` (sim s, the decision's time), and the
    decision's fields (``Decision.as_dict``: kind, g, e, a, g_next, state names, previous,
    active (0-based) and from/to (1-based), switched, reason, goal {node, name, room, x, y},
    p (the belief used, or null)).  A node adds ``consumed`` (per input kind, the
    :func:`message_key` of the last message it received) and ``trigger`` (the kind of the
    input being handled), so that replay can feed the inputs in the order the node
    consumed them; and ``clock`` (a start record's: :data:`INPUT_CLOCK` under lock-step)."""
    d = decision.as_dict() if hasattr(decision, 'as_dict') else dict(decision)
    if consumed is not None:
        d['consumed'] = dict(consumed)
        d['trigger'] = trigger
    if clock is not None:
        d['clock'] = str(clock)
    d['seq'] = int(seq)
    d['stamp'] = float(d['time'] if stamp is None else stamp)
    return json.dumps(d, sort_keys=True, allow_nan=False)


#: json_depth's step per byte: +1 opens a bracket, -1 closes one.
_BRACKET_STEP = np.zeros(256, dtype=np.int64)
_BRACKET_STEP[[ord('{'), ord('[')]] = 1
_BRACKET_STEP[[ord('}'), ord(']')]] = -1


def json_depth(text: str) -> int:
    """Bracket nesting depth of a JSON text (strings included: an upper bound)."""
    b = np.frombuffer(text.encode('utf-8', 'replace'), dtype=np.uint8)
    return int(np.cumsum(_BRACKET_STEP[b]).max(initial=0))


def parse_decision_record(text, what: str = 'decision record') -> dict:
    """A ``/decision`` record (or another JSON record, ``what``) as a dict; WireError for
    text that is not one (bounded: a deeply nested text is refused before ``json``
    recurses into it)."""
    if not isinstance(text, str):
        raise WireError(f'{what} must be a string, got {type(text).__name__}')
    if json_depth(text) > MAX_RECORD_DEPTH:
        raise WireError(f'{what} {text[:QUOTE]!r}… is nested deeper than {MAX_RECORD_DEPTH}')
    try:
        rec = json.loads(text)
    except ValueError as exc:
        raise WireError(f'{what} {text[:QUOTE]!r} is not JSON: {exc}') from None
    if not isinstance(rec, dict):
        raise WireError(f'{what} {text[:QUOTE]!r} is not a JSON object')
    return rec


def library_record(message: dict) -> str:
    """The JSON text of one strategy library message (``Update.library``: an outcome with
    its request, the decision ``seq`` it was applied at and, for a strategy, the bundle
    entry, cost rows and W's hash)."""
    return json.dumps(message, sort_keys=True, allow_nan=False)


# -- navigation status ----------------------------------------------------------------------
#: The statuses of a goal, as Nav2's NavigateToPose reports them (executing, succeeded,
#: aborted).
NAVIGATION_STATUSES = ('active', 'succeeded', 'aborted')


def format_navigation_status(stamp: float, goal_xy, status: str, reason: str = '') -> str:
    """JSON (std_msgs/String.data) ``{"stamp": s, "goal": {"x", "y"}, "status", "reason"}``
    for a goal (m, map) becoming ``status`` at simulated/ROS time ``stamp`` (s)."""
    if status not in NAVIGATION_STATUSES:
        raise WireError(f'navigation status {status!r} is not one of {NAVIGATION_STATUSES}')
    x, y = (float(v) for v in goal_xy)
    return json.dumps({'stamp': float(stamp), 'goal': {'x': x, 'y': y}, 'status': status,
                       'reason': str(reason)}, sort_keys=True, allow_nan=False)


def _finite(value) -> bool:
    """A JSON number (not a bool) that is finite (json reads NaN and Infinity)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value)


def parse_navigation_status(text) -> dict:
    """The dict of a ``navigation_status`` text; WireError naming what is wrong (a goal or
    stamp that is not a finite number, a negative stamp, a reason that is not text)."""
    if not isinstance(text, str) or len(text) > MAX_NAVIGATION_CHARS \
            or json_depth(text) > MAX_RECORD_DEPTH:
        raise WireError(f'navigation status {str(text)[:QUOTE]!r} is not a flat JSON text '
                        f'of at most {MAX_NAVIGATION_CHARS} characters')
    try:
        rec = json.loads(text)
    except ValueError as exc:
        raise WireError(f'navigation status {text[:QUOTE]!r} is not JSON: {exc}') from None
    goal = rec.get('goal') if isinstance(rec, dict) else None
    if (not isinstance(rec, dict) or rec.get('status') not in NAVIGATION_STATUSES
            or not isinstance(goal, dict) or not all(_finite(goal.get(k)) for k in 'xy')
            or not _finite(rec.get('stamp')) or rec['stamp'] < 0
            or not isinstance(rec.get('reason', ''), str)):
        raise WireError(f'navigation status {text[:QUOTE]!r} needs stamp (s >= 0), goal '
                        f'{{x, y}} (finite m), status in {NAVIGATION_STATUSES} and a text '
                        f'reason')
    return rec
