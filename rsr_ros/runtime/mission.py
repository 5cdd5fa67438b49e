"""The mission runtime: the service robot's game state tracked from robot inputs, θ/τ on top.

Pure Python (no rclpy) and deterministic given its inputs, so ``switcher_node``, log replay
and the closed-loop demo all run this same object.  It holds the abstract game state g
(starting at the round start), the active strategy i with its memory m, the
:class:`~rsr_ros.core.controller.SwitchedController` (paper §IV-B) and the latest valid
belief p.

A step (g, e, a, g') is taken when the robot's inputs show that it happened:

* e is ``here`` / ``not_here`` when g is the look pose of an unsearched candidate room in
  phase SEARCH (the step waits for an observation of that room), else ``none``;
* a = the active strategy's output at (m, g, e); a move waits until the pose is within
  ``arrival_tolerance`` of the **goal**, the next decision point (a candidate's look pose,
  the dock), whichever waypoint is nearest; there every move up to it (the deterministic
  intermediate states, input ``none``) steps at once, so a navigator may cut corners and
  never pass the intermediate waypoints (DESIGN.md: goals are decision points); for
  ``charge`` it waits until the measured battery level reaches the level of g' (the
  game's battery is conservative: real ≥ game); ``stay`` (the reveal) steps at once.

What the next step waits for is :attr:`MissionRuntime.wait` (also in every decision record
and :meth:`MissionRuntime.status`); a wait longer than WAIT_FACTOR × the game's time for it
+ WAIT_SLACK is overdue (switcher_node warns and re-sends the goal).

Each step runs the :class:`~rsr_ros.core.controller.SwitchedController` (θ/τ; on a switch
the new strategy starts in its initial memory at g').  Without a (fresh) belief, τ has no
region: θ keeps the active strategy and only records visits.  Bad inputs never raise: they
come back as ``Update.rejected``.

The robot contract (docs/robot_contract.md): battery readings pass the
:class:`~rsr_ros.runtime.battery.BatteryGate` (expiry, physics; a charge is certified only
by consistent docked readings); the :class:`~rsr_ros.runtime.monitor.AbstractionMonitor`
checks every completed move.  On a breach the game state is *re-anchored* to the measured
level: if some W_j contains it, ρ_j continues (a recovery switch, ``kind == 'reanchor'``);
else a safety alarm starts the bundle's recovery strategy to the dock (``kind ==
'recovery'`` steps) until a re-anchored dock state lies in some W_j again.  Mid-move, every
pose projects the arrival (measured battery − what the rest of the move takes ≥ the goal's
level) so a detour is caught while the robot can turn back; every re-anchor or alarm bumps
``replans`` (the goal must be re-sent).  ``restore_on_start``: a restarted runtime anchors g
to its first pose and reading instead of believing the round start.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import math
import weakref

import numpy as np

from rsr_ros.core import polytopes
from rsr_ros.core.controller import SwitchedController
from rsr_ros.core.game import NO_ACTION
from rsr_ros.core.simplex import validate_distribution
from rsr_ros.domains.integrity import check_bundle
from rsr_ros.domains.recovery import load_recovery, TARGET
from rsr_ros.domains.service_robot import HERE, NONE, NOT_HERE
from rsr_ros.errors import BundleError, UsageError
from rsr_ros.runtime.battery import BATTERY_TIMEOUT, BatteryGate, READING_TOL
from rsr_ros.runtime.monitor import AbstractionMonitor, BREACH_TOLERANCE, remaining_distance

#: Nav2's default ``xy_goal_tolerance`` (m): nav2_controller's SimpleGoalChecker reports a
#: goal reached this far from it, so the runtime must accept arrivals at least this far.
NAV2_XY_GOAL_TOLERANCE = 0.25
#: Localisation error (m) allowed on top of the navigator's goal tolerance.
LOCALISATION_SLACK = 0.10
#: Default distance (m) within which the robot has arrived at its goal (a decision point).
ARRIVAL_TOLERANCE = NAV2_XY_GOAL_TOLERANCE + LOCALISATION_SLACK
#: A wait is overdue (a warning) after WAIT_FACTOR × the game's time for it + WAIT_SLACK s.
WAIT_FACTOR = 1.5
WAIT_SLACK = 10.0
#: The fastest drain (percent/s) the battery gate believes without confirmation: this factor
#: × the drain of driving at nav_speed (a robot may drive faster, a motor may stall).
DRAIN_RATE_MARGIN = 2.0
#: Default age (s) after which a belief counts as absent (0 = beliefs never expire).
BELIEF_TIMEOUT = 10.0


@dataclass(frozen=True)
class Goal:
    """A waypoint goal: index and name in the floor plan, its room, its map position (m)."""

    node: int
    name: str
    room: str       # room name, or the waypoint's name outside rooms ('dock')
    x: float
    y: float


@dataclass(frozen=True)
class Decision:
    """One game step, or the start choice (``kind == 'start'``, then e = a = -1, g' = g)."""

    time: float
    kind: str                   # 'step' or 'start'
    g: int
    e: int
    a: int
    g_next: int
    state: str                  # names of g, e, a, g' (for logs)
    input_name: str
    output_name: str
    state_next: str
    previous: int               # active strategy before the step, 0-based
    active: int                 # active strategy after the step, 0-based
    switched: bool
    reason: str
    goal: Goal
    p: tuple | None             # the belief θ/τ used (None: absent or stale)
    wait: 'Wait | None' = None  # what the runtime waits for after this decision
    domain: str | None = None   # start records only: the domain played (for rsr replay)

    def as_dict(self) -> dict:
        """JSON-able record (1-based strategy numbers as in the paper, as ``from``/``to``)."""
        d = asdict(self)
        if d['domain'] is None:
            del d['domain']
        d['from'], d['to'] = self.previous + 1, self.active + 1
        d['goal'] = asdict(self.goal)
        d['p'] = None if self.p is None else list(self.p)
        return d


@dataclass(frozen=True)
class Wait:
    """What the next step waits for: ``kind`` 'arrival' (at the goal), 'observation' (of a
    room), 'battery' (a level) or 'stuck'; ``target`` its waypoint / room / level; since
    when (s) and the game's time for it (``expected``, s: travel or charging time)."""

    kind: str
    target: str
    text: str
    since: float
    expected: float

    def limit(self) -> float:
        """Seconds after which the wait is overdue: WAIT_FACTOR × expected + WAIT_SLACK."""
        return WAIT_FACTOR * self.expected + WAIT_SLACK

    def overdue(self, now: float) -> bool:
        """The wait has lasted longer than the game's time for it allows (a warning)."""
        return self.kind != 'stuck' and now - self.since > self.limit()


@dataclass(frozen=True)
class Update:
    """What an input did: the decisions it triggered, or why it was ignored."""

    decisions: tuple = ()
    rejected: str | None = None     # the input was invalid and ignored (node: warning)
    notice: str | None = None       # something worth an info log (belief absent, ...)
    warning: str | None = None      # a breach episode began or an alarm (node: one warning)


@dataclass
class _Pending:
    seen: bool
    time: float


class MissionRuntime:
    """Tracks g from poses, battery readings and observations; runs θ/τ and the strategies.

    ``domain`` is a :class:`rsr_ros.domains.service_robot.ServiceRobot`, ``bundle`` a loaded
    :class:`rsr_ros.bundle.format.Bundle` made from that domain's game (same ``fingerprint``).
    """

    def __init__(self, bundle, domain, *, belief_timeout: float = BELIEF_TIMEOUT,
                 arrival_tolerance: float = ARRIVAL_TOLERANCE, now: float = 0.0,
                 battery_timeout: float = BATTERY_TIMEOUT, full_reading: float | None = None,
                 breach_tolerance: float = BREACH_TOLERANCE, reset_on_stay: bool = False,
                 restore_on_start: bool = False):
        check_bundle(domain, bundle)        # fingerprint, every strategy re-checked
        if list(bundle['labels']) != list(domain.labels):
            raise BundleError(f'bundle labels {bundle["labels"]} differ from the domain\'s '
                              f'candidate rooms {domain.labels}')
        self.domain, self.bundle = domain, bundle
        self.game, self.fp = domain.game, domain.floorplan
        self.labels = tuple(domain.labels)
        # reset_on_stay: θ's literal j = i reset (paper); default V stays full until a switch
        self.controller = SwitchedController.from_bundle(bundle, self.game, goal_names=tuple(
            bundle['game'].get('guarantee_names') or ()), reset_on_stay=reset_on_stay)
        self.C = bundle.C
        self.epsilon = bundle.get('epsilon') if bundle.get('assumption2', True) else None
        names = self.game.output_names
        self.CHARGE, self.STAY = names.index('charge'), names.index('stay')
        (self.node_of, self.level_of, self.phase_of, self.searched_of,
         self._anchor) = _state_tables(domain)
        self.reveal_room = np.asarray(domain.reveal_room)
        self.capacity = float(domain.battery.capacity)
        self.belief_timeout = float(belief_timeout)
        self.arrival_tolerance = float(arrival_tolerance)
        self.now = float(now)
        self.p: np.ndarray | None = None
        self.p_stamp: float | None = None
        self._stale_noticed = False
        self.pose: tuple[float, float] | None = None
        self.battery: float | None = None          # percent
        self.battery_level: int | None = None      # game level of the reading
        self.pending: dict[str, _Pending] = {}
        bat = domain.battery
        self.gate = BatteryGate(self.capacity, bat.charge_per_second, domain.battery_level,
                                timeout=battery_timeout, full_reading=full_reading,
                                drain_rate=DRAIN_RATE_MARGIN * bat.drain(domain.nav_speed))
        self.monitor = AbstractionMonitor(tolerance=breach_tolerance)
        #: the recovery game and strategy (None: a bundle older than the recovery key)
        self.recovery, self.recovery_strategy, self.recovery_win = \
            load_recovery(domain, bundle['recovery']) if 'recovery' in bundle else (None,) * 3
        self.recovering: int | None = None       # the waypoint recovery plays from, or None
        self.alarm: str | None = None            # why the safety alarm is raised
        self._move_key = None
        self._warnings: list[str] = []
        self._battery_stale_warned = False
        self._records = 0          # decisions recorded so far (keys the move under way)
        self.recovery_level = 0    # the recovery game's predicted level while recovering
        self.miss_bound_exceeded = 0   # looks the miss assumption forbids (counts reset)
        self.steps = 0
        #: re-anchors and alarms so far: the navigator must replan (re-send the goal) when
        #: this changes, even if the goal did not (a detour it keeps following)
        self.replans = 0
        self.waiting = ''          # what the next step waits for, in words
        self.need: tuple = ()      # the same as data: ('arrival', node), ('observation',
        #                            room), ('battery', level) or ('stuck', state)
        self.start: Decision | None = None
        self._goals: dict = {}     # (active, g, m) -> (room goal, next waypoint)
        #: a (re)started runtime anchors g to the first measurements (:meth:`_restore`)
        self.restore_pending = bool(restore_on_start)
        self.reset(domain.round_start)
        self._advance()     # no inputs yet: only fills in what the first step waits for

    @classmethod
    def from_files(cls, bundle_path: str | None = None, config_path: str | None = None,
                   **kw) -> 'MissionRuntime':
        """Load the domain from ``config_path`` and the bundle (default paths when None)."""
        from rsr_ros.bundle import format as bundles
        from rsr_ros.domains.service_robot import ServiceRobot
        domain = ServiceRobot.from_config(config_path)
        b = bundles.load(bundle_path or bundles.default_path(domain.name))
        return cls(b, domain, **kw)

    # -- state ---------------------------------------------------------------------------
    @staticmethod
    def _rest(d: dict, node: int) -> tuple:
        """A decoded state without its battery level, at waypoint ``node``."""
        return (int(node),) + tuple(sorted((k, _hashable(v)) for k, v in d.items()
                                           if k not in ('node', 'node_index', 'battery_level')))

    @property
    def counts(self) -> dict:
        """Breaches, re-anchors, recovery switches, alarms, recoveries, rejected readings."""
        c = dict(self.monitor.counts)
        c['rejected_readings'] = self.gate.rejected
        return c

    def diagnostics(self) -> list[tuple[str, str, str]]:
        """(name, 'OK' | 'WARN' | 'ERROR', why) for the battery input, the abstraction
        monitor and safety (ERROR while the alarm holds), for ``/diagnostics``."""
        safety = ('ERROR', f'SAFETY ALARM: {self.alarm}; recovery: {self.waiting}') \
            if self.alarm else ('OK', f'ρ{self.active + 1} at {self._state_text()}')
        w = self.wait
        wait = ('WARN' if w.overdue(self.now) else 'OK',
                f'{w.text} for {self.now - w.since:.1f} s (game: {w.expected:.1f} s)')
        return [('battery input', *self.gate.status(self.now)),
                ('abstraction', *self.monitor.status()), ('safety', *safety), ('wait', *wait)]

    @property
    def switcher(self):
        """θ/τ (:class:`~rsr_ros.core.switching.Switcher`) of the controller."""
        return self.controller.switcher

    @property
    def strategies(self) -> list:
        return self.controller.strategies

    @property
    def active(self) -> int:
        """The active strategy, 0-based."""
        return self.controller.active

    @property
    def memory(self) -> int:
        """The active strategy's memory."""
        return self.controller.memory

    def reset(self, g0: int) -> Decision:
        """Start at g0: τ's start choice for the current belief, strategy 1 without one."""
        self.g = int(g0)
        p = self.current_p()
        previous = self.controller.active
        d = self.controller.reset(self.g, p)
        self.started_without_belief = p is None
        self._refresh()
        self.start = self._record('start', self.g, -1, -1, self.g, previous,
                                  previous != self.active, d.reason, p)
        return self.start

    def use_strategy(self, strategy) -> Decision:
        """Play one given strategy from the current state (a policy without switching:
        a fixed uninformed strategy, or one re-synthesized for the current belief)."""
        self.controller = self.controller.with_fixed(strategy)
        self._goals.clear()        # cached goals belong to the strategies they came from
        return self.reset(self.g)

    def current_p(self) -> np.ndarray | None:
        """The belief θ/τ use now: None if there is none or it is older than the timeout."""
        if self.p is None:
            return None
        if self.belief_timeout > 0 and self.now - self.p_stamp > self.belief_timeout:
            return None
        return self.p

    @property
    def state(self) -> dict:
        """The decoded game state g (node, battery level, searched rooms, phase, reveal)."""
        return self.domain.decode(self.g)

    def bounds(self) -> tuple[float, float] | None:
        """Theorem 1 for the active strategy: (C[i]·p − ε, C[i]·p) if p ∈ S_i, else None."""
        p = self.current_p()
        if p is None or self.epsilon is None:
            return None
        if not self.switcher.chooser.members(p)[self.active]:
            return None
        return polytopes.bounds(self.C, self.active, p, float(self.epsilon))

    def _goal(self, node: int) -> Goal:
        x, y = (float(v) for v in self.fp.positions[node])
        name = self.fp.node_names[node]
        region = self.fp.region_of((x, y))
        room = name if region in (None, 'corridor') else region
        return Goal(int(node), name, room, x, y)

    def _refresh(self) -> None:
        """Recompute the room goal and the next waypoint from (g, m, active) (memoised)."""
        if self.recovering is not None:
            self._refresh_recovery()
            return
        key = (self.active, self.g, self.memory)
        if key in self._goals:
            self.goal, self.next_waypoint, self.goal_time, self.goal_state = self._goals[key]
            return
        strategy = self.strategies[self.active]
        s, m = self.g, self.memory
        self.goal_time = 0.0                            # the game's time to the goal (s)
        for _ in range(self.game.num_states + 1):       # roll forward with input none
            if self.reveal_room[s] >= 0:
                break                                   # a reveal at a candidate's look pose
            a, m2 = strategy.move(m, s, NONE)
            if a in (NO_ACTION, self.CHARGE, self.STAY):
                break                                   # charging at the dock, or stuck
            self.goal_time += float(self.domain.cost[s, NONE, a])
            s, m = int(self.game.delta[s, NONE, a]), m2
        self.goal = self._goal(int(self.node_of[s]))
        self.goal_state = s                             # the game's state on arrival
        e = NONE if self.reveal_room[self.g] < 0 else -1
        a = strategy.move(self.memory, self.g, NONE)[0] if e == NONE else NO_ACTION
        nxt = self.g if a == NO_ACTION else int(self.game.delta[self.g, NONE, a])
        self.next_waypoint = self._goal(int(self.node_of[nxt]))
        if s != self.g and self.node_of[s] == self.node_of[self.g]:
            # a look again after a miss: the robot must leave the look pose and come back
            # (a look is made on arrival), so the goal is the way out first
            self.goal, self.goal_state = self.next_waypoint, nxt
            self.goal_time = float(self.domain.cost[self.g, NONE, a])    # the way out only
        self._goals[key] = (self.goal, self.next_waypoint, self.goal_time, self.goal_state)

    def _refresh_recovery(self) -> None:
        """While recovering: the goal is the dock, the next waypoint the strategy's move."""
        rg = self.recovery
        self.goal, self.goal_time, self.goal_state = self._goal(rg.dock), 0.0, None
        plays = None if self.recovering == rg.dock else \
            self._recovery_path(self.recovering, self.recovery_level)
        nxt = plays[0][2] // (rg.top + 1) if plays else self.recovering
        self.next_waypoint = self._goal(nxt)

    def _record(self, kind, g, e, a, g_next, previous, switched, reason, p) -> Decision:
        names = self.game
        self._records += 1
        return Decision(
            self.now, kind, int(g), int(e), int(a), int(g_next), names.state_name(g),
            names.input_names[e] if e >= 0 else '', names.output_names[a] if a >= 0 else '',
            names.state_name(g_next), int(previous), int(self.active), bool(switched), reason,
            self.goal, None if p is None else tuple(float(v) for v in p), self._wait_after(),
            self.domain.name if kind == 'start' else None)

    def _wait_after(self) -> Wait:
        """A decision was just taken: a new wait starts now."""
        self._since = self.now
        return self.wait

    @property
    def wait(self) -> Wait:
        """What the step from g waits for (:class:`Wait`), whether or not it is satisfied."""
        g, since = self.g, self._since
        room = int(self.reveal_room[g])
        if room >= 0:
            name = self.labels[room]
            return Wait('observation', name, f'observation of {name}', since, 0.0)
        if self.recovering is not None:
            return Wait('arrival', TARGET, self.waiting, since, self.goal_time)
        a, _ = self.controller.peek(g, NONE)
        if a == NO_ACTION:
            return Wait('stuck', self.game.state_name(g), f'nothing: ρ{self.active + 1} has '
                        f'no action at {self.game.state_name(g)}', since, 0.0)
        if a == self.CHARGE:
            need = int(self.level_of[int(self.game.delta[g, NONE, a])])
            percent = need * self.domain.battery.resolution
            return Wait('battery', str(need), f'battery level {need} ({percent:g} %)', since,
                        float(self.domain.cost[g, NONE, a]))
        return Wait('arrival', self.goal.name, f'arrival at {self.goal.name}', since,
                    self.goal_time)

    def status(self) -> dict:
        """What the runtime waits for now, for ``/diagnostics`` (JSON-able)."""
        w = self.wait
        return {'waiting': w.text, 'wait_kind': w.kind, 'wait_target': w.target,
                'waiting_s': self.now - w.since, 'expected_s': w.expected,
                'overdue': w.overdue(self.now), 'goal': self.goal.name, 'state':
                self.game.state_name(self.g)}

    def _time(self, now) -> None:
        if now is not None:
            now = float(now)
            if math.isfinite(now):
                self.now = now

    # -- inputs ----------------------------------------------------------------------------
    def on_belief(self, p, stamp: float | None = None, labels=None) -> Update:
        """A belief over the candidate rooms: a {room: prob} dict, or values (+ labels)."""
        self._time(stamp)
        if isinstance(p, dict):
            labels, p = list(p.keys()), list(p.values())
        try:
            values = np.asarray(p, dtype=float)
        except (TypeError, ValueError):
            return Update(rejected=f'belief {str(p)[:60]} is not a vector of numbers')
        if labels is not None:
            labels = [str(x) for x in labels]
            if sorted(labels) != sorted(self.labels) or len(labels) != values.size:
                return Update(rejected=f'belief labels {labels} do not match the '
                                       f"bundle's rooms {list(self.labels)}")
            if values.ndim != 1:
                return Update(rejected=f'belief {str(p)[:60]} is not a flat vector')
            values = values[[labels.index(r) for r in self.labels]]
        try:
            values = validate_distribution(values, len(self.labels), 'belief')
        except UsageError as exc:
            return Update(rejected=str(exc))
        notice = None
        if self.p is None:
            notice = f'first belief p = {_fmt(values, self.labels)}'
        elif self.current_p() is None:
            notice = f'belief back: p = {_fmt(values, self.labels)}'
        self.p, self.p_stamp = values, self.now
        self._stale_noticed = False
        decisions = []
        if self.started_without_belief and self.steps == 0 and (
                self.pose is None or self._at(int(self.node_of[self.g]))):
            # τ's real start choice, while the robot is still where the round starts (it
            # may be driving to strategy 1's first room already: no step is taken before)
            decisions.append(self.reset(self.g))
        decisions += self._advance()
        return self._update(decisions, notice=notice)

    def on_pose(self, x: float, y: float, now: float | None = None) -> Update:
        """The robot's position in the map frame (m)."""
        self._time(now)
        try:
            x, y = float(x), float(y)
        except (TypeError, ValueError):
            return Update(rejected=f'pose ({x!r}, {y!r}) is not a pair of numbers')
        if not (math.isfinite(x) and math.isfinite(y)):
            return Update(rejected=f'pose ({x}, {y}) is not finite')
        if self.fp.region_of((x, y)) is None:
            return Update(rejected=f'pose ({x:.2f}, {y:.2f}) m is outside the floor plan')
        self.pose = (x, y)
        decisions = self._advance()
        self._check_projection(decisions)
        return self._update(decisions, self.monitor.progress(self.now, self.pose,
                                                             self._state_text()))

    def on_battery(self, percent: float, now: float | None = None,
                   stamp: float | None = None) -> Update:
        """A battery reading in percent of capacity (0..100); ``stamp``: the reading's own
        time (its header), for the charge-rate check (default: the receive time)."""
        self._time(now)
        reason = self.gate.offer(percent, self.now, stamp, docked=self._at(self.domain.dock))
        if reason is not None:
            return Update(rejected=reason)
        r = self.gate.last
        self.battery, self.battery_level = r.percent, self.gate.level(r.percent)
        self._battery_stale_warned = False
        return self._update(self._advance())

    def on_observation(self, room: str, seen: bool, now: float | None = None) -> Update:
        """A look into ``room``: the human seen there or not (the reveal of the game)."""
        self._time(now)
        if room not in self.labels:
            return Update(rejected=f'unknown room {str(room)[:40]!r} (candidate rooms: '
                                   f'{", ".join(self.labels)})')
        phase, searched = self.phase_of[self.g], self.searched_of[self.g]
        if phase != 'SEARCH':
            return Update(rejected=f'observation of {room} ignored: not searching '
                                   f'(phase {phase})')
        if room in searched:
            return Update(rejected=f'observation of {room} ignored: already searched '
                                   f'this round')
        self.pending[room] = _Pending(bool(seen), self.now)
        return self._update(self._advance())

    def tick(self, now: float) -> Update:
        """Advance the clock: a belief older than ``belief_timeout`` becomes absent; a move
        is checked against its progress timeout."""
        self._time(now)
        breaches = self.monitor.progress(self.now, None, self._state_text())
        stale = self.gate.stale_for(self.now)
        if stale is not None and not self._battery_stale_warned:
            self._battery_stale_warned = True
            self._warnings.append(
                f'battery reading expired ({self.gate.timeout:g} s battery_timeout): no '
                f'charge is certified and no move checked until fresh readings arrive')
        if self.p is not None and self.current_p() is None and not self._stale_noticed:
            self._stale_noticed = True
            return self._update((), breaches, notice=(
                f'belief is {self.now - self.p_stamp:.1f} s old '
                f'(> belief_timeout {self.belief_timeout:g} s): '
                f'treated as absent, keeping ρ{self.active + 1}'))
        return self._update((), breaches)

    def _update(self, decisions, breaches=(), notice=None) -> Update:
        """An Update with one warning per newly opened breach episode (and the alarm)."""
        warn = [f'{b.kind} breach: {b.reason}' for b in breaches if b.new_episode]
        warn += self._warnings
        self._warnings = []
        return Update(tuple(decisions), notice=notice, warning='; '.join(warn) or None)

    def _state_text(self) -> str:
        if self.recovering is not None:
            return f'{self.fp.node_names[self.recovering]} (recovery)'
        return self.game.state_name(self.g)

    def feed(self, kind: str, now: float, *args) -> Update:
        """Dispatch a logged input: ('belief', t, p[, labels]), ('pose', t, x, y),
        ('battery', t, percent), ('observation', t, room, seen), ('tick', t)."""
        if kind == 'belief':
            return self.on_belief(args[0], now, *args[1:])
        if kind == 'pose':
            return self.on_pose(*args, now=now)
        if kind == 'battery':
            return self.on_battery(args[0], now, *args[1:])
        if kind == 'observation':
            return self.on_observation(*args, now=now)
        if kind == 'tick':
            return self.tick(now)
        return Update(rejected=f'unknown input kind {kind!r}')

    # -- stepping ----------------------------------------------------------------------------
    def _at(self, node: int) -> bool:
        """The pose is within ``arrival_tolerance`` of waypoint ``node`` (whichever waypoint
        is nearest: 0.24 m short of the dock, R7_corridor is nearer, yet the robot is there)."""
        if self.pose is None:
            return False
        return float(np.hypot(*(self.fp.positions[node] - self.pose))) <= self.arrival_tolerance

    def _advance(self) -> list[Decision]:
        """Take every step the inputs so far allow; return their decisions."""
        out = []
        if self.restore_pending and not self._restore(out):
            return out
        for _ in range(self.game.num_states):
            if self.recovering is not None:
                if not self._recover(out):
                    break
                continue
            if self.alarm and self.recovery is None:
                break                   # no recovery strategy: the alarm holds the robot
            g = self.g
            room = int(self.reveal_room[g])
            if room >= 0:
                obs = self.pending.get(self.labels[room])
                if obs is None:
                    self.waiting = f'observation of {self.labels[room]}'
                    self._wait(('observation', self.labels[room]))
                    break
                e = HERE if obs.seen else NOT_HERE
                if not self.domain.spec.env_safe[g, e] and self._miss_bound_exceeded(out, g, e):
                    continue
            else:
                e = NONE
            a, _ = self.controller.peek(g, e)
            if a == NO_ACTION:
                if self.need != ('stuck', g) and self._on_stuck(out, g):
                    continue
                self.waiting = (f'nothing: ρ{self.active + 1} has no action at '
                                f'{self.game.state_name(g)} (not in its winning region)')
                self._wait(('stuck', g))
                break
            g_next = int(self.game.delta[g, e, a])
            if a == self.CHARGE:
                need = int(self.level_of[g_next])
                certified = self.gate.certified_level(self.now)
                if certified is None or certified < need:
                    percent = need * self.domain.battery.resolution
                    self.waiting = (f'battery level {need} ({percent:g} %), certified by '
                                    f'consistent docked readings')
                    self._wait(('battery', need))
                    break
            elif a != self.STAY:
                node = self.goal.node       # a decision point: every move up to it steps
                if not self._at(node):      # on arrival there (passing waypoints: optional)
                    self.waiting = f'arrival at {self.fp.node_names[node]}'
                    self._wait(('arrival', node), int(self.node_of[g]), self.goal_time)
                    break
            out.append(self._step(g, e))
            if a not in (self.CHARGE, self.STAY) and self.node_of[g_next] == node:
                self._check_arrival(out)    # the move to the decision point completed
            if g_next == g:     # a self-loop (charging when full): one step per input
                break
        return out

    def _wait(self, need: tuple, src: int | None = None, expected: float = 0.0) -> None:
        """Record what the next step waits for; a move to wait for starts its clock."""
        self.need = need
        if need[0] != 'arrival':
            self.monitor.end_move()
            self._move_key = None
            return
        key = (self._records, need[1])
        if key != self._move_key:
            self._move_key = key
            self.monitor.begin_move(self.now, self.fp.positions[self.fp.path(src, need[1])],
                                    expected)

    # -- the robot contract: monitor, re-anchor, recovery ------------------------------------
    def _check_arrival(self, out: list) -> None:
        """A move completed: measured battery ≥ the game's level of g' (the monitor)."""
        r = self.gate.measured(self.now)
        game = float(self.level_of[self.g]) * self.domain.battery.resolution
        b = self.monitor.arrival(self.now, self.game.state_name(self.g), game,
                                 None if r is None else r.percent)
        if b is None:
            return
        if b.new_episode:
            self._warnings.append(f'battery breach: {b.reason}')
        # the record names levels, not the reading: a replay has the same level at the
        # arrival, not always the same last reading
        level = self.gate.level(r.percent)
        self._reanchor(out, level, (f'battery breach: measured level {level} < game level '
                                    f'{self.level_of[self.g]} at '
                                    f'{self.game.state_name(self.g)}'))

    def _check_projection(self, out: list) -> None:
        """Mid-move: the measured battery must cover the rest of the move at the game's rates
        and arrive at the goal's level (the monitor's ``projected``).  On a breach, re-anchor
        at the pose (:meth:`_reanchor_at_pose`) while the robot can still turn back."""
        if self.need[:1] != ('arrival',):
            return
        r = self.gate.measured(self.now)
        if r is None:
            return
        if self.recovering is not None:
            self._check_recovery_projection(out, r.percent)
            return
        if self.alarm or self.goal_state is None:
            return
        src, goal = int(self.node_of[self.g]), int(self.need[1])
        path = self.fp.positions[self.fp.path(src, goal)]
        rest = self.domain.battery.drain(remaining_distance(self.pose, path))
        game = float(self.level_of[self.goal_state]) * self.domain.battery.resolution
        b = self.monitor.projected(self.now, self.game.state_name(self.goal_state), game,
                                   r.percent, rest)
        if b is None:
            return
        if b.new_episode:
            self._warnings.append(f'battery breach: {b.reason}')
        self._reanchor_at_pose(out, r.percent, f'battery breach mid-move: {b.reason}')

    def _check_recovery_projection(self, out: list, percent: float) -> None:
        """While recovering: the same projection against the recovery strategy's level at
        the dock; on a breach the recovery restarts from the pose's nearest waypoint and the
        measured level less the way there (and the navigator replans)."""
        rg, node = self.recovery, self.recovering
        plays = self._recovery_path(node, self.recovery_level)
        if not plays:
            return
        L = rg.top + 1
        path = self.fp.positions[[node] + [r2 // L for _, _, r2 in plays]]
        rest = self.domain.battery.drain(remaining_distance(self.pose, path))
        dock = rg.game.state_name(plays[-1][2])
        b = self.monitor.projected(self.now, f'{dock} (recovery)',
                                   (plays[-1][2] % L) * rg.resolution, percent, rest)
        if b is None:
            return
        if b.new_episode:
            self._warnings.append(f'battery breach (recovery): {b.reason}')
        n, _ = self._pose_anchor(percent)
        d = float(np.hypot(*(self.fp.positions[n] - self.pose)))
        level = math.floor((max(0.0, percent - self.domain.battery.drain(d)) + READING_TOL)
                           / rg.resolution)
        self.recovering, self.recovery_level = n, min(level, rg.top)
        self.replans += 1
        self._refresh()
        out.append(self._record('recovery', self.g, -1, -1, self.g, self.active, False,
                                f'recovery re-anchored mid-move to '
                                f'{rg.game.state_name(rg.state(n, level))}: {b.reason}',
                                self.current_p()))

    def _pose_anchor(self, percent: float) -> tuple[int, int]:
        """(the pose's nearest waypoint, the game level of ``percent`` less the drain of
        getting there): where and how full the game may say the robot is."""
        node = self.fp.nearest_node(self.pose)
        if node is None:
            node = int(np.argmin(np.linalg.norm(self.fp.positions - self.pose, axis=1)))
        d = float(np.hypot(*(self.fp.positions[node] - self.pose)))
        return int(node), self.gate.level(max(0.0, percent - self.domain.battery.drain(d)))

    def _reanchor_at_pose(self, out: list, percent: float, why: str) -> bool:
        """Re-anchor g to the pose's nearest waypoint (this round's knowledge kept) and the
        measured level less the way there."""
        node, level = self._pose_anchor(percent)
        d = dict(self.domain.decode(self.g))
        if node != d['node_index']:
            d['reveal'] = 'none'        # a reveal belongs to its look pose
            d['phase'] = 'SEARCH' if d['phase'] == 'SEARCH' else 'RETURN'
        return self._reanchor(out, level, why, node=node, rest=self._rest(d, node))

    def _on_stuck(self, out: list, g: int) -> bool:
        """The active strategy has no action at g: a breach; re-anchor or raise the alarm."""
        why = (f'ρ{self.active + 1} has no action at {self.game.state_name(g)} (outside its '
               f'winning region)')
        b = self.monitor.stuck(self.now, self.game.state_name(g), why)
        if b.new_episode:
            self._warnings.append(f'stuck: {why}')
        level = int(self.level_of[g])
        measured = self.gate.measured_level(self.now)
        return self._reanchor(out, level if measured is None else min(level, measured),
                              f'stuck: {why}')

    def _anchored(self, rest: tuple, level: int) -> int | None:
        """The game state with ``rest`` at the highest level ≤ ``level`` (real ≥ game)."""
        levels = self._anchor.get(rest, {})
        below = [lv for lv in levels if lv <= level]
        return levels[max(below)] if below else None

    def _winners(self, s: int) -> list[int]:
        """The strategies whose W_j contains s (a fixed controller: the game's W)."""
        if self.controller.fixed:
            return [0] if self.domain.win[s] else []
        return [int(j) for j in np.flatnonzero(self.switcher.tables.winners[s])]

    def _choose(self, s: int, wins: list[int]) -> int:
        """The strategy to continue with at s: the active one if it wins, else τ's."""
        if self.active in wins:
            return self.active
        p = self.current_p()
        if p is not None and not self.controller.fixed:
            j, _ = self.switcher.region(s, p)
            if j is not None:
                return int(j)
        return wins[0]

    def _switch(self, out: list, s: int, j: int, kind: str, reason: str) -> None:
        g, previous = self.g, self.active
        self.g = s
        self.replans += 1
        d = self.controller.switch_to(j, reason)
        self.monitor.unstuck()
        self._refresh()
        out.append(self._record(kind, g, -1, -1, s, previous, d.switched, reason,
                                self.current_p()))

    def _reanchor(self, out: list, level: int, why: str, node: int | None = None,
                  rest: tuple | None = None) -> bool:
        """Move g to the measured level (at waypoint ``node`` with the rest of the state
        ``rest``, when given; default g's); continue with a ρ_j winning there (a recovery
        switch) or raise the safety alarm and start the recovery strategy from ``node``.
        True if the runtime's state changed."""
        if rest is None:
            d = self.domain.decode(self.g)
            rest = self._rest(d, d['node_index'] if node is None else node)
        s = self._anchored(rest, level)
        wins = [] if s is None else self._winners(s)
        self.monitor.counts['reanchors'] += 1
        if wins:
            j = self._choose(s, wins)
            self.monitor.counts['recovery_switches'] += 1
            self._switch(out, s, j, 'reanchor', (
                f'{why}; re-anchored to {self.game.state_name(s)} ∈ W_{j + 1}: recovery '
                f'switch to ρ{j + 1} (initial memory)'))
            return True
        where = 'no game state' if s is None else f'{self.game.state_name(s)} in no W_j'
        self.alarm = f'{why}; re-anchored at level {level}: {where}'
        self.monitor.counts['alarms'] += 1
        self.replans += 1
        self._warnings.append(f'SAFETY ALARM: {self.alarm}; playing the recovery strategy '
                              f'to the dock')
        node = int(self.node_of[self.g]) if node is None else int(node)
        if self.recovery is None:
            self.waiting = ('nothing: the bundle has no recovery strategy (re-run `rsr '
                            'synth`): holding position')
            self._wait(('stuck', self.g))
            out.append(self._record('alarm', self.g, -1, -1, self.g, self.active, False,
                                    f'SAFETY ALARM: {self.alarm}', self.current_p()))
            return False
        self.recovering = node
        self.recovery_level = self.recovery.top
        self.recovery_level = min(self._physical_level(), int(level))
        self._refresh()
        out.append(self._record('alarm', self.g, -1, -1, self.g, self.active, False,
                                f'SAFETY ALARM: {self.alarm}', self.current_p()))
        return True

    def _physical_level(self) -> int:
        """The recovery game's level at a waypoint: the fresh reading (floor), never above
        the prediction ``recovery_level``."""
        r = self.gate.measured(self.now)
        if r is None:
            return self.recovery_level
        res = self.recovery.resolution
        return min(self.recovery_level, math.floor((r.percent + READING_TOL) / res))

    def _recovery_path(self, node: int, level: int) -> list[tuple[int, int, int]]:
        """The recovery strategy's play from (node, level) to the dock: [(r, a, r')];
        None if it has no action on the way (outside the dock attractor)."""
        rg, st = self.recovery, self.recovery_strategy
        r, out = rg.state(node, level), []
        for _ in range(len(rg.names)):
            if r // (rg.top + 1) == rg.dock:
                return out
            a = int(st.action[st.initial_memory, r, 0])
            if a == NO_ACTION:
                return None
            r2 = int(rg.game.delta[r, 0, a])
            out.append((r, a, r2))
            r = r2
        return None

    def _recover(self, out: list) -> bool:
        """Recovery steps toward the dock (on arrival at any waypoint of the recovery path),
        or the end of recovery at the dock; False: waiting."""
        rg, node = self.recovery, self.recovering
        if node == rg.dock:
            if self._resume(out):
                return True
            self.waiting = ('recovery: docked, charging until the measured state lies in a '
                            "mission strategy's winning region")
            self._wait(('battery', int(self.level_of[self.domain.round_start])))
            return False
        level = self.recovery_level         # at ``node``: re-anchored on arrival there
        plays = self._recovery_path(node, level)
        if not plays:
            return self._best_effort(out, node, level)
        L = rg.top + 1
        nodes = [r2 // L for _, _, r2 in plays]
        reached = [k for k, n in enumerate(nodes) if self._at(n)]
        if not reached:
            self.waiting = f'arrival at {TARGET} (recovery)'
            self.goal_time = sum(self.fp.edge_length(r // L, r2 // L)
                                 for r, _, r2 in plays) / self.domain.nav_speed
            self._wait(('arrival', rg.dock), node, self.goal_time)
            return False
        for r, a, r2 in plays[:reached[-1] + 1]:
            self.recovering, self.recovery_level = r2 // L, r2 % L
            if r2 == plays[reached[-1]][2]:
                self.recovery_level = self._physical_level()    # re-anchored on arrival
            self.steps += 1
            self._refresh()
            out.append(self._record('recovery', self.g, -1, a, self.g, self.active, False,
                                    f'recovery: {rg.game.state_name(r)} → '
                                    f'{rg.game.state_name(r2)} (attractor to the dock)',
                                    self.current_p()))
        self.monitor.arrival(self.now, rg.game.state_name(r2), 0.0, None)
        return True

    def _best_effort(self, out: list, node: int, level: int) -> bool:
        """Outside the recovery attractor: no guarantee is left, but the battery below the
        game's empty level (``battery.reserve``) may still carry the robot: drive the
        shortest way to the dock, re-anchoring on every waypoint reached (the recovery
        strategy takes over again where it wins).  False: waiting."""
        rg = self.recovery
        self.waiting = (f'arrival at {TARGET} (best effort: recovery has no safe way to the '
                        f'dock from {rg.game.state_name(rg.state(node, level))}, outside its '
                        f'attractor)')
        path = self.fp.path(node, rg.dock)
        reached = [n for n in path[1:] if self._at(n)]
        if not reached:
            self.goal_time = self.fp.distance[node, rg.dock] / self.domain.nav_speed
            self._wait(('arrival', rg.dock), node, self.goal_time)
            return False
        r = self.gate.measured(self.now)
        n = reached[-1]
        if r is not None:
            level = math.floor((r.percent + READING_TOL) / rg.resolution)
        self.recovering, self.recovery_level = n, min(int(level), rg.top)
        self.steps += 1
        self._refresh()
        out.append(self._record('recovery', self.g, -1, -1, self.g, self.active, False,
                                f'recovery (best effort, outside the attractor): '
                                f'{rg.game.state_name(rg.state(node, level))} → '
                                f'{rg.game.state_name(rg.state(n, self.recovery_level))}',
                                self.current_p()))
        return True

    def _resume(self, out: list) -> bool:
        """At the dock: re-anchor into the mission game with the certified level when a
        W_j contains the state (this round's knowledge kept, else a fresh round)."""
        level = self.gate.certified_level(self.now)
        if level is None:
            return False
        dock = self.domain.dock
        d = dict(self.domain.decode(self.g))
        if 'reveal' in d:
            d['reveal'] = 'none'
        for rest in (self._rest(d, dock),
                     self._rest(self.domain.decode(self.domain.round_start), dock)):
            s = self._anchored(rest, level)
            wins = [] if s is None else self._winners(s)
            if wins:
                j = self._choose(s, wins)
                self.recovering, alarm, self.alarm = None, self.alarm, None
                self.monitor.counts['recoveries'] += 1
                self._switch(out, s, j, 'reanchor', (
                    f'recovery complete at the dock (alarm: {alarm}); re-anchored to '
                    f'{self.game.state_name(s)} ∈ W_{j + 1}: ρ{j + 1} (initial memory)'))
                return True
        return False

    def _restore(self, out: list) -> bool:
        """A (re)started runtime: anchor g to the first pose and fresh battery reading.

        The runtime starts at the round start (docked, full).  A switcher restarted mid-round
        must not believe that: once a pose and a fresh reading are known, g becomes the state
        at the pose's nearest waypoint with the measured level and this round's knowledge
        reset (nothing searched: a conservative restart of the search), played by a ρ_j
        winning there, else the safety alarm and the recovery strategy.  Away from the round
        start's waypoint no step is taken before a reading arrives.  False: waiting.
        """
        if self.pose is None or self.steps:
            self.restore_pending = self.pose is None and not self.steps
            return True
        at_start = self._at(int(self.node_of[self.g]))
        r = self.gate.measured(self.now)
        if r is None:
            if at_start:
                return True             # docked: the round start holds until a reading
            self.waiting = 'a battery reading to restore the game state from (restart)'
            self._wait(('restore',))
            return False
        self.restore_pending = False
        if at_start and self.gate.level(r.percent) >= self.level_of[self.g]:
            return True                 # where the round starts: nothing to restore
        node, level = self._pose_anchor(r.percent)
        self.monitor.counts['restores'] += 1
        fresh = self._rest(self.domain.decode(self.domain.round_start), node)
        self._reanchor(out, level, f'restart: restored from the measurements (nearest '
                                   f'waypoint {self.fp.node_names[node]}, battery level '
                                   f'{level} less the way there, knowledge reset)', node=node,
                       rest=fresh)
        return True

    def _miss_bound_exceeded(self, out: list, g: int, e: int) -> bool:
        """A `not_here` the game's miss assumption forbids (the last room that may hold the
        human missed more than ``max_misses`` times): follow δ's reset edge to the same pose
        with this round's look counts cleared and restart θ/τ there (a ``start`` record
        inside the round, counted in ``miss_bound_exceeded``).  False if the game has no
        such edge (perfect sensing) or its target is not winning."""
        s = int(self.game.delta[g, e, self.STAY])
        if s == g or not self.domain.win[s]:
            return False
        self.pending.pop(self.labels[int(self.reveal_room[g])], None)
        self.miss_bound_exceeded += 1
        out.append(self.reset(s))
        return True

    def _step(self, g, e) -> Decision:
        if e != NONE:
            self.pending.pop(self.labels[int(self.reveal_room[g])], None)
        p = self.current_p()      # None: τ has no region, θ keeps ρ_i (§IV-B)
        previous = self.active
        step = self.controller.step(g, e, p)
        a, g_next, switched, reason = (step.action, step.g_next, step.decision.switched,
                                       step.decision.reason)
        self.g = g_next
        self.steps += 1
        if self.phase_of[g_next] != 'SEARCH' or g_next == self.domain.round_start:
            self.pending.clear()        # a round ended: no observation carries over
        self._refresh()
        return self._record('step', g, e, a, g_next, previous, switched, reason, p)


#: Per-domain state tables: decoding 10⁵ states takes seconds, and a runtime restarted on the
#: same domain object (the fault campaign's switcher restarts) reuses them.
_TABLES: 'weakref.WeakKeyDictionary' = weakref.WeakKeyDictionary()


def _state_tables(domain) -> tuple:
    """(node, level, phase, searched per state; (node, rest of the state) -> {level: s})."""
    tables = _TABLES.get(domain)
    if tables is None:
        info = [domain.decode(s) for s in range(domain.game.num_states)]
        anchor = {}
        for s, d in enumerate(info):
            anchor.setdefault(MissionRuntime._rest(d, d['node_index']), {})[
                d['battery_level']] = s
        tables = _TABLES[domain] = (np.array([d['node_index'] for d in info]),
                                    np.array([d['battery_level'] for d in info]),
                                    [d['phase'] for d in info],
                                    [d['searched'] for d in info], anchor)
    return tables


def _hashable(v):
    """A decoded state field as a hashable value (dicts and lists become sorted tuples)."""
    if isinstance(v, dict):
        return tuple(sorted((k, _hashable(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple)):
        return tuple(_hashable(x) for x in v)
    if isinstance(v, set):
        return frozenset(v)
    return v


def _fmt(values, labels) -> str:
    return ', '.join(f'{r}={v:.3f}' for r, v in zip(labels, values))
