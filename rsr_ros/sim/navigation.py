"""Waypoint navigation: plan on the FloorPlan's waypoint graph, follow with turn-then-drive.

The path is ``FloorPlan.path(start, goal)`` where ``start`` is the waypoint of the robot's
region minimising (straight distance to it + graph distance to the goal), so a robot
between waypoints does not first drive back (see ``start_node``).  The controller turns on
the spot while the heading error exceeds ``TURN_IN_PLACE``, else drives at up to
``max_speed`` with a proportional heading correction, slowing down on the final approach.
"""
from __future__ import annotations

import math

import numpy as np

from rsr_ros.domains.service_robot.floorplan import FloorPlan
from rsr_ros.errors import UsageError

#: The goal is reached within this distance (m).
ARRIVAL_TOLERANCE = 0.08
#: An intermediate waypoint counts as passed within this distance (m).
WAYPOINT_TOLERANCE = 0.10
#: Heading error (rad) above which the robot turns in place before driving.
TURN_IN_PLACE = 0.35
#: Proportional gains: turn rate per heading error (1/s), speed per distance to goal (1/s).
K_HEADING, K_APPROACH = 2.5, 1.0
#: Turn-rate limit of the controller (rad/s), below the robot's hardware limit.
MAX_TURN = 1.8


def wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def region_nodes(fp: FloorPlan, region: str) -> list[int]:
    """Waypoints lying in a region ('corridor' or a room name; doors belong to both)."""
    if region == 'corridor':
        return [i for i, q in enumerate(fp.positions) if fp.in_corridor(q)]
    room = fp.rooms[region]
    return [i for i, q in enumerate(fp.positions) if room.contains(q)]


def resolve_waypoint(fp: FloorPlan, goal) -> int:
    """A waypoint index from an index or a name ('dock', 'R4_look', ...); UsageError if
    there is no such waypoint."""
    if isinstance(goal, str):
        try:
            return fp.node(goal)
        except Exception:
            raise UsageError(f'unknown waypoint {goal!r}; known: '
                             f'{", ".join(fp.node_names)}') from None
    goal = int(goal)
    if not 0 <= goal < len(fp.node_names):
        raise UsageError(f'waypoint index {goal} out of range 0..{len(fp.node_names) - 1}')
    return goal


class Navigator:
    """Follows waypoint paths to a goal waypoint; ``control`` returns (v, w) each step."""

    def __init__(self, fp: FloorPlan, max_speed: float):
        self.fp, self.max_speed = fp, max_speed
        self.goal: int | None = None
        self.path: list[int] = []
        self._next = 0
        self.arrived = True

    def resolve(self, goal) -> int:
        """A waypoint index from an index or a name ('dock', 'R4_look', ...)."""
        return resolve_waypoint(self.fp, goal)

    def start_node(self, xy, goal: int) -> int:
        """Where the path starts: a waypoint of the robot's region reachable in a straight
        line.  In the corridor a door counts only when the robot is in its gap, since the
        straight line to a door along the corridor would graze its jamb."""
        region = self.fp.region_of(xy)
        cands = region_nodes(self.fp, region) if region else range(len(self.fp.node_names))
        if region == 'corridor':
            near = 0.5 * self.fp.door_width
            cands = [i for i in cands if not self.fp.node_names[i].endswith('_door')
                     or np.linalg.norm(self.fp.positions[i] - xy) < near]
        cost = [np.linalg.norm(self.fp.positions[i] - xy) + self.fp.distance[i, goal]
                for i in cands]
        return int(list(cands)[int(np.argmin(cost))])

    def set_goal(self, goal, xy) -> int:
        """Plan from position xy to ``goal`` (index or name); returns the goal's index."""
        self.goal = self.resolve(goal)
        self.path = self.fp.path(self.start_node(np.asarray(xy, float), self.goal), self.goal)
        self._next = 0
        self.arrived = False
        return self.goal

    def cancel(self) -> None:
        self.goal, self.path, self.arrived = None, [], True

    @property
    def target(self) -> int | None:
        return self.path[self._next] if self.path and not self.arrived else None

    def remaining(self, xy) -> float:
        """Distance (m) still to drive along the path, 0 when arrived."""
        if self.arrived or not self.path:
            return 0.0
        pts = [np.asarray(xy, float)] + [self.fp.positions[i] for i in self.path[self._next:]]
        return float(sum(np.linalg.norm(b - a) for a, b in zip(pts, pts[1:])))

    def control(self, xy, yaw: float) -> tuple[float, float]:
        """(v m/s, w rad/s) toward the current waypoint; sets ``arrived`` at the goal."""
        if self.arrived or not self.path:
            return 0.0, 0.0
        v, w, self._next, self.arrived = follow(self.fp.positions[self.path], self._next, xy,
                                                yaw, self.max_speed)
        return v, w


def follow(points, index: int, xy, yaw: float, max_speed: float,
           arrival: float = ARRIVAL_TOLERANCE) -> tuple[float, float, int, bool]:
    """Turn-then-drive along a polyline: (v, w, next vertex index, arrived).

    Vertex ``index`` is the current target; an intermediate vertex counts as passed within
    WAYPOINT_TOLERANCE, the last one is reached within ``arrival``.
    """
    # plain floats (the simulator's every step): the same differences, np.hypot's float
    x, y = float(xy[0]), float(xy[1])
    last = index == len(points) - 1
    while True:
        px, py = points[index]
        dx, dy = float(px) - x, float(py) - y
        dist = float(np.hypot(dx, dy))
        if last and dist < arrival:
            return 0.0, 0.0, index, True
        if not last and dist < WAYPOINT_TOLERANCE:
            index += 1
            last = index == len(points) - 1
            continue
        break
    err = wrap(math.atan2(dy, dx) - yaw)
    w = max(-MAX_TURN, min(MAX_TURN, K_HEADING * err))
    if abs(err) > TURN_IN_PLACE:
        return 0.0, w, index, False
    v = max_speed * math.cos(err)
    if last:
        v = min(v, K_APPROACH * dist + 0.02)
    return v, w, index, False
