"""A lock-step consumer's horizon: which upcoming simulator outputs could make it act.

The lock-stepped simulator streams its outputs while none meets a consumer's horizon and
holds at one that does, until every consumer has acknowledged everything sent
(docs/demo.md "Lock-step").  A horizon is declarative data (JSON on ``/lock_step``,
:mod:`rsr_ros.runtime.handshake`), so the simulator can test each output without the
consumer's state:

* ``now``: hold at the very next output (start-up, a restore, states the rules below do not
  cover, and the :attr:`~rsr_ros.runtime.mission.MissionRuntime.hold_requests` hook);
* ``observation`` / ``navigation``: hold at every observation / navigation status event;
* ``belief``: the next belief could decide (τ's start choice): hold where one is due;
* ``near``: hold at a pose within r m of (x, y) (an arrival);
* ``battery_at_least``: hold at a battery reading of at least this many percent (a charge);
* ``free``: game states whose charge step is *free*: taken at a reading that need not be
  held, because it can neither switch strategy nor change the goal (the charge goes on at
  the dock); ``battery_at_least`` is then the level of the first step that is not free;
* ``projection``: hold at a pose where a battery lower bound minus the drain of the rest of
  the move along ``path`` falls below ``below`` percent (the runtime's mid-move check);
* ``republish``: belief_node's periodic re-publications (``at`` s, then every ``period`` s).

The mission runtime's horizon (:func:`of_runtime`) must be *conservative*: an input that
could lead to a decision, a goal change or a re-anchor must meet it, unless every decision
it leads to is a free charge step (the simulator only needs to hold where the goal it
drives to, or the horizon itself, could change).  Poses are tested in
the map frame; ``pose`` says how the consumer reads them (topic, odom transform).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

from rsr_ros.core.game import NO_ACTION
from rsr_ros.errors import UsageError
from rsr_ros.runtime.monitor import remaining_distance

#: Metres added to an arrival radius: the simulator's distance and the runtime's may differ
#: in the last bits (math.hypot against numpy.hypot).
NEAR_MARGIN_M = 1e-3
#: Percent taken off a battery threshold, or added to the projection's, for the same reason.
PERCENT_MARGIN = 1e-3
#: A horizon lists at most this many circles / path points (a floor plan has ~30 waypoints).
MAX_POINTS = 256
#: Bisection steps for the lowest reading that maps to a battery level (doubles: 64 suffice).
BISECTION_STEPS = 64
#: Pose topics a horizon may name.
POSE_TOPICS = ('amcl_pose', 'odom')


class HorizonError(UsageError, ValueError):
    """A horizon that is not in its wire format (the message names what is wrong)."""


@dataclass(frozen=True)
class Projection:
    """The mid-move check: ``accepted`` (percent, None: no reading yet) is the consumer's
    last accepted reading; the simulator lowers it by every reading it published since."""

    path: tuple             # ((x, y), ...) map frame, the move's waypoints to its goal
    per_m: float            # percent per metre of the rest of the move
    below: float            # the check fails below this many percent
    accepted: float | None

    def fails(self, x: float, y: float, low: float) -> bool:
        """The check could fail at (x, y) with a battery of at least ``low`` percent."""
        rest = self.per_m * remaining_distance((x, y), self.path)
        return low - rest < self.below + PERCENT_MARGIN


@dataclass(frozen=True)
class PoseSource:
    """How the consumer reads poses: ``topic`` (amcl_pose or odom); with ``tf`` ([x, y, yaw]
    of ``odom_frame`` in the map), an odom pose in ``odom_frame`` is moved into the map."""

    topic: str = 'amcl_pose'
    tf: tuple | None = None
    odom_frame: str = 'odom'

    def map_xy(self, frame: str, x: float, y: float) -> tuple[float, float]:
        """(x, y) of a pose in ``frame`` as the consumer sees it in the map frame."""
        if self.tf is None or frame != self.odom_frame:
            return x, y
        tx, ty, yaw = self.tf
        c, s = math.cos(yaw), math.sin(yaw)
        return tx + c * x - s * y, ty + s * x + c * y


@dataclass(frozen=True)
class Horizon:
    """What upcoming outputs could make a consumer act (see the module docstring)."""

    now: bool = False
    observation: bool = True
    navigation: bool = False
    belief: bool = False
    near: tuple = ()                        # ((x, y, r), ...)
    battery_at_least: float | None = None
    projection: Projection | None = None
    republish: tuple | None = None          # (at s, period s)
    pose: PoseSource = field(default_factory=PoseSource)
    free: tuple = ()                        # game states whose charge step is free

    def frees(self, decisions) -> bool:
        """Every one of ``decisions`` (runtime records) is a free step of this horizon: a
        step from a state in ``free`` that did not switch."""
        return bool(decisions) and all(d.kind == 'step' and not d.switched and d.g in self.free
                                       for d in decisions)

    # -- the simulator's tests ----------------------------------------------------------------
    def pose_meets(self, x: float, y: float, low: float = math.inf) -> str | None:
        """Why a map-frame pose meets it ('now', 'near', 'projection'), or None (``low``:
        the battery lower bound for the projection)."""
        if self.now:
            return 'now'
        for cx, cy, r in self.near:
            if math.hypot(x - cx, y - cy) <= r + NEAR_MARGIN_M:
                return 'near'
        if self.projection is not None and math.isfinite(low) and \
                self.projection.fails(x, y, low):
            return 'projection'
        return None

    def battery_meets(self, percent: float) -> str | None:
        """Why a battery reading (percent, as the consumer reads it) meets it ('now',
        'battery'), or None."""
        if self.now:
            return 'now'
        if self.battery_at_least is not None and \
                percent >= self.battery_at_least - PERCENT_MARGIN:
            return 'battery'
        return None

    # -- wire format -------------------------------------------------------------------------
    def as_dict(self) -> dict:
        """The JSON-able form (:func:`parse` reads it back)."""
        out = {'now': self.now, 'observation': self.observation,
               'navigation': self.navigation, 'belief': self.belief,
               'near': [list(c) for c in self.near], 'battery_at_least': self.battery_at_least,
               'pose': {'topic': self.pose.topic, 'odom_frame': self.pose.odom_frame,
                        'tf': None if self.pose.tf is None else list(self.pose.tf)}}
        if self.projection is not None:
            p = self.projection
            out['projection'] = {'path': [list(q) for q in p.path], 'per_m': p.per_m,
                                 'below': p.below, 'accepted': p.accepted}
        if self.republish is not None:
            out['republish'] = {'at': self.republish[0], 'period': self.republish[1]}
        if self.free:
            out['free'] = list(self.free)
        return out


def _num(value, what: str, optional: bool = False) -> float | None:
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise HorizonError(f'horizon: {what} must be a finite number, got {str(value)[:20]}')
    return float(value)


def _points(value, what: str, width: int) -> tuple:
    if not isinstance(value, list) or len(value) > MAX_POINTS:
        raise HorizonError(f'horizon: {what} must be a list of at most {MAX_POINTS} points')
    out = []
    for item in value:
        if not isinstance(item, list) or len(item) != width:
            raise HorizonError(f'horizon: each {what} entry must be {width} numbers')
        out.append(tuple(_num(v, what) for v in item))
    return tuple(out)


def parse(obj) -> Horizon:
    """A :class:`Horizon` from its :meth:`Horizon.as_dict` form; HorizonError naming what is
    wrong (unknown keys, non-finite numbers, more than MAX_POINTS points)."""
    if not isinstance(obj, dict):
        raise HorizonError(f'horizon must be a JSON object, got {type(obj).__name__}')
    known = {'now', 'observation', 'navigation', 'belief', 'near', 'battery_at_least',
             'projection', 'republish', 'pose', 'free'}
    unknown = sorted(set(obj) - known)
    if unknown:
        raise HorizonError(f'horizon: unknown key {unknown[0][:20]!r}')
    flags = {}
    for key in ('now', 'observation', 'navigation', 'belief'):
        value = obj.get(key, key == 'observation')
        if not isinstance(value, bool):
            raise HorizonError(f'horizon: {key} must be true or false')
        flags[key] = value
    near = _points(obj.get('near', []), 'near', 3)
    if any(r < 0 for _, _, r in near):
        raise HorizonError('horizon: a near radius must be >= 0')
    proj = obj.get('projection')
    if proj is not None:
        if not isinstance(proj, dict) or set(proj) != {'path', 'per_m', 'below', 'accepted'}:
            raise HorizonError('horizon: projection needs path, per_m, below and accepted')
        path = _points(proj['path'], 'projection path', 2)
        if not path:
            raise HorizonError('horizon: projection path must not be empty')
        proj = Projection(path, _num(proj['per_m'], 'per_m'), _num(proj['below'], 'below'),
                          _num(proj['accepted'], 'accepted', optional=True))
    rep = obj.get('republish')
    if rep is not None:
        if not isinstance(rep, dict) or set(rep) != {'at', 'period'}:
            raise HorizonError('horizon: republish needs at and period')
        rep = (_num(rep['at'], 'republish at'), _num(rep['period'], 'republish period'))
        if rep[1] <= 0:
            raise HorizonError('horizon: republish period must be > 0 s')
    return Horizon(**flags, near=near, battery_at_least=_num(
        obj.get('battery_at_least'), 'battery_at_least', optional=True),
        projection=proj, republish=rep, pose=_pose_source(obj.get('pose')),
        free=_states(obj.get('free', [])))


def _states(value) -> tuple:
    if not isinstance(value, list) or len(value) > MAX_POINTS or not all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value):
        raise HorizonError(f'horizon: free must be a list of at most {MAX_POINTS} game state '
                           f'indices (integers >= 0)')
    return tuple(value)


def _pose_source(obj) -> PoseSource:
    if obj is None:
        return PoseSource()
    if not isinstance(obj, dict) or obj.get('topic') not in POSE_TOPICS or \
            not isinstance(obj.get('odom_frame', 'odom'), str):
        raise HorizonError(f'horizon: pose needs topic in {POSE_TOPICS} and an odom_frame')
    tf = obj.get('tf')
    if tf is not None:
        if not isinstance(tf, list) or len(tf) != 3:
            raise HorizonError('horizon: pose tf must be [x, y, yaw]')
        tf = tuple(_num(v, 'pose tf') for v in tf)
    return PoseSource(obj['topic'], tf, obj.get('odom_frame', 'odom'))


# -- the mission runtime's horizon ------------------------------------------------------------
def of_runtime(rt) -> Horizon:
    """The conservative horizon of a :class:`~rsr_ros.runtime.mission.MissionRuntime` after
    its last input: every input that could make it decide meets it.

    Decisions are taken only in ``_advance`` (and τ's start choice on the first belief):
    a move steps on arrival within ``arrival_tolerance`` of the goal (``near``) and a pose
    mid-move may fail the projection (``projection``); a charge steps on certified readings
    of its level (``battery_at_least``, the level of the first charge step that is not
    free: :func:`free_charges`); a reveal on an observation (always held).  Where
    the step from g is a self-loop (one step per input), the runtime is restoring,
    recovering, alarmed, stuck or has not stopped yet, and while a ``hold_requests`` reason
    is set, the horizon is ``now``.
    """
    base = Horizon(navigation=True, belief=rt._started_without_belief and rt.steps == 0)
    need = rt.need
    if (rt.hold_requests or rt._anchoring.restore_pending or rt.recovering is not None
            or rt.alarm or not need or need[0] in ('stuck', 'restore') or _self_loop(rt)):
        return replace(base, now=True)
    if need[0] == 'arrival':
        node = int(need[1])
        x, y = (float(v) for v in rt.fp.positions[node])
        return replace(base, near=((x, y, float(rt.arrival_tolerance)),),
                       projection=_projection(rt, node))
    if need[0] == 'battery':
        free, level = free_charges(rt)
        return replace(base, battery_at_least=lowest_reading(rt.gate, level), free=free)
    return base                         # an observation: every one is held


def free_charges(rt) -> tuple[tuple, int]:
    """The charge steps from g on that are free, and the level of the first that is not.

    Rolled forward with input none (a charge never waits for the environment), the step
    from s (memory m, θ state q) is free when (1) θ cannot switch at it: V is not full
    (θ's second bullet), or the controller is fixed, or — V full — θ keeps ρ_i for the last
    accepted belief at s' (a belief changes only with an observation, which is held; a
    re-publication only refreshes it, and a stale one keeps ρ_i too) and the library, if
    any, has no request open and has considered that belief already; (2) the step from s'
    is again a charge that moves on (no self-loop, no reveal) under the same goal.  Then
    the goal the simulator drives to, and the horizon's hold level, are the same whether
    the simulator holds at the step or not.  The chain ends at the first step that is not
    free: its level is ``battery_at_least``.
    """
    from rsr_ros.domains.service_robot import NONE   # here: sim_node imports this module
    ctl, game, charge = rt._controller, rt.game, rt._charge
    sw, lib, p = ctl.switcher, rt._library, rt.p
    state = None if ctl.fixed or sw is None else sw.state
    i, m, g = ctl.active, ctl.memory, rt.g
    free = []
    for _ in range(MAX_POINTS):
        g2 = int(game.delta[g, NONE, charge])
        step, j = (g, NONE, charge, g2), None   # j: τ's region, read by θ only at full V
        if not ctl.fixed:
            if state is None:
                break
            if state.visited == ctl.tables.full:
                if p is None or (lib is not None and not lib.settled(p)):
                    break               # (1): θ may switch at this step
                j = sw.region(g2, p)[0]
                if sw.theta(state, step, j).active != i:
                    break               # (1)
        m2 = int(ctl.mem[i, m, g, NONE])
        a2 = int(ctl.act[i, m2, g2, NONE])
        if a2 != charge or int(game.delta[g2, NONE, a2]) == g2 or int(rt._reveal_room[g2]) >= 0 \
                or rt._goals.plan(ctl.strategies[i], i, g2, m2)[0] != rt.goal:
            break                       # (2): the goal or the kind of wait changes after it
        free.append(g)
        if state is not None:
            state = sw.theta(state, step, j)        # θ as the step will take it
        g, m = g2, m2
    return tuple(free), int(rt.states.level[int(game.delta[g, NONE, charge])])


def _self_loop(rt) -> bool:
    """The active strategy's step from g (input none) returns to g: one step per input."""
    if int(rt._reveal_room[rt.g]) >= 0:
        return False                    # the step waits for an observation
    from rsr_ros.domains.service_robot import NONE   # (the runtime has imported it)
    a, _ = rt._controller.peek(rt.g, NONE)
    return a != NO_ACTION and int(rt.game.delta[rt.g, NONE, a]) == rt.g


def _projection(rt, goal: int) -> Projection | None:
    """Mirror of ``Anchoring.check_projection`` for the move to waypoint ``goal``."""
    if rt._goal_state is None:
        return None
    src = int(rt.states.node[rt.g])
    path = rt.fp.path_points(src, goal)
    game = float(rt.states.level[rt._goal_state]) * rt.domain.battery.resolution
    last = rt.gate.last
    return Projection(path, float(rt.domain.battery.drain(1.0)),
                      game - rt._monitor.tolerance, None if last is None else last.percent)


def lowest_reading(gate, level: int) -> float:
    """The lowest raw reading (percent) the battery gate maps to ``level`` or above
    (bisection on its own ``level(normalise(raw))``, which rises with the reading)."""
    def ok(raw: float) -> bool:
        return gate.level(gate.normalise(raw)) >= level
    low, high = -1.0, gate.capacity + 1.0
    if ok(low):
        return low
    if not ok(high):
        return math.inf
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (low + high)
        if ok(mid):
            high = mid
        else:
            low = mid
    return high
