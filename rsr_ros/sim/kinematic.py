"""A kinematic point robot on the floor plan: the fault campaign's fast stand-in for pybullet.

The same world as :class:`rsr_ros.sim.simulation.Simulation` without physics: the robot
drives the floor plan's waypoint graph from its nearest waypoint to the goal at a speed
set per trip, the battery is :class:`rsr_ros.sim.battery.Battery` (the same drain and charge
model), a look is made on arrival at a candidate room's look pose and misses a present
human with probability ``missed_detection`` (the pybullet sensor's common random numbers,
``sensing.LookDraws`` on the same seed: independent, so more than the game's
``max_misses`` misses can happen), and a round ends on arrival at the dock after a
sighting, when the human relocates (drawn from the schedule).  A step is ``dt`` seconds
(default 0.25 s), about 10⁴ times faster than the physics loop, so a campaign of 10⁴
rounds takes minutes.

A trip's route can be changed by the caller (:meth:`PointRobot.set_goal` takes the route
as a list of points), which is how navigation faults — detours, corner cutting — enter.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rsr_ros.sim.battery import Battery
from rsr_ros.sim.config import SimConfig
from rsr_ros.sim.human import distribution
from rsr_ros.sim.sensing import detected, LookDraws, Observation

#: Simulated seconds per step.
DT = 0.25
#: Metres within which the robot is at a point of its route.
AT_POINT = 1e-6


@dataclass
class Trip:
    """One navigation goal: where it goes, along which points, how fast, since when."""

    goal: int                   # the waypoint the goal names
    route: list                 # [(x, y)] still to drive, the goal last
    speed: float                # m/s
    start: float                # sim s
    start_node: int             # the robot's nearest waypoint when the trip began


class PointRobot:
    """The point robot, its battery, the human and the looks; ``step()`` advances ``dt``."""

    def __init__(self, config: SimConfig, seed: int = 0, dt: float = DT):
        self.config, self.fp = config, config.floorplan
        self.dt = float(dt)
        # spawn key 0 the human, LOOK_STREAM the looks: as Simulation, so both draw alike
        self.rng_human = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(1)[0])
        self.rooms = tuple(config.candidate_rooms)
        self.draws = LookDraws(int(seed), self.fp.rooms)
        self.schedule = config.sim.schedule
        self.missed = float(config.sim.missed_detection)
        self.false_alarm = float(config.sim.false_alarm)
        self.battery = Battery(config.battery)
        self.xy = np.array(self.fp.positions[self.fp.node('dock')], dtype=float)
        self.time = 0.0
        self.round = 0
        self.found = False
        self.trip: Trip | None = None
        self.observations: list[Observation] = []
        self._unread = 0
        self.arrivals = 0           # trips completed
        self.human_room = self._draw(0)

    # -- the world -------------------------------------------------------------------------
    def _draw(self, round_index: int) -> str:
        q = np.asarray(distribution(self.schedule, round_index), dtype=float)
        return self.rooms[int(self.rng_human.choice(len(self.rooms), p=q / q.sum()))]

    def nearest_node(self, xy=None) -> int:
        """The robot's nearest waypoint (in its region; overall if the region has none)."""
        xy = self.xy if xy is None else np.asarray(xy, float)
        node = self.fp.nearest_node(xy)
        if node is None:
            node = int(np.argmin(np.linalg.norm(self.fp.positions - xy, axis=1)))
        return int(node)

    def waypoint_route(self, goal: int) -> list:
        """The graph route from the robot's nearest waypoint to ``goal``: [(x, y)]."""
        nodes = self.fp.path(self.nearest_node(), int(goal))
        return [tuple(self.fp.positions[n]) for n in nodes]

    def set_goal(self, goal: int, route=None, speed: float | None = None) -> Trip:
        """Drive to waypoint ``goal`` along ``route`` (default: the waypoint route) at
        ``speed`` m/s (default: the robot's ``nav_speed``)."""
        route = self.waypoint_route(goal) if route is None else list(route)
        route = [np.asarray(p, float) for p in route]
        while len(route) >= 2 and np.hypot(*(route[1] - self.xy)) < \
                np.hypot(*(route[1] - route[0])):
            route.pop(0)    # the robot is past the first point: a navigator plans from the pose
        self.trip = Trip(int(goal), route,
                         float(self.config.robot.nav_speed if speed is None else speed),
                         self.time, self.nearest_node())
        return self.trip

    @property
    def docked(self) -> bool:
        """At the dock and stopped (no trip under way)."""
        return self.trip is None and float(np.hypot(*(self.xy - self.fp.dock))) <= \
            self.config.sim.dock_radius

    # -- stepping --------------------------------------------------------------------------
    def step(self) -> Trip | None:
        """Advance ``dt``; returns the trip that completed in this step, if one did."""
        done, ds = None, 0.0
        if self.trip is not None and self.battery.empty_at is None:
            budget = self.trip.speed * self.dt
            route = self.trip.route
            while route and budget > 0:
                d = float(np.hypot(*(route[0] - self.xy)))
                if d <= budget + AT_POINT:
                    self.xy = route.pop(0).copy()
                    budget -= d
                    ds += d
                else:
                    self.xy = self.xy + (route[0] - self.xy) * (budget / d)
                    ds += budget
                    budget = 0.0
            if not route:
                done, self.trip = self.trip, None
        self.time += self.dt
        self.battery.update(self.dt, ds, self.docked, self.time)
        if done is not None:
            self.arrivals += 1
            self._on_arrival(done.goal)
        return done

    def _on_arrival(self, node: int) -> None:
        name = self.fp.node_names[node]
        if name.endswith('_look'):
            room = name[:-len('_look')]
            if room not in self.rooms:
                return
            visible = room == self.human_room
            seen = detected(self.draws.draw(self.round, room), visible, self.missed,
                            self.false_alarm)
            self.observations.append(Observation(self.time, room, seen, visible,
                                                 self.human_room, self.round))
            self.found = self.found or seen
        elif name == 'dock' and self.found:
            self.round += 1
            self.found = False
            self.human_room = self._draw(self.round)

    def pop_observations(self) -> list[Observation]:
        """Observations made since the last call."""
        new = self.observations[self._unread:]
        self._unread = len(self.observations)
        return new
