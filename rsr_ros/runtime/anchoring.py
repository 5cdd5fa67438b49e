"""Anchoring: keeping the runtime's game state g where the measurements say the robot is.

The strategies' guarantees hold while the measured state refines g (docs/robot_contract.md).
The :class:`~rsr_ros.runtime.monitor.AbstractionMonitor` checks every completed move
(measured battery ≥ the game's level of g') and, mid-move, every pose's projection of the
arrival (measured battery − what the rest of the move takes ≥ the goal's level, so a detour
is caught while the robot can still turn back); a strategy without an action at g is a
breach too.  On a breach g is *re-anchored* to the measured level: if some W_j contains the
re-anchored state, ρ_j continues there (a recovery switch, a ``reanchor`` record); else a
safety alarm starts the :class:`~rsr_ros.runtime.recovery_play.RecoveryPlay` to the dock.
Every re-anchor or alarm bumps the runtime's ``replans`` (the goal must be re-sent).  A
look result the game's miss assumption forbids follows the game's reset edge instead
(:meth:`Anchoring.miss_bound`).

``restore_on_start``: a restarted runtime anchors g to its first pose and reading instead of
believing the round start (:meth:`Anchoring.restore`).
"""
from __future__ import annotations

import numpy as np

from rsr_ros.runtime.monitor import remaining_along
from rsr_ros.runtime.state_index import StateIndex


class Anchoring:
    """The runtime's re-anchoring, a part of the runtime ``rt``: it reads and moves the
    runtime's state through the runtime's own step methods."""

    def __init__(self, rt, restore_on_start: bool = False):
        self._rt = rt
        #: a (re)started runtime anchors g to the first measurements (:meth:`restore`)
        self.restore_pending = bool(restore_on_start)

    # -- the checks --------------------------------------------------------------------------
    def check_arrival(self, out: list) -> None:
        """A move completed: measured battery ≥ the game's level of g' (the monitor)."""
        rt = self._rt
        r = rt.gate.measured(rt.now)
        game = float(rt.states.level[rt.g]) * rt.domain.battery.resolution
        b = rt._monitor.arrival(rt.now, rt.game.state_name(rt.g), game,
                                None if r is None else r.percent)
        if b is None:
            return
        if b.new_episode:
            rt._warnings.append(f'battery breach: {b.reason}')
        # the record names levels, not the reading: a replay has the same level at the
        # arrival, not always the same last reading
        level = rt.gate.level(r.percent)
        self.reanchor(out, level, (f'battery breach: measured level {level} < game level '
                                   f'{rt.states.level[rt.g]} at {rt.game.state_name(rt.g)}'))

    def check_projection(self, out: list) -> None:
        """Mid-move: the measured battery must cover the rest of the move at the game's rates
        and arrive at the goal's level (the monitor's ``projected``).  On a breach, re-anchor
        at the pose (:meth:`reanchor_at_pose`) while the robot can still turn back."""
        rt = self._rt
        need = rt.need
        if need[:1] != ('arrival',):
            return
        r = rt.gate.measured(rt.now)
        if r is None:
            return
        if rt.recovering is not None:
            rt._recovery.check_projection(out, r.percent)
            return
        if rt.alarm or rt._goal_state is None:
            return
        src, goal = int(rt.states.node[rt.g]), int(need[1])
        x, y = rt.pose
        rest = rt.domain.battery.drain(remaining_along(float(x), float(y),
                                                       rt.fp.path_points(src, goal)))
        game = float(rt.states.level[rt._goal_state]) * rt.domain.battery.resolution
        b = rt._monitor.projected(rt.now, rt.game.state_name(rt._goal_state), game,
                                  r.percent, rest)
        if b is None:
            return
        if b.new_episode:
            rt._warnings.append(f'battery breach: {b.reason}')
        self.reanchor_at_pose(out, r.percent, f'battery breach mid-move: {b.reason}')

    def on_stuck(self, out: list, g: int) -> bool:
        """The active strategy has no action at g: a breach; re-anchor or raise the alarm."""
        rt = self._rt
        why = (f'ρ{rt.active + 1} has no action at {rt.game.state_name(g)} (outside its '
               f'winning region)')
        b = rt._monitor.stuck(rt.now, rt.game.state_name(g), why)
        if b.new_episode:
            rt._warnings.append(f'stuck: {why}')
        level = int(rt.states.level[g])
        measured = rt.gate.measured_level(rt.now)
        return self.reanchor(out, level if measured is None else min(level, measured),
                             f'stuck: {why}')

    def restore(self, out: list) -> bool:
        """A (re)started runtime: anchor g to the first pose and fresh battery reading.

        The runtime starts at the round start (docked, full).  A switcher restarted mid-round
        must not believe that: once a pose and a fresh reading are known, g becomes the state
        at the pose's nearest waypoint with the measured level and this round's knowledge
        reset (nothing searched: a conservative restart of the search), played by a ρ_j
        winning there, else the safety alarm and the recovery strategy.  Away from the round
        start's waypoint no step is taken before a reading arrives.  False: waiting.
        """
        rt = self._rt
        if rt.pose is None or rt.steps:
            self.restore_pending = rt.pose is None and not rt.steps
            return True
        at_start = rt._at(int(rt.states.node[rt.g]))
        r = rt.gate.measured(rt.now)
        if r is None:
            if at_start:
                return True             # docked: the round start holds until a reading
            rt._waits.stop('restore', '', 'a battery reading to restore the game state '
                           'from (restart)')
            return False
        self.restore_pending = False
        if at_start and rt.gate.level(r.percent) >= rt.states.level[rt.g]:
            return True                 # where the round starts: nothing to restore
        node, level = self.pose_anchor(r.percent)
        rt._monitor.counts['restores'] += 1
        fresh = StateIndex.rest(rt.domain.decode(rt.domain.round_start), node)
        self.reanchor(out, level, f'restart: restored from the measurements (nearest '
                                  f'waypoint {rt.fp.node_names[node]}, battery level '
                                  f'{level} less the way there, knowledge reset)', node=node,
                      rest=fresh)
        return True

    def miss_bound(self, out: list, g: int, e: int) -> bool:
        """A `not_here` the game's miss assumption forbids (the last room that may hold the
        human missed more than ``max_misses`` times): follow δ's reset edge to the same pose
        with this round's look counts cleared and restart θ/τ there (a ``start`` record
        inside the round, counted in ``miss_bound_exceeded``).  False if the game has no
        such edge (perfect sensing) or its target is not winning."""
        rt = self._rt
        s = int(rt.game.delta[g, e, rt._stay])
        if s == g or not rt.domain.win[s]:
            return False
        rt._pending.pop(rt.labels[int(rt._reveal_room[g])], None)
        rt.miss_bound_exceeded += 1
        out.append(rt.reset(s))
        return True

    # -- re-anchoring ------------------------------------------------------------------------
    def pose_anchor(self, percent: float) -> tuple[int, int]:
        """(the pose's nearest waypoint, the game level of ``percent`` less the drain of
        getting there): where and how full the game may say the robot is."""
        rt = self._rt
        node = rt.fp.nearest_node(rt.pose)
        if node is None:
            node = int(np.argmin(np.linalg.norm(rt.fp.positions - rt.pose, axis=1)))
        d = float(np.hypot(*(rt.fp.positions[node] - rt.pose)))
        return int(node), rt.gate.level(max(0.0, percent - rt.domain.battery.drain(d)))

    def reanchor_at_pose(self, out: list, percent: float, why: str) -> bool:
        """Re-anchor g to the pose's nearest waypoint (this round's knowledge kept) and the
        measured level less the way there."""
        rt = self._rt
        node, level = self.pose_anchor(percent)
        d = dict(rt.domain.decode(rt.g))
        if node != d['node_index']:
            d['reveal'] = 'none'        # a reveal belongs to its look pose
            d['phase'] = 'SEARCH' if d['phase'] == 'SEARCH' else 'RETURN'
        return self.reanchor(out, level, why, node=node, rest=StateIndex.rest(d, node))

    def reanchor(self, out: list, level: int, why: str, node: int | None = None,
                 rest: tuple | None = None) -> bool:
        """Move g to the measured level (at waypoint ``node`` with the rest of the state
        ``rest``, when given; default g's); continue with a ρ_j winning there (a recovery
        switch) or raise the safety alarm and start the recovery strategy from ``node``.
        True if the runtime's state changed."""
        rt = self._rt
        if rest is None:
            d = rt.domain.decode(rt.g)
            rest = StateIndex.rest(d, d['node_index'] if node is None else node)
        s = rt.states.anchored(rest, level)
        wins = [] if s is None else self.winners(s)
        rt._monitor.counts['reanchors'] += 1
        if wins:
            j = self.choose(s, wins)
            rt._monitor.counts['recovery_switches'] += 1
            self.switch(out, s, j, 'reanchor', (
                f'{why}; re-anchored to {rt.game.state_name(s)} ∈ W_{j + 1}: recovery '
                f'switch to ρ{j + 1} (initial memory)'))
            return True
        where = 'no game state' if s is None else f'{rt.game.state_name(s)} in no W_j'
        rt.alarm = f'{why}; re-anchored at level {level}: {where}'
        rt._monitor.counts['alarms'] += 1
        rt.replans += 1
        rt._warnings.append(f'SAFETY ALARM: {rt.alarm}; playing the recovery strategy '
                            f'to the dock')
        node = int(rt.states.node[rt.g]) if node is None else int(node)
        if rt._recovery is None:
            rt._waits.stop('stuck', rt.g, 'nothing: the bundle has no recovery strategy '
                           '(re-run `rsr synth`): holding position')
            out.append(rt._note('alarm', f'SAFETY ALARM: {rt.alarm}'))
            return False
        rt._recovery.start(node, level)
        rt._refresh()
        out.append(rt._note('alarm', f'SAFETY ALARM: {rt.alarm}'))
        return True

    def winners(self, s: int) -> list[int]:
        """The strategies whose W_j contains s (a fixed controller: the game's W)."""
        rt = self._rt
        if rt._controller.fixed:
            return [0] if rt.domain.win[s] else []
        return [int(j) for j in np.flatnonzero(rt.switcher.tables.winners[s])]

    def choose(self, s: int, wins: list[int]) -> int:
        """The strategy to continue with at s: the active one if it wins, else τ's."""
        rt = self._rt
        if rt.active in wins:
            return rt.active
        p = rt.current_p()
        if p is not None and not rt._controller.fixed:
            j, _ = rt.switcher.region(s, p)
            if j is not None:
                return int(j)
        return wins[0]

    def switch(self, out: list, s: int, j: int, kind: str, reason: str) -> None:
        """Continue at s with ρ_j from its initial memory (g := s, a ``kind`` record)."""
        rt = self._rt
        g, previous = rt.g, rt.active
        rt.g = s
        rt.replans += 1
        d = rt._controller.switch_to(j, reason)
        rt._monitor.unstuck()
        rt._refresh()
        out.append(rt._record(kind, g, -1, -1, s, previous, d.switched, reason,
                              rt.current_p()))
