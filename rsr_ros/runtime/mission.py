"""The mission runtime: the service robot's game state tracked from robot inputs, θ/τ on top.

Pure Python (no rclpy), deterministic given its inputs: ``switcher_node``, log replay and the
closed loop run this same object.  A game step (g, e, a, g') is taken when the inputs show
it happened (:mod:`~rsr_ros.runtime.waits`; a move on arrival at the goal,
:mod:`~rsr_ros.runtime.goals`) and runs the :class:`~rsr_ros.core.controller.SwitchedController`
(θ/τ, paper §IV-B).  Bad inputs come back as ``Update.rejected``.  The robot contract
(docs/robot_contract.md): battery and belief gates, :mod:`~rsr_ros.runtime.anchoring` and,
after a safety alarm, :mod:`~rsr_ros.runtime.recovery_play`.  With ``library`` the strategy set
grows at runtime (:mod:`~rsr_ros.runtime.library`); without it, it is the bundle's.
"""
from __future__ import annotations

import numpy as np

from rsr_ros import domains
from rsr_ros.bundle import format as bundles
from rsr_ros.core import polytopes
from rsr_ros.core.controller import SwitchedController
from rsr_ros.core.game import NO_ACTION
from rsr_ros.domains.integrity import check_bundle
from rsr_ros.domains.service_robot import HERE, NONE, NOT_HERE, ServiceRobot
from rsr_ros.errors import BundleError, UsageError
from rsr_ros.runtime import diagnostics
from rsr_ros.runtime.anchoring import Anchoring
from rsr_ros.runtime.battery import BATTERY_TIMEOUT, BatteryGate
from rsr_ros.runtime.belief_gate import BELIEF_TIMEOUT, BeliefGate
from rsr_ros.runtime.goals import GoalPlanner
from rsr_ros.runtime.horizon import Horizon, of_runtime
from rsr_ros.runtime.inputs import RuntimeInputs
from rsr_ros.runtime.library import LibrarySettings, RuntimeLibrary
from rsr_ros.runtime.monitor import AbstractionMonitor, BREACH_TOLERANCE
from rsr_ros.runtime.records import Decision, Wait
from rsr_ros.runtime.recovery_play import RecoveryPlay
from rsr_ros.runtime.state_index import StateIndex
from rsr_ros.runtime.waits import Waits

#: Nav2's default ``xy_goal_tolerance`` (m): nav2_controller's SimpleGoalChecker reports a
#: goal reached this far from it, so the runtime must accept arrivals at least this far.
NAV2_XY_GOAL_TOLERANCE = 0.25
#: Localisation error (m) allowed on top of the navigator's goal tolerance.
LOCALISATION_SLACK = 0.10
#: Default distance (m) within which the robot has arrived at its goal (a decision point).
ARRIVAL_TOLERANCE = NAV2_XY_GOAL_TOLERANCE + LOCALISATION_SLACK
#: The domains a mission runtime plays (service robots: a floor plan, a dock, rooms).
RUNTIME_DOMAINS = ('service_robot', 'service_robot_robust')
#: The domain of ``from_files`` without a bundle path (switcher_node's default).
DEFAULT_DOMAIN = 'service_robot'


class MissionRuntime(RuntimeInputs):
    """Tracks g from poses, battery readings and observations; runs θ/τ and the strategies.

    ``domain`` is a :class:`rsr_ros.domains.service_robot.ServiceRobot`, ``bundle`` a loaded
    :class:`rsr_ros.bundle.format.Bundle` of its game (same ``fingerprint``; :meth:`from_files`).
    The public surface (everything else is internal):

    * inputs, each returning an :class:`~rsr_ros.runtime.records.Update`: :meth:`on_belief`,
      :meth:`on_pose`, :meth:`on_battery`, :meth:`on_observation`, :meth:`tick`,
      :meth:`forecast`, :meth:`feed` (a logged input), all in
      :class:`~rsr_ros.runtime.inputs.RuntimeInputs`; :meth:`reset` and :meth:`use_strategy`
      restart θ/τ; with the library, :meth:`poll_library` / :meth:`wait_library` release a
      hold (:attr:`holding`) and :meth:`close` ends its worker;
    * outputs: ``start`` (the start :class:`~rsr_ros.runtime.records.Decision`), ``goal``
      and ``next_waypoint`` (:class:`~rsr_ros.runtime.records.Goal`), :attr:`wait`,
      :attr:`need`, :attr:`waiting`, :meth:`status`, :meth:`diagnostics`, :attr:`counts`,
      :meth:`bounds`, :meth:`certificate`, :attr:`library`, :meth:`horizon` (the
      lock-step's: which inputs could decide);
    * the state (read-only): ``g``, :attr:`state`, :attr:`active`, :attr:`strategies`,
      :attr:`switcher`, ``steps``, ``replans`` (re-anchors and alarms: the navigator must
      replan), ``miss_bound_exceeded``, ``alarm`` (why the safety alarm holds, else None),
      :attr:`recovering`, :attr:`p`, :meth:`current_p`, ``pose``, ``battery`` (%), ``now``;
    * given: ``domain``, ``bundle``, ``game``, ``fp`` (floor plan), ``labels``, ``states``
      (:class:`~rsr_ros.runtime.state_index.StateIndex`), ``epsilon``; settable:
      :attr:`belief_timeout`, ``arrival_tolerance``, ``gate`` (the battery gate),
      ``hold_requests`` (reasons the very next input must be seen: :meth:`horizon`).
    """

    def __init__(self, bundle, domain, *, belief_timeout: float = BELIEF_TIMEOUT,
                 arrival_tolerance: float = ARRIVAL_TOLERANCE, now: float = 0.0,
                 battery_timeout: float = BATTERY_TIMEOUT, full_reading: float | None = None,
                 breach_tolerance: float = BREACH_TOLERANCE, reset_on_stay: bool = False,
                 restore_on_start: bool = False, library: LibrarySettings | None = None,
                 library_source=None):
        if not isinstance(domain, ServiceRobot):
            raise BundleError(f'domain {domain.name!r} has no mission runtime (it plays '
                              f'{", ".join(RUNTIME_DOMAINS)})')
        #: the content digest of the bundle (``bundles.content_digest``), for the start record
        self.bundle_sha256 = check_bundle(domain, bundle)   # fingerprint, checker, claims
        if list(bundle['labels']) != list(domain.labels):
            raise BundleError(f'bundle labels {bundle["labels"]} differ from the domain\'s '
                              f'candidate rooms {domain.labels}')
        self.domain, self.bundle = domain, bundle
        self.game, self.fp = domain.game, domain.floorplan
        self._positions = [(float(x), float(y)) for x, y in self.fp.positions]
        self.labels = tuple(domain.labels)
        # reset_on_stay: θ's literal j = i reset (paper); default V stays full until a switch
        self._controller = SwitchedController.from_bundle(bundle, self.game, goal_names=tuple(
            bundle['game'].get('guarantee_names') or ()), reset_on_stay=reset_on_stay)
        self.epsilon = bundle.get('epsilon') if bundle.get('assumption2', True) else None
        self._charge, self._stay = map(self.game.output_names.index, ('charge', 'stay'))
        self.states = StateIndex.of(domain)
        self._reveal_room = np.asarray(domain.reveal_room)
        self._belief = BeliefGate(self.labels, belief_timeout)
        self.arrival_tolerance = float(arrival_tolerance)
        self.now = float(now)
        self.pose: tuple[float, float] | None = None
        self.battery: float | None = None          # percent
        self._pending: dict[str, bool] = {}    # room -> seen, observed, not stepped yet
        self.gate = BatteryGate.for_domain(domain, timeout=battery_timeout,
                                           full_reading=full_reading)
        self._monitor = AbstractionMonitor(tolerance=breach_tolerance)
        self._recovery = RecoveryPlay.from_bundle(self)     # None: no recovery in the bundle
        self.alarm: str | None = None
        self._warnings: list[str] = []
        self._records = 0          # decisions recorded so far (keys the move under way)
        self.steps = self.replans = 0
        #: reasons (any hashable) why the lock-step must hold at the very next input, e.g. a
        #: strategy adoption pending; while one is set :meth:`horizon` says ``now``
        self.hold_requests: set = set()
        self.miss_bound_exceeded = 0   # looks the miss assumption forbids (counts reset)
        self._waits = Waits(self)
        self._library = None        # before any record: records name the library's ids
        if library is not None:
            self._library = RuntimeLibrary(self, library, library_source)
        self.start: Decision | None = None
        self._goals = GoalPlanner(domain, self.states)
        self._anchoring = Anchoring(self, restore_on_start)
        self.reset(domain.round_start)
        self._advance()     # no inputs yet: only fills in what the first step waits for

    @classmethod
    def from_files(cls, bundle_path: str | None = None, config_path: str | None = None,
                   **kw) -> 'MissionRuntime':
        """The runtime of the bundle at ``bundle_path`` (default: DEFAULT_DOMAIN's) on the
        domain it names, built from ``config_path`` (default: that domain's packaged config).

        The bundle's ``domain`` only picks which domain to build (so the start record names
        the game really played, e.g. service_robot_robust); the file is then checked against
        that domain like any other (``check_bundle``), errors naming the file.
        """
        path = bundle_path or bundles.default_path(DEFAULT_DOMAIN)
        bundle = bundles.load(path)
        if bundle['domain'] not in RUNTIME_DOMAINS:
            raise BundleError(f'{path}: domain {bundle["domain"]!r} has no mission runtime '
                              f'(it plays {", ".join(RUNTIME_DOMAINS)})')
        domain = domains.get(bundle['domain'], config_path)
        try:
            return cls(bundle, domain, **kw)
        except BundleError as exc:
            raise BundleError(f'{path}: {exc}') from None

    # -- state and outputs -------------------------------------------------------------------
    @property
    def counts(self) -> dict:
        """Breaches, re-anchors, recovery switches, alarms, recoveries, rejected readings."""
        return diagnostics.counts(self)

    def diagnostics(self) -> list[tuple[str, str, str]]:
        """(name, 'OK' | 'WARN' | 'ERROR', why) per concern, for ``/diagnostics``."""
        return diagnostics.statuses(self)

    def horizon(self) -> Horizon:
        """Which upcoming inputs could make the runtime decide (conservative:
        :func:`rsr_ros.runtime.horizon.of_runtime`)."""
        return of_runtime(self)

    def status(self) -> dict:
        """What the runtime waits for now, for ``/diagnostics`` (JSON-able)."""
        return diagnostics.wait_status(self)

    @property
    def need(self) -> tuple:
        """What the last input's steps stopped at, as data (:attr:`Waits.need`)."""
        return self._waits.need

    @property
    def waiting(self) -> str:
        """What the last input's steps stopped at, in words."""
        return self._waits.current.text

    @property
    def wait(self) -> Wait:
        """What the step from g waits for, since the last decision (the records' wait)."""
        return self._waits.forecast()

    @property
    def switcher(self):
        """θ/τ (:class:`~rsr_ros.core.switching.Switcher`) of the controller."""
        return self._controller.switcher

    @property
    def strategies(self) -> list:
        """The strategies played (the bundle's, or the one of :meth:`use_strategy`)."""
        return self._controller.strategies

    @property
    def library(self) -> RuntimeLibrary | None:
        """The runtime strategy library (None: the bundle's strategies only)."""
        return self._library

    @property
    def holding(self) -> bool:
        """The library holds the inputs (deterministic mode): :meth:`poll` / :meth:`wait`."""
        return self._library is not None and self._library.holding

    @property
    def active(self) -> int:
        """The active strategy, 0-based."""
        return self._controller.active

    @property
    def recovering(self) -> int | None:
        """The waypoint the recovery strategy plays from after an alarm, else None."""
        return None if self._recovery is None else self._recovery.node

    @property
    def state(self) -> dict:
        """The decoded game state g (node, battery level, searched rooms, phase, reveal)."""
        return self.domain.decode(self.g)

    @property
    def p(self) -> np.ndarray | None:
        """The last accepted belief (in the order of ``labels``), fresh or not."""
        return self._belief.p

    @property
    def belief_timeout(self) -> float:
        """Seconds after which a belief counts as absent (0: never)."""
        return self._belief.timeout

    @belief_timeout.setter
    def belief_timeout(self, seconds: float) -> None:
        self._belief.timeout = float(seconds)

    def current_p(self) -> np.ndarray | None:
        """The belief θ/τ use now: None if there is none or it is older than the timeout."""
        return self._belief.current(self.now)

    def bounds(self) -> tuple[float, float] | None:
        """Theorem 1 for the active strategy: (C[i]·p − ε, C[i]·p) if p ∈ S_i, else None."""
        p = self.current_p()
        if p is None or self.epsilon is None:
            return None
        if not self.switcher.chooser.members(p)[self.active]:
            return None
        return polytopes.bounds(self.switcher.C, self.active, p, float(self.epsilon))

    def certificate(self):
        """The library's certified interval on C*(p) for the current belief, else None."""
        return None if self._library is None else self._library.certificate(self.current_p())

    def reset(self, g0: int) -> Decision:
        """Start at g0: τ's start choice for the current belief, strategy 1 without one."""
        self.g = int(g0)
        p = self.current_p()
        previous = self._controller.active
        d = self._controller.reset(self.g, p)
        self._started_without_belief = p is None
        self._refresh()
        self.start = self._record('start', self.g, -1, -1, self.g, previous,
                                  previous != self.active, d.reason, p)
        return self.start

    def use_strategy(self, strategy) -> Decision:
        """Play one given strategy from g on, without switching (fixed or re-synthesized)."""
        if self._library is not None:
            raise UsageError('use_strategy: a runtime with the strategy library switches')
        self._controller = self._controller.with_fixed(strategy)
        self._goals.clear()        # cached goals belong to the strategies they came from
        return self.reset(self.g)

    def _state_text(self) -> str:
        if self.recovering is not None:
            return f'{self.fp.node_names[self.recovering]} (recovery)'
        return self.game.state_name(self.g)

    # -- stepping ----------------------------------------------------------------------------
    def _refresh(self) -> None:
        """The goal and the next waypoint for (active, g, m), or the recovery's."""
        if self.recovering is not None:
            self.goal, self.next_waypoint = map(self._goals.goal_at, self._recovery.route())
            self._goal_time, self._goal_state = 0.0, None
            return
        self.goal, self.next_waypoint, self._goal_time, self._goal_state = self._goals.plan(
            self.strategies[self.active], self.active, self.g, self._controller.memory)

    def _record(self, kind, g, e, a, g_next, previous, switched, reason, p) -> Decision:
        names = self.game
        self._records += 1
        self._waits.since = self.now        # a decision was just taken: a new wait starts
        return Decision(
            self.now, kind, int(g), int(e), int(a), int(g_next), names.state_name(g),
            names.input_names[e] if e >= 0 else '', names.output_names[a] if a >= 0 else '',
            names.state_name(g_next), int(previous), int(self.active), bool(switched), reason,
            self.goal, None if p is None else tuple(float(v) for v in p), self.wait,
            **({'domain': self.domain.name, 'fingerprint': self.bundle['game']['fingerprint'],
                'bundle_sha256': self.bundle_sha256} if kind == 'start' else {}),
            library=None if self._library is None else self._library.record(kind, p, previous,
                                                                            self.active))

    def _note(self, kind: str, reason: str, a: int = -1) -> Decision:
        """A record that takes no game step (an alarm, a recovery step) at g."""
        return self._record(kind, self.g, -1, a, self.g, self.active, False, reason,
                            self.current_p())

    def _at(self, node: int) -> bool:
        """The pose is within ``arrival_tolerance`` of waypoint ``node``, nearest or not."""
        if self.pose is None:
            return False
        (px, py), (x, y) = self._positions[node], self.pose     # plain floats: every input
        return float(np.hypot(px - x, py - y)) <= self.arrival_tolerance

    def _advance(self) -> list[Decision]:
        """Take every step the inputs so far allow; return their decisions."""
        out = []
        if self._anchoring.restore_pending and not self._anchoring.restore(out):
            return out
        for _ in range(self.game.num_states):
            if self.recovering is not None:
                if not self._recovery.advance(out):
                    break
                continue
            if self.alarm and self._recovery is None:
                break                   # no recovery strategy: the alarm holds the robot
            g = self.g
            room = int(self._reveal_room[g])
            if room >= 0:
                seen = self._pending.get(self.labels[room])
                if seen is None:
                    name = self.labels[room]
                    self._waits.stop('observation', name, f'observation of {name}')
                    break
                e = HERE if seen else NOT_HERE
                if not self.domain.spec.env_safe[g, e] and self._anchoring.miss_bound(out, g, e):
                    continue
            else:
                e = NONE
            a, _ = self._controller.peek(g, e)
            if a == NO_ACTION:
                if not self._waits.stuck_at(g) and self._anchoring.on_stuck(out, g):
                    continue
                self._waits.stop('stuck', g, f'nothing: ρ{self.active + 1} has no action '
                                 f'at {self.game.state_name(g)} (not in its winning region)')
                break
            g_next, node = int(self.game.delta[g, e, a]), self.goal.node
            if self._waits.blocks(g, a, g_next):
                break                   # a charge not certified yet, a move not arrived
            if self._library is not None and not self._library.checkpoint():
                break                   # deterministic: a requested strategy is due here
            out.append(self._step(g, e))
            if a not in (self._charge, self._stay) and self.states.node[g_next] == node:
                self._anchoring.check_arrival(out)    # the move to the decision point completed
            if g_next == g:     # a self-loop (charging when full): one step per input
                break
        return out

    def _step(self, g, e) -> Decision:
        if e != NONE:
            self._pending.pop(self.labels[int(self._reveal_room[g])], None)
        p = self.current_p()      # None: τ has no region, θ keeps ρ_i (§IV-B)
        previous = self.active
        step = self._controller.step(g, e, p)
        a, g_next, switched, reason = (step.action, step.g_next, step.decision.switched,
                                       step.decision.reason)
        self.g = g_next
        self.steps += 1
        if self.states.phase[g_next] != 'SEARCH' or g_next == self.domain.round_start:
            self._pending.clear()       # a round ended: no observation carries over
        self._refresh()
        decision = self._record('step', g, e, a, g_next, previous, switched, reason, p)
        if self._library is not None:
            self._library.after_step()      # recency; a request if V is (still) full
        return decision
