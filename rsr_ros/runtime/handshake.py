"""The lock-step handshake on ``/lock_step`` (std_msgs/String JSON): the simulator's marks
and the consumers' acknowledgements (docs/demo.md "Lock-step").

A **mark** (``node`` sim_node) tells where in its output stream the simulator is: mark
number, whether it holds there (``hold``, and which nodes it waits ``for``), whether a
belief re-publication is due there (``belief``), the simulated ``time`` and what it has
sent so far: the last pose and battery reading (1 + header stamp in ns, 0: none) and how
many observations and navigation events.  An **acknowledgement** (a consumer) says what it
has processed: the last mark, the same positions and counts, the belief sequence number
consumed (switcher_node) or published (belief_node), how many decisions it made and the
input of the last one that was not a free step of its horizon (``decided``, 1 + stamp in
ns), how many were free steps (``free``), its goal ``[x, y, goals sent]``
and its :class:`~rsr_ros.runtime.horizon.Horizon`.  Absent counts are 0.
"""
from __future__ import annotations

import json
import math

from rsr_ros.runtime import horizon as horizons
from rsr_ros.runtime.wire import json_depth, QUOTE, WireError

#: The simulator's name in marks; the nodes that acknowledge.
SIMULATOR = 'sim_node'
CONSUMERS = ('switcher_node', 'belief_node')
#: Position and count keys of marks and acknowledgements (integers >= 0).
POSITION_KEYS = ('pose', 'battery', 'observation', 'navigation')
ACK_KEYS = POSITION_KEYS + ('mark', 'belief', 'decisions', 'decided', 'free')
#: Longest handshake text parsed (a horizon with a long path is ~2 kB) and its nesting.
MAX_CHARS = 32768
MAX_DEPTH = 5


def node_field(node: str) -> str:
    """The ``"node"`` member as :func:`format_mark` / :func:`format_ack` write it (a sender
    can skip its own messages without parsing them)."""
    return json.dumps({'node': node})[1:-1]


def _count(rec: dict, key: str, text: str) -> int:
    value = rec.setdefault(key, 0)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise WireError(f'lock-step message {text[:QUOTE]!r}: {key} must be an integer >= 0')
    return value


def format_mark(mark: int, time: float, sent: dict, hold: bool = False,
                belief: bool = False, wait_for=()) -> str:
    """A mark's JSON text: number ``mark`` at simulated ``time`` s, ``sent`` (POSITION_KEYS),
    holding for the nodes ``wait_for`` (``hold``) and/or with a belief due."""
    rec = {'node': SIMULATOR, 'mark': int(mark), 'time': float(time), 'hold': bool(hold),
           'belief': bool(belief), 'for': sorted(wait_for)}
    rec.update({key: int(sent.get(key, 0)) for key in POSITION_KEYS})
    return json.dumps(rec, sort_keys=True)


def format_ack(node: str, counts: dict, goal=None, horizon=None) -> str:
    """An acknowledgement's JSON text from ``node``: ``counts`` (ACK_KEYS; absent 0), the
    goal ``(x, y, sent)`` or None and the :class:`~rsr_ros.runtime.horizon.Horizon` or
    None."""
    if node not in CONSUMERS:
        raise WireError(f'lock-step node {node!r} is not one of {CONSUMERS}')
    rec = {'node': node}
    for key in ACK_KEYS:
        value = counts.get(key, 0)
        rec[key] = int(value) if isinstance(value, int) and not isinstance(value, bool) else 0
    rec['goal'] = None if goal is None else [float(goal[0]), float(goal[1]), int(goal[2])]
    rec['horizon'] = None if horizon is None else horizon.as_dict()
    return json.dumps(rec, sort_keys=True, allow_nan=False)


def parse(text, horizon: bool = True) -> dict:
    """A mark or an acknowledgement as a dict (``node`` tells which); every count an
    integer >= 0, an acknowledgement's ``goal`` a (x, y, sent) tuple or None and its
    ``horizon`` a Horizon or None (not parsed, None, without ``horizon``: a reader that
    needs only the counts skips the switcher's longest part); WireError naming what is
    wrong."""
    if not isinstance(text, str) or len(text) > MAX_CHARS or json_depth(text) > MAX_DEPTH:
        raise WireError(f'lock-step message {str(text)[:QUOTE]!r} is not a short JSON text')
    try:
        rec = json.loads(text)
    except ValueError as exc:
        raise WireError(f'lock-step message {text[:QUOTE]!r} is not JSON: {exc}') from None
    if not isinstance(rec, dict) or rec.get('node') not in CONSUMERS + (SIMULATOR,):
        raise WireError(f'lock-step message {text[:QUOTE]!r} needs "node" in '
                        f'{CONSUMERS + (SIMULATOR,)}')
    if rec['node'] == SIMULATOR:
        return _mark(rec, text)
    for key in ACK_KEYS:
        _count(rec, key, text)
    goal = rec.setdefault('goal', None)
    if goal is not None:
        if not (isinstance(goal, list) and len(goal) == 3 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in goal) and isinstance(goal[2], int) and goal[2] >= 0):
            raise WireError(f'lock-step ack {text[:QUOTE]!r}: goal must be [x, y, sent]')
        rec['goal'] = (float(goal[0]), float(goal[1]), goal[2])
    if not horizon:
        rec['horizon'] = None
        return rec
    try:
        rec['horizon'] = None if rec.get('horizon') is None else \
            horizons.parse(rec['horizon'])
    except horizons.HorizonError as exc:
        raise WireError(f'lock-step ack {text[:QUOTE]!r}: {exc}') from None
    return rec


def _mark(rec: dict, text: str) -> dict:
    for key in POSITION_KEYS + ('mark',):
        _count(rec, key, text)
    time = rec.get('time')
    if isinstance(time, bool) or not isinstance(time, (int, float)) or not math.isfinite(time):
        raise WireError(f'lock-step mark {text[:QUOTE]!r}: time must be a finite number')
    for key in ('hold', 'belief'):
        if not isinstance(rec.setdefault(key, False), bool):
            raise WireError(f'lock-step mark {text[:QUOTE]!r}: {key} must be true or false')
    wait_for = rec.setdefault('for', [])
    if not isinstance(wait_for, list) or not set(wait_for) <= set(CONSUMERS):
        raise WireError(f'lock-step mark {text[:QUOTE]!r}: for must list nodes of '
                        f'{CONSUMERS}')
    rec['time'] = float(time)
    return rec
