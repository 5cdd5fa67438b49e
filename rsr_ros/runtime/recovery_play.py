"""The recovery play: after a safety alarm, the bundle's recovery strategy drives to the dock.

The strategy (:mod:`rsr_ros.domains.recovery`) plays a game of (waypoint, physical level)
only.  The play starts where the alarm re-anchored the robot, steps on arrival at any
waypoint of its path to the dock (every move up to it at once, as the mission steps), is
re-anchored to the measured level there, and, mid-move, re-anchors at the pose when the
battery will not cover the rest of the way.  Outside the strategy's attractor no guarantee
is left, but the battery below the game's empty level may still carry the robot: it drives
the shortest way to the dock (*best effort*).  Docked, it charges until a re-anchored dock
state lies in some W_j of the mission strategies again, and the mission resumes there.
"""
from __future__ import annotations

import math

import numpy as np

from rsr_ros.core.game import NO_ACTION
from rsr_ros.domains.recovery import load_recovery, TARGET
from rsr_ros.runtime.battery import READING_TOL
from rsr_ros.runtime.monitor import remaining_distance
from rsr_ros.runtime.state_index import StateIndex


class RecoveryPlay:
    """The recovery strategy under way: ``node``, the waypoint it plays from (None when not
    recovering), and ``level``, its game's predicted level there.  A part of the runtime
    ``rt``: it steps the runtime through the runtime's own step methods."""

    def __init__(self, rt, game, strategy):
        self._rt = rt
        self.game, self.strategy = game, strategy   # RecoveryGame, its attractor strategy
        self.node: int | None = None
        self.level = 0

    @classmethod
    def from_bundle(cls, rt) -> 'RecoveryPlay | None':
        """The play of the runtime's bundle, None for a bundle older than the recovery key."""
        if 'recovery' not in rt.bundle:
            return None
        game, strategy, _ = load_recovery(rt.domain, rt.bundle['recovery'])
        return cls(rt, game, strategy)

    def start(self, node: int, level: int) -> None:
        """The alarm: play from ``node`` at the measured ``level`` (never above the reading)."""
        self.node = node
        self.level = self.game.top
        self.level = min(self.physical_level(), int(level))

    def physical_level(self) -> int:
        """The recovery game's level at a waypoint: the fresh reading (floor), never above
        the prediction ``level``."""
        rt = self._rt
        r = rt.gate.measured(rt.now)
        if r is None:
            return self.level
        return min(self.level, math.floor((r.percent + READING_TOL) / self.game.resolution))

    def path(self, node: int, level: int) -> list[tuple[int, int, int]] | None:
        """The recovery strategy's play from (node, level) to the dock: [(r, a, r')];
        None if it has no action on the way (outside the dock attractor)."""
        rg, st = self.game, self.strategy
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

    def route(self) -> tuple[int, int]:
        """(the goal, the next waypoint): the dock, and the strategy's next move there."""
        rg = self.game
        plays = None if self.node == rg.dock else self.path(self.node, self.level)
        return rg.dock, (plays[0][2] // (rg.top + 1) if plays else self.node)

    def advance(self, out: list) -> bool:
        """Recovery steps toward the dock (on arrival at any waypoint of the recovery path),
        or the end of recovery at the dock; False: waiting."""
        rt, rg, node = self._rt, self.game, self.node
        if node == rg.dock:
            if self._resume(out):
                return True
            rt._waits.stop('battery', int(rt.states.level[rt.domain.round_start]),
                           'recovery: docked, charging until the measured state lies in a '
                           "mission strategy's winning region")
            return False
        level = self.level              # at ``node``: re-anchored on arrival there
        plays = self.path(node, level)
        if not plays:
            return self._best_effort(out, node, level)
        L = rg.top + 1
        nodes = [r2 // L for _, _, r2 in plays]
        reached = [k for k, n in enumerate(nodes) if rt._at(n)]
        if not reached:
            rt._waits.stop('arrival', rg.dock, f'arrival at {TARGET} (recovery)', node,
                           sum(rt.fp.edge_length(r // L, r2 // L) for r, _, r2 in plays)
                           / rt.domain.nav_speed)
            return False
        for r, a, r2 in plays[:reached[-1] + 1]:
            self.node, self.level = r2 // L, r2 % L
            if r2 == plays[reached[-1]][2]:
                self.level = self.physical_level()      # re-anchored on arrival
            rt.steps += 1
            rt._refresh()
            out.append(rt._note('recovery', f'recovery: {rg.game.state_name(r)} → '
                                            f'{rg.game.state_name(r2)} (attractor to the dock)',
                                a))
        rt._monitor.arrival(rt.now, rg.game.state_name(r2), 0.0, None)
        return True

    def _best_effort(self, out: list, node: int, level: int) -> bool:
        """Outside the recovery attractor: no guarantee is left, but the battery below the
        game's empty level (``battery.reserve``) may still carry the robot: drive the
        shortest way to the dock, re-anchoring on every waypoint reached (the recovery
        strategy takes over again where it wins).  False: waiting."""
        rt, rg = self._rt, self.game
        text = (f'arrival at {TARGET} (best effort: recovery has no safe way to the dock '
                f'from {rg.game.state_name(rg.state(node, level))}, outside its attractor)')
        path = rt.fp.path(node, rg.dock)
        reached = [n for n in path[1:] if rt._at(n)]
        if not reached:
            rt._waits.stop('arrival', rg.dock, text, node,
                           rt.fp.distance[node, rg.dock] / rt.domain.nav_speed)
            return False
        rt._waits.say(text)
        r = rt.gate.measured(rt.now)
        n = reached[-1]
        if r is not None:
            level = math.floor((r.percent + READING_TOL) / rg.resolution)
        self.node, self.level = n, min(int(level), rg.top)
        rt.steps += 1
        rt._refresh()
        out.append(rt._note('recovery', f'recovery (best effort, outside the attractor): '
                                        f'{rg.game.state_name(rg.state(node, level))} → '
                                        f'{rg.game.state_name(rg.state(n, self.level))}'))
        return True

    def _resume(self, out: list) -> bool:
        """At the dock: re-anchor into the mission game with the certified level when a
        W_j contains the state (this round's knowledge kept, else a fresh round)."""
        rt = self._rt
        level = rt.gate.certified_level(rt.now)
        if level is None:
            return False
        dock = rt.domain.dock
        d = dict(rt.domain.decode(rt.g))
        if 'reveal' in d:
            d['reveal'] = 'none'
        for rest in (StateIndex.rest(d, dock),
                     StateIndex.rest(rt.domain.decode(rt.domain.round_start), dock)):
            s = rt.states.anchored(rest, level)
            wins = [] if s is None else rt._anchoring.winners(s)
            if wins:
                j = rt._anchoring.choose(s, wins)
                self.node, alarm, rt.alarm = None, rt.alarm, None
                rt._monitor.counts['recoveries'] += 1
                rt._anchoring.switch(out, s, j, 'reanchor', (
                    f'recovery complete at the dock (alarm: {alarm}); re-anchored to '
                    f'{rt.game.state_name(s)} ∈ W_{j + 1}: ρ{j + 1} (initial memory)'))
                return True
        return False

    def check_projection(self, out: list, percent: float) -> None:
        """Mid-move: the runtime's projection against the recovery strategy's level at the
        dock; on a breach the recovery restarts from the pose's nearest waypoint and the
        measured level less the way there (and the navigator replans)."""
        rt, rg, node = self._rt, self.game, self.node
        plays = self.path(node, self.level)
        if not plays:
            return
        L = rg.top + 1
        path = rt.fp.positions[[node] + [r2 // L for _, _, r2 in plays]]
        rest = rt.domain.battery.drain(remaining_distance(rt.pose, path))
        dock = rg.game.state_name(plays[-1][2])
        b = rt._monitor.projected(rt.now, f'{dock} (recovery)',
                                  (plays[-1][2] % L) * rg.resolution, percent, rest)
        if b is None:
            return
        if b.new_episode:
            rt._warnings.append(f'battery breach (recovery): {b.reason}')
        n, _ = rt._anchoring.pose_anchor(percent)
        d = float(np.hypot(*(rt.fp.positions[n] - rt.pose)))
        level = math.floor((max(0.0, percent - rt.domain.battery.drain(d)) + READING_TOL)
                           / rg.resolution)
        self.node, self.level = n, min(level, rg.top)
        rt.replans += 1
        rt._refresh()
        out.append(rt._note('recovery', f'recovery re-anchored mid-move to '
                                        f'{rg.game.state_name(rg.state(n, level))}: {b.reason}'))
