"""Where the runtime sends the robot: the next decision point of the active strategy.

From the game state g with memory m the strategy's play is rolled forward with input
``none`` through the deterministic intermediate states to the next decision point: a
candidate room's look pose (a reveal) or the dock (a charge).  That waypoint is the **goal**
(DESIGN.md: goals are decision points, a navigator may cut corners), its game time the
sum of the edge costs on the way; the **next waypoint** is the strategy's first move.
"""
from __future__ import annotations

import numpy as np

from rsr_ros.core.game import NO_ACTION
from rsr_ros.domains.service_robot import NONE
from rsr_ros.runtime.records import Goal


class GoalPlanner:
    """Goals of a domain's strategies, memoised per (strategy number, g, m)."""

    def __init__(self, domain, states):
        self._domain, self._states = domain, states
        self._fp, self._game = domain.floorplan, domain.game
        self._reveal = np.asarray(domain.reveal_room)     # the room revealed at s, or -1
        names = self._game.output_names
        self._stops = (NO_ACTION, names.index('charge'), names.index('stay'))
        self._memo: dict = {}

    def clear(self) -> None:
        """Forget the plans (the strategies they came from were replaced)."""
        self._memo.clear()

    def goal_at(self, node: int) -> Goal:
        """Waypoint ``node`` as a goal (its room: the region it lies in, else its name)."""
        fp = self._fp
        x, y = (float(v) for v in fp.positions[node])
        name = fp.node_names[node]
        region = fp.region_of((x, y))
        return Goal(int(node), name, name if region in (None, 'corridor') else region, x, y)

    def plan(self, strategy, i: int, g: int, memory: int) -> tuple:
        """(goal, next waypoint, the game's time to the goal (s), the game state on arrival)
        for ``strategy`` (number ``i``) at (g, m)."""
        key = (i, g, memory)
        if key not in self._memo:
            self._memo[key] = self._plan(strategy, g, memory)
        return self._memo[key]

    def _plan(self, strategy, g: int, memory: int) -> tuple:
        dom, game, node, reveal = self._domain, self._game, self._states.node, self._reveal
        s, m, time = g, memory, 0.0
        for _ in range(game.num_states + 1):            # roll forward with input none
            if reveal[s] >= 0:
                break                                   # a reveal at a candidate's look pose
            a, m2 = strategy.move(m, s, NONE)
            if a in self._stops:
                break                                   # charging at the dock, or stuck
            time += float(dom.cost[s, NONE, a])
            s, m = int(game.delta[s, NONE, a]), m2
        goal, state = self.goal_at(int(node[s])), s
        a = strategy.move(memory, g, NONE)[0] if reveal[g] < 0 else NO_ACTION
        nxt = g if a == NO_ACTION else int(game.delta[g, NONE, a])
        waypoint = self.goal_at(int(node[nxt]))
        if s != g and node[s] == node[g]:
            # a look again after a miss: the robot must leave the look pose and come back
            # (a look is made on arrival), so the goal is the way out first
            goal, state = waypoint, nxt
            time = float(dom.cost[g, NONE, a])          # the way out only
        return goal, waypoint, time, state
