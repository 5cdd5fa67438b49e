"""What the mission runtime waits for: when a game step (g, e, a, g') is taken.

A step is taken when the robot's inputs show that it happened:

* e is ``here`` / ``not_here`` when g is the look pose of an unsearched candidate room in
  phase SEARCH (the step waits for an observation of that room), else ``none``;
* a = the active strategy's output at (m, g, e); a move waits until the pose is within
  ``arrival_tolerance`` of the goal (:mod:`~rsr_ros.runtime.goals`: the next decision
  point), whichever waypoint is nearest, and there every move up to it steps at once, so
  a navigator may cut corners; ``charge`` waits until certified docked readings reach the
  level of g' (the game's battery is conservative: real ≥ game); ``stay`` (the reveal)
  steps at once.

Stored once: the :class:`~rsr_ros.runtime.records.Wait` the last input's steps stopped at
(:attr:`Waits.current`, the runtime's ``waiting`` text; :attr:`Waits.need` is the same as
data, for a driver).  Computed: what the step from g waits for, since the last decision
(:meth:`Waits.forecast`, the runtime's ``wait``), which every decision record, ``status()``
and ``/diagnostics`` carry; a wait longer than WAIT_FACTOR × the game's time for it +
WAIT_SLACK is overdue (switcher_node warns and re-sends the goal).  The forecast does not
know why the runtime stopped, so the two differ in a restore, a held alarm, docked
recovery and in their texts (the stored one says how a charge is certified and that g is
outside the winning region).
"""
from __future__ import annotations

from dataclasses import replace

from rsr_ros.core.game import NO_ACTION
from rsr_ros.domains.recovery import TARGET
from rsr_ros.domains.service_robot import NONE
from rsr_ros.runtime.records import Wait


class Waits:
    """The runtime's waits, a part of the runtime ``rt`` (it reads the runtime's state)."""

    def __init__(self, rt):
        self._rt = rt
        self.current = Wait('', '', '', rt.now, 0.0)    # none yet
        self.since = rt.now         # the last decision's time: its wait started then
        self._move_key = None       # (decisions so far, goal) of the move the monitor times

    def stop(self, kind: str, target, text: str, src: int | None = None,
             expected: float = 0.0) -> None:
        """Store what the next step waits for (``target``: a waypoint index, room, level or
        state index).  An arrival from waypoint ``src`` is a move: the monitor's clock for
        it starts (once per decision), and ``expected`` is the goal's time."""
        rt = self._rt
        name = (rt.fp.node_names[target] if kind == 'arrival' else
                rt.game.state_name(target) if kind == 'stuck' else str(target))
        self.current = Wait(kind, name, text, self.since, expected)
        if kind != 'arrival':
            rt._monitor.end_move()
            self._move_key = None
            return
        rt._goal_time = expected
        key = (rt._records, target)
        if key != self._move_key:
            self._move_key = key
            rt._monitor.begin_move(rt.now, rt.fp.path_points(src, target), expected)

    def blocks(self, g: int, a: int, g_next: int) -> bool:
        """The step (g, a, g') must wait, and what for is stored: a charge until certified
        docked readings reach the level of g', a move until the pose is at the goal (a
        decision point: every move up to it steps on arrival there)."""
        rt = self._rt
        if a == rt._charge:
            need = int(rt.states.level[g_next])
            certified = rt.gate.certified_level(rt.now)
            if certified is None or certified < need:
                percent = need * rt.domain.battery.resolution
                self.stop('battery', need, f'battery level {need} ({percent:g} %), certified '
                          f'by consistent docked readings')
                return True
        elif a != rt._stay:
            node = rt.goal.node
            if not rt._at(node):        # passing the waypoints before it: optional
                self.stop('arrival', node, f'arrival at {rt.fp.node_names[node]}',
                          int(rt.states.node[g]), rt._goal_time)
                return True
        return False

    def say(self, text: str) -> None:
        """What the runtime is doing, in words, while it keeps stepping (the records' wait
        names it while recovering); what it waits for is stored when it stops."""
        self.current = replace(self.current, text=text)

    @property
    def need(self) -> tuple:
        """:attr:`current` as data: ('arrival', waypoint index), ('observation', room),
        ('battery', level), ('stuck', state index), ('restore',); () before any."""
        w, game = self.current, self._rt.game
        if w.kind == 'arrival':
            return w.kind, self._rt.fp.node_names.index(w.target)
        if w.kind == 'battery':
            return w.kind, int(w.target)
        if w.kind == 'stuck':           # by its name (Game.state_name)
            return w.kind, game.state_names.index(w.target) if game.state_names else \
                int(w.target[1:])
        return (w.kind, w.target) if w.target else (w.kind,) if w.kind else ()

    def stuck_at(self, g: int) -> bool:
        """The runtime already stopped at g because the active strategy has no action."""
        return self.current.kind == 'stuck' and \
            self.current.target == self._rt.game.state_name(g)

    def forecast(self) -> Wait:
        """What the step from g waits for, since the last decision (whether or not the
        inputs already satisfy it)."""
        rt = self._rt
        g, since = rt.g, self.since
        room = int(rt._reveal_room[g])
        if room >= 0:
            name = rt.labels[room]
            return Wait('observation', name, f'observation of {name}', since, 0.0)
        if rt.recovering is not None:
            return Wait('arrival', TARGET, self.current.text, since, rt._goal_time)
        a, _ = rt._controller.peek(g, NONE)
        state = rt.game.state_name(g)
        if a == NO_ACTION:
            return Wait('stuck', state, f'nothing: ρ{rt.active + 1} has no action at {state}',
                        since, 0.0)
        if a == rt._charge:
            need = int(rt.states.level[int(rt.game.delta[g, NONE, a])])
            percent = need * rt.domain.battery.resolution
            return Wait('battery', str(need), f'battery level {need} ({percent:g} %)', since,
                        float(rt.domain.cost[g, NONE, a]))
        return Wait('arrival', rt.goal.name, f'arrival at {rt.goal.name}', since, rt._goal_time)
