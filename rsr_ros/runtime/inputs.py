"""The mission runtime's inputs: what a belief, a pose, a battery reading, an observation, a
clock tick or a forecast does, and the :class:`~rsr_ros.runtime.records.Update` it returns.

A part of :class:`~rsr_ros.runtime.mission.MissionRuntime` (its base class; the state it
reads and steps is the runtime's).  Each input validates and stores its data, then runs its
steps (``_advance``); with the strategy library in deterministic mode a step may be due a
requested strategy: the runtime then holds — the input's steps run again when the hold is
released (:meth:`RuntimeInputs.poll_library`, :meth:`RuntimeInputs.wait_library`) and the
inputs received meanwhile are queued (:func:`~rsr_ros.runtime.library.held_input`).
"""
from __future__ import annotations

import math

from rsr_ros.errors import UsageError
from rsr_ros.runtime.library import held_input, merge
from rsr_ros.runtime.records import Update


class RuntimeInputs:
    """The input methods of the mission runtime (see the module)."""

    def _time(self, now) -> None:
        if now is not None and math.isfinite(float(now)):
            self.now = float(now)

    @held_input
    def on_belief(self, p, stamp: float | None = None, labels=None) -> Update:
        """A belief over the candidate rooms: a {room: prob} dict, or values (+ labels)."""
        self._time(stamp)
        rejected, notice = self._belief.offer(p, self.now, labels)
        if rejected is not None:
            return Update(rejected=rejected)
        decisions = []
        if self._started_without_belief and self.steps == 0 and (
                self.pose is None or self._at(int(self.states.node[self.g]))):
            # τ's real start choice, while the robot is still where the round starts (it
            # may be driving to strategy 1's first room already: no step is taken before)
            decisions.append(self.reset(self.g))
        if self._library is not None:
            self._library.consider(self.current_p())    # a request due at the next step
        first = self._then(lambda: self._update(self._advance()))
        return merge([Update(tuple(decisions), notice=notice), first])

    @held_input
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
        return self._then(self._after_pose)

    def _after_pose(self) -> Update:
        decisions = self._advance()
        if self.holding:        # the checks after the steps run when the hold ends
            return self._update(decisions)
        self._anchoring.check_projection(decisions)
        return self._update(decisions, self._monitor.progress(self.now, self.pose,
                                                              self._state_text()))

    @held_input
    def on_battery(self, percent: float, now: float | None = None,
                   stamp: float | None = None, clock: float | None = None) -> Update:
        """A battery reading (percent of capacity) received at ``now`` (the receiver's
        clock); ``stamp``: its header stamp (only checked against ``now``); ``clock``: the
        receiver's steady clock for charge rates (default ``now``; docs/robot_contract.md)."""
        self._time(now)
        reason = self.gate.offer(percent, self.now, stamp, docked=self._at(self.domain.dock),
                                 clock=clock)
        if reason is not None:
            return Update(rejected=reason)
        self.battery = self.gate.last.percent
        return self._then(lambda: self._update(self._advance()))

    @held_input
    def on_observation(self, room: str, seen: bool, now: float | None = None) -> Update:
        """A look into ``room``: the human seen there or not (the reveal of the game)."""
        self._time(now)
        if room not in self.labels:
            return Update(rejected=f'unknown room {str(room)[:40]!r} (candidate rooms: '
                                   f'{", ".join(self.labels)})')
        phase, searched = self.states.phase[self.g], self.states.searched[self.g]
        if phase != 'SEARCH':
            return Update(rejected=f'observation of {room} ignored: not searching '
                                   f'(phase {phase})')
        if room in searched:
            return Update(rejected=f'observation of {room} ignored: already searched '
                                   f'this round')
        self._pending[room] = bool(seen)
        return self._then(lambda: self._update(self._advance()))

    @held_input
    def tick(self, now: float) -> Update:
        """Advance the clock: beliefs and readings expire, a move may be late."""
        self._time(now)
        breaches = self._monitor.progress(self.now, None, self._state_text())
        expired = self.gate.expiry_warning(self.now)
        if expired:
            self._warnings.append(expired)
        return self._update((), breaches, notice=self._belief.expired(self.now, self.active))

    @held_input
    def forecast(self, points, now: float | None = None, labels=None) -> Update:
        """The beliefs that can hold at the next round start (``BeliefFilter.forecast``,
        rows in the order of ``labels``, default the runtime's): the library requests those
        it wants now, so they are ready when p gets there."""
        self._time(now)
        if self._library is None:
            return Update(notice='forecast ignored: the strategy library is off')
        try:
            n = self._library.forecast(points, labels)
        except UsageError as exc:
            return Update(rejected=str(exc))
        return Update(notice=f'forecast: {n} strategies requested' if n else None)

    # -- the strategy library ---------------------------------------------------------------
    def poll_library(self) -> Update:
        """The library's outcomes (a node's timer): a held runtime resumes when they are in."""
        return Update() if self._library is None else self._update_after(self._library.poll())

    def wait_library(self, timeout: float | None = None) -> Update:
        """Block until a hold is released (the in-process engine), or ``timeout`` s."""
        if self._library is None:
            return Update()
        return self._update_after(self._library.wait(timeout))

    def close(self) -> None:
        """End the library's worker process (nothing without a library)."""
        if self._library is not None:
            self._library.close()

    def _then(self, steps) -> Update:
        """Run an input's ``steps``; a library hold keeps them to run again on release."""
        update = steps()
        if self.holding:
            self._library.resume = steps
        return update

    def _update_after(self, update: Update) -> Update:
        return merge([update, self._update(())]) if self._library.events or \
            self._library.warnings else update

    # -- logged inputs, updates ----------------------------------------------------------------
    def feed(self, kind: str, now: float, *args) -> Update:
        """Dispatch a logged input: ('belief', t, p[, labels]), ('pose', t, x, y),
        ('battery', t, percent), ('observation', t, room, seen), ('tick', t),
        ('forecast', t, points[, labels])."""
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
        if kind == 'forecast':
            return self.forecast(args[0], now, *args[1:])
        return Update(rejected=f'unknown input kind {kind!r}')

    def _update(self, decisions, breaches=(), notice=None) -> Update:
        """An Update with one warning per newly opened breach episode (and the alarm)."""
        warn = [f'{b.kind} breach: {b.reason}' for b in breaches if b.new_episode]
        warn += self._warnings
        self._warnings = []
        library = ()
        if self._library is not None:
            warn += self._library.warnings
            library, self._library.events, self._library.warnings = \
                tuple(self._library.events), [], []
        return Update(tuple(decisions), notice=notice, warning='; '.join(warn) or None,
                      library=library)
