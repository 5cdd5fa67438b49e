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
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import math

import numpy as np

from rsr_ros.core import polytopes
from rsr_ros.core.controller import SwitchedController
from rsr_ros.core.game import NO_ACTION
from rsr_ros.core.simplex import validate_distribution
from rsr_ros.domains.service_robot import HERE, NONE, NOT_HERE
from rsr_ros.errors import BundleError, UsageError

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
#: Default age (s) after which a belief counts as absent (0 = beliefs never expire).
BELIEF_TIMEOUT = 10.0
#: A battery reading may exceed the capacity by this much (percent) before it is rejected.
BATTERY_SLACK = 1.0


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

    def as_dict(self) -> dict:
        """JSON-able record (1-based strategy numbers as in the paper, as ``from``/``to``)."""
        d = asdict(self)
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
                 reset_on_stay: bool = False):
        have, want = bundle['game'].get('fingerprint'), domain.fingerprint()
        if have != want:
            raise BundleError(f'bundle game.fingerprint {str(have)[:12]} does not match the '
                              f'domain game {want[:12]} (re-run `rsr synth`)')
        if list(bundle['labels']) != list(domain.labels):
            raise BundleError(f'bundle labels {bundle["labels"]} differ from the domain\'s '
                              f'candidate rooms {domain.labels}')
        self.domain, self.bundle = domain, bundle
        self.game, self.fp = domain.game, domain.floorplan
        self.labels = tuple(domain.labels)
        self.controller = SwitchedController.from_bundle(bundle, self.game, goal_names=tuple(
            bundle['game'].get('guarantee_names') or ()), reset_on_stay=reset_on_stay)
        self.C = bundle.C
        self.epsilon = bundle.get('epsilon') if bundle.get('assumption2', True) else None
        names = self.game.output_names
        self.CHARGE, self.STAY = names.index('charge'), names.index('stay')
        S = self.game.num_states
        info = [domain.decode(s) for s in range(S)]
        self.node_of = np.array([d['node_index'] for d in info])
        self.level_of = np.array([d['battery_level'] for d in info])
        self.phase_of = [d['phase'] for d in info]
        self.searched_of = [d['searched'] for d in info]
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
        self.miss_bound_exceeded = 0   # looks the miss assumption forbids (counts reset)
        self.steps = 0
        self.waiting = ''          # what the next step waits for, in words
        self.need: tuple = ()      # the same as data: ('arrival', node), ('observation',
        #                            room), ('battery', level) or ('stuck', state)
        self.start: Decision | None = None
        self._goals: dict = {}     # (active, g, m) -> (room goal, next waypoint)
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
        key = (self.active, self.g, self.memory)
        if key in self._goals:
            self.goal, self.next_waypoint, self.goal_time = self._goals[key]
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
        e = NONE if self.reveal_room[self.g] < 0 else -1
        a = strategy.move(self.memory, self.g, NONE)[0] if e == NONE else NO_ACTION
        nxt = self.g if a == NO_ACTION else int(self.game.delta[self.g, NONE, a])
        self.next_waypoint = self._goal(int(self.node_of[nxt]))
        if s != self.g and self.node_of[s] == self.node_of[self.g]:
            # a look again after a miss: the robot must leave the look pose and come back
            # (a look is made on arrival), so the goal is the way out first
            self.goal = self.next_waypoint
        self._goals[key] = (self.goal, self.next_waypoint, self.goal_time)

    def _record(self, kind, g, e, a, g_next, previous, switched, reason, p) -> Decision:
        names = self.game
        return Decision(
            self.now, kind, int(g), int(e), int(a), int(g_next), names.state_name(g),
            names.input_names[e] if e >= 0 else '', names.output_names[a] if a >= 0 else '',
            names.state_name(g_next), int(previous), int(self.active), bool(switched), reason,
            self.goal, None if p is None else tuple(float(v) for v in p), self._wait_after())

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
        if self.started_without_belief and self.steps == 0:
            decisions.append(self.reset(self.g))        # τ's real start choice
        decisions += self._advance()
        return Update(tuple(decisions), notice=notice)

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
        return Update(tuple(self._advance()))

    def on_battery(self, percent: float, now: float | None = None) -> Update:
        """A battery reading in percent of capacity (0..100)."""
        self._time(now)
        try:
            percent = float(percent)
        except (TypeError, ValueError):
            return Update(rejected=f'battery {percent!r} is not a number')
        if not math.isfinite(percent) or not 0.0 <= percent <= self.capacity + BATTERY_SLACK:
            return Update(rejected=f'battery {percent} % is not in 0..{self.capacity:g} %')
        self.battery, self.battery_level = percent, self.domain.battery_level(percent)
        decisions = tuple(self._advance())
        game = int(self.level_of[self.g])
        if self.battery_level < game and not decisions:
            return Update(notice=f'measured battery level {self.battery_level} is below the '
                                 f"game's {game} (the abstraction should be conservative)")
        return Update(decisions)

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
        return Update(tuple(self._advance()))

    def tick(self, now: float) -> Update:
        """Advance the clock: a belief older than ``belief_timeout`` becomes absent."""
        self._time(now)
        if self.p is not None and self.current_p() is None and not self._stale_noticed:
            self._stale_noticed = True
            return Update(notice=f'belief is {self.now - self.p_stamp:.1f} s old '
                                 f'(> belief_timeout {self.belief_timeout:g} s): '
                                 f'treated as absent, keeping ρ{self.active + 1}')
        return Update()

    def feed(self, kind: str, now: float, *args) -> Update:
        """Dispatch a logged input: ('belief', t, p[, labels]), ('pose', t, x, y),
        ('battery', t, percent), ('observation', t, room, seen), ('tick', t)."""
        if kind == 'belief':
            return self.on_belief(args[0], now, *args[1:])
        if kind == 'pose':
            return self.on_pose(*args, now=now)
        if kind == 'battery':
            return self.on_battery(*args, now=now)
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
        for _ in range(self.game.num_states):
            g = self.g
            room = int(self.reveal_room[g])
            if room >= 0:
                obs = self.pending.get(self.labels[room])
                if obs is None:
                    self.waiting = f'observation of {self.labels[room]}'
                    self.need = ('observation', self.labels[room])
                    break
                e = HERE if obs.seen else NOT_HERE
                if not self.domain.spec.env_safe[g, e] and self._miss_bound_exceeded(out, g, e):
                    continue
            else:
                e = NONE
            a, _ = self.controller.peek(g, e)
            if a == NO_ACTION:
                self.waiting = (f'nothing: ρ{self.active + 1} has no action at '
                                f'{self.game.state_name(g)} (not in its winning region)')
                self.need = ('stuck', g)
                break
            g_next = int(self.game.delta[g, e, a])
            if a == self.CHARGE:
                need = int(self.level_of[g_next])
                if self.battery_level is None or self.battery_level < need:
                    percent = need * self.domain.battery.resolution
                    self.waiting = f'battery level {need} ({percent:g} %)'
                    self.need = ('battery', need)
                    break
            elif a != self.STAY:
                node = self.goal.node       # a decision point: every move up to it steps
                if not self._at(node):      # on arrival there (passing waypoints: optional)
                    self.waiting = f'arrival at {self.fp.node_names[node]}'
                    self.need = ('arrival', node)
                    break
            out.append(self._step(g, e))
            if g_next == g:     # a self-loop (charging when full): one step per input
                break
        return out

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


def _fmt(values, labels) -> str:
    return ', '.join(f'{r}={v:.3f}' for r, v in zip(labels, values))
