"""The headless service-robot simulator: world + robot + navigation + battery + human + sensing.

``Simulation(config, seed)`` owns one pybullet DIRECT client.  ``step()`` advances simulated
time by the fixed ``time_step`` (bullet sub-steps it ``SimParams.substeps`` times).  Everything
random (the human's rooms, detections, encoder noise) draws from generators spawned from
``seed``, so a seed fixes the whole run; the detections are common random numbers, the same
for every robot that looks into the same room as often in a round (``sensing.LookDraws``).
Rounds (paper §V-A): a round ends when the robot, having reported the human seen, arrives
back at the dock; the human then relocates.
Observations are made once per arrival at a room's look pose (navigation goal reached).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import pybullet as p

from rsr_ros.sim.battery import Battery, STOPPED_SPEED
from rsr_ros.sim.config import SimConfig
from rsr_ros.sim.human import distribution, Human
from rsr_ros.sim.mapgrid import OccupancyMap
from rsr_ros.sim.navigation import Navigator, resolve_waypoint
from rsr_ros.sim.pathnav import ABORTED, ACTIVE, PlannerNavigator, SUCCEEDED
from rsr_ros.sim.robot import Odometry, Robot
from rsr_ros.sim.scan import Lidar, Scan
from rsr_ros.sim.sensing import LOOK_STREAM, LookDraws, Observation, Sensor
from rsr_ros.sim.world import World

#: Gravity (m/s²).
GRAVITY = 9.81
#: Physics steps run before t = 0 so the robot rests on its wheels and casters.
SETTLE_STEPS = 10
#: Arrival within this distance (m) of a look pose or the dock counts as being there
#: (Nav2's default xy_goal_tolerance).
DECISION_TOLERANCE = 0.25
#: Goals closer than this (m) to the active one are the same goal.
SAME_GOAL = 1e-3
#: At rest: a robot commanded to stand still whose forward speed (m/s) and yaw rate (rad/s)
#: are below these.  Physics is not stepped then until a command moves it: Bullet would
#: leave the body where it is, and a standing step costs as much as a moving one (the demo's
#: robot stands, charging, in ~1/4 of its steps).
REST_SPEED, REST_TURN = 1e-4, 1e-3


@dataclass(frozen=True)
class NavEvent:
    """A navigation status change: goal (x, y) became ``status`` (active, succeeded,
    aborted) at simulated ``time``; ``reason`` says why an abort happened."""

    time: float
    goal: tuple[float, float]
    status: str
    reason: str = ''


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    yaw: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


class Simulation:
    """One simulated episode; see the module docstring.  Use as a context manager or close().

    ``config.sim.navigation`` picks the navigator: 'waypoints' follows the FloorPlan's
    graph, 'planner' plans through free space (``pathnav``).  ``drive(v, w, hold)``
    overrides either, as an external controller's ``cmd_vel`` does.
    """

    def __init__(self, config: SimConfig | None = None, seed: int = 0,
                 start: str = 'dock', start_yaw: float = 0.0):
        self.config = config or SimConfig.load()
        self.seed = int(seed)
        sp = self.config.sim
        # spawn keys: 0 the human, 1 the looks (LookDraws, keyed further by round and room),
        # 2 the encoders, 3 injected navigation failures
        rng_human, rng_odom, rng_fail = (
            np.random.default_rng(s) for i, s in
            enumerate(np.random.SeedSequence(self.seed).spawn(4)) if i != LOOK_STREAM)
        self.client = p.connect(p.DIRECT)
        c = {'physicsClientId': self.client}
        p.resetSimulation(**c)
        p.setGravity(0, 0, -GRAVITY, **c)
        p.setTimeStep(sp.time_step, **c)
        p.setPhysicsEngineParameter(numSubSteps=sp.substeps,
                                    deterministicOverlappingPairs=1, **c)
        self.fp = self.config.floorplan
        self.world = World(self.client, self.fp)
        start_xy = self.fp.positions[self.fp.node(start)]
        self.robot = Robot(self.client, self.config.urdf_path, self.config.robot, start_xy,
                           start_yaw)
        self.battery = Battery(self.config.battery)
        self.grid = OccupancyMap(self.fp)
        self.planner_mode = sp.navigation == 'planner'
        if self.planner_mode:
            self.navigator = PlannerNavigator(self.grid, self.config.robot.radius,
                                              self.config.robot.max_speed, sp.failures,
                                              rng_fail)
        else:
            self.navigator = Navigator(self.fp, self.config.robot.max_speed)
        self.lidar = Lidar(self.client, self.config.robot.radius, sp.sensor_height,
                           sp.scan_rays, sp.scan_range)
        self.scan: Scan | None = None
        self.nav_events: list[NavEvent] = []
        self._nav_unread = 0
        self._nav_status = 'idle'
        self._external: tuple[float, float, float] | None = None
        self._rest_at: str | None = None
        self.human = Human(self.client, self.config.candidate_rooms, self.config.spots,
                           sp.schedule, rng_human)
        self.sensor = Sensor(self.client, self.fp, self.robot.body, self.config.robot.radius,
                             sp.sensor_height, sp.sensing_range, sp.missed_detection,
                             sp.false_alarm, LookDraws(self.seed, self.fp.rooms))
        self.dt = sp.time_step
        self.steps = 0
        self.round = 0
        self.found = False          # human seen in this round
        self.observations: list[Observation] = []
        self._unread = 0
        for _ in range(SETTLE_STEPS):   # before t = 0: let the body settle on its wheels
            p.stepSimulation(**c)
        self._state = self.robot.state()      # the body's truth after the last physics step
        self._last_xy = self._state[0]
        # the state whose dock test is known (a step without physics keeps the state)
        self._rest_of, self._rest_docked = None, False
        self.odometry = Odometry(self.robot, sp.encoder_noise, rng_odom)

    # -- lifecycle --------------------------------------------------------------------
    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- commands ---------------------------------------------------------------------
    def set_goal(self, goal) -> int:
        """Navigate to a waypoint (index or name, e.g. 'R4_look', 'dock'); returns its index.
        In planner mode the robot drives to the waypoint's position through free space."""
        if self.planner_mode:
            node = resolve_waypoint(self.fp, goal)
            self.set_goal_xy(self.fp.positions[node])
            return node
        node = self.navigator.set_goal(goal, self.pose.xy)
        self._nav_event(ACTIVE)
        return node

    def set_goal_xy(self, xy) -> None:
        """Navigate to a position (m, map): the exact point in planner mode, the waypoint
        it means (``goal_from_xy``) in waypoint mode.  The goal being driven to, sent
        again, changes nothing; sent after it was aborted, it is tried again."""
        if not self.planner_mode:
            self.set_goal(self.goal_from_xy(xy))
            return
        goal = self.navigator.goal
        if (self._nav_status == ACTIVE and goal is not None
                and np.hypot(*(np.asarray(xy, float) - goal)) < SAME_GOAL):
            return      # a re-sent goal (a latched topic, a periodic re-publish): keep going
        status = self.navigator.set_goal(xy, self.pose.xy, self.time)
        self._nav_event(ACTIVE)
        if status == ABORTED:
            self._nav_event(ABORTED)

    def drive(self, v: float, w: float, hold: float) -> None:
        """External velocity command (m/s, rad/s) for the next ``hold`` simulated seconds;
        the navigator pauses meanwhile and resumes its goal afterwards."""
        self._external = (float(v), float(w), self.time + float(hold))

    @property
    def external(self) -> bool:
        """True while an external command drives the robot."""
        return self._external is not None and self.time < self._external[2]

    @property
    def goal_xy(self) -> np.ndarray | None:
        """The current navigation goal's position, None without one."""
        nav = self.navigator
        if self.planner_mode:
            return nav.goal
        return None if nav.goal is None else self.fp.positions[nav.goal]

    @property
    def nav_status(self) -> str:
        """'idle', 'active', 'succeeded' or 'aborted' (the last goal's outcome)."""
        return self._nav_status

    def _nav_event(self, status: str) -> None:
        goal = self.goal_xy
        xy = (float(goal[0]), float(goal[1])) if goal is not None else (math.nan, math.nan)
        reason = getattr(self.navigator, 'reason', '') if status == ABORTED else ''
        self._nav_status = status
        self.nav_events.append(NavEvent(self.time, xy, status, reason))

    def pop_nav_events(self) -> list[NavEvent]:
        """Navigation status changes since the last call."""
        new = self.nav_events[self._nav_unread:]
        self._nav_unread = len(self.nav_events)
        return new

    def goal_from_xy(self, xy) -> int:
        """The waypoint a goal position means: nearest in its region, else nearest overall."""
        xy = np.asarray(xy, float)
        node = self.fp.nearest_node(xy)
        if node is None:
            node = int(np.argmin(np.linalg.norm(self.fp.positions - xy, axis=1)))
        return node

    def step(self) -> None:
        """Advance simulated time by one fixed time step (the loop's hot path: the robot's
        truth is read once per step)."""
        odometry = self.odometry
        nav = self.navigator
        was_arrived = nav.arrived
        if self.external:
            v, w, _ = self._external
        elif self.planner_mode:
            if self._external is not None:
                self._external = None
                nav.resume(self.time)
            v, w = nav.control(odometry.xy, odometry.yaw, self.time)
        else:
            self._external = None
            v, w = nav.control(odometry.xy, odometry.yaw)
        if self.battery.empty_at is not None:
            v, w = 0.0, 0.0         # an empty battery stops the motors for good
        self.robot.command(v, w)
        state = self._state
        if not (v == 0.0 and w == 0.0 and abs(state[2]) < REST_SPEED
                and abs(state[3]) < REST_TURN):
            p.stepSimulation(physicsClientId=self.client)
            state = self._state = self.robot.state()
        self.steps += 1
        odometry.update(self.dt, state)
        xy = state[0]
        if state is self._rest_of:      # at rest: the body has not moved since the last step
            ds, docked = 0.0, self._rest_docked
        else:       # np.hypot on the components: the float of np.hypot(*(xy - last))
            last = self._last_xy
            ds = float(np.hypot(xy[0] - last[0], xy[1] - last[1]))
            docked = self._rest_docked = self._docked(*state)
            self._rest_of = state
        self._last_xy = xy
        self.battery.update(self.dt, ds, docked, self.time)
        sp = self.config.sim
        if sp.scan_rate > 0 and (self.scan is None
                                 or self.time + 1e-9 >= self.scan.time + 1.0 / sp.scan_rate):
            truth = self.true_pose
            self.scan = self.lidar.scan(self.time, truth.x, truth.y, truth.yaw)
            if self.planner_mode:
                nav.observe(self.scan, self.pose.xy, self.time)
        if nav.arrived and not was_arrived:
            self._nav_event(SUCCEEDED)
            if self.planner_mode:
                self._arrive_near(xy)
            else:
                self._on_arrival(nav.goal)
        elif self.planner_mode and self._nav_status == ACTIVE and nav.status == ABORTED:
            self._nav_event(ABORTED)
        if self.external:
            self._rest_check(xy)

    def decision_point(self, xy) -> int | None:
        """The look pose or dock within DECISION_TOLERANCE of xy, None if none is."""
        for i, name in enumerate(self.fp.node_names):
            if (name == 'dock' or name.endswith('_look')) and \
                    np.hypot(*(self.fp.positions[i] - xy)) <= DECISION_TOLERANCE:
                return i
        return None

    def _arrive_near(self, xy) -> None:
        node = self.decision_point(xy)
        if node is not None:
            self._rest_at = self.fp.node_names[node]
            self._on_arrival(node)

    def _rest_check(self, xy) -> None:
        """Under external control, coming to rest at a look pose or the dock is an arrival
        there (once per visit: the robot must leave it before it counts again)."""
        node = self.decision_point(xy)
        name = None if node is None else self.fp.node_names[node]
        if name is None:
            self._rest_at = None
            return
        v, w = self.robot.true_velocity()
        if name != self._rest_at and abs(v) < STOPPED_SPEED and abs(w) < 10 * STOPPED_SPEED:
            self._rest_at = name
            self._on_arrival(node)

    def step_for(self, seconds: float) -> None:
        for _ in range(max(1, round(seconds / self.dt))):
            self.step()

    def run_to_goal(self, goal, timeout: float) -> float | None:
        """Set a goal and step until arrival; returns the time taken (s), None on timeout
        or abort."""
        self.set_goal(goal)
        t0 = self.time
        while not self.navigator.arrived:
            if self.time - t0 > timeout or self._nav_status == ABORTED:
                return None
            self.step()
        return self.time - t0

    def _on_arrival(self, node: int) -> None:
        name = self.fp.node_names[node]
        if name.endswith('_look'):
            room = name[:-len('_look')]
            visible = self.sensor.visible(self.robot.true_pose()[0], self.human)
            seen = self.sensor.detect(visible, self.round, room)
            self.observations.append(Observation(self.time, room, seen, visible,
                                                 self.human.room, self.round))
            # A report "seen" ends the round (as in belief_node), even a false alarm; the
            # observation keeps the truth (visible, human_room) for evaluation.
            if seen:
                self.found = True
        elif name == 'dock' and self.found:
            self.new_round()

    def new_round(self) -> str:
        """End the round: the human relocates for the next one (drawn from the schedule)."""
        self.round += 1
        self.found = False
        return self.human.relocate(self.round)

    def pop_observations(self) -> list[Observation]:
        """Observations made since the last call (all of them stay in ``observations``)."""
        new = self.observations[self._unread:]
        self._unread = len(self.observations)
        return new

    # -- accessors --------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated seconds since start (steps × time_step, exact)."""
        return self.steps * self.dt

    @property
    def pose(self) -> Pose:
        """Odometry pose (ground truth unless encoder noise is configured)."""
        return Pose(float(self.odometry.xy[0]), float(self.odometry.xy[1]),
                    float(self.odometry.yaw))

    @property
    def true_pose(self) -> Pose:
        xy, yaw = self.robot.true_pose()
        return Pose(float(xy[0]), float(xy[1]), yaw)

    @property
    def velocity(self) -> tuple[float, float]:
        """(forward m/s, yaw rate rad/s) from odometry."""
        return self.odometry.v, self.odometry.w

    @property
    def docked(self) -> bool:
        """Within ``dock_radius`` of the dock and stopped: the charger is connected."""
        return self._docked(*self.robot.state())

    def _docked(self, xy, yaw, v, w) -> bool:
        # stopped first: a moving robot (most steps) needs no distance
        if not (abs(v) < STOPPED_SPEED and abs(w) < 10 * STOPPED_SPEED):
            return False
        dock = self.fp.dock
        return float(np.hypot(xy[0] - dock[0], xy[1] - dock[1])) <= self.config.sim.dock_radius

    @property
    def arrived(self) -> bool:
        return self.navigator.arrived

    @property
    def nearest_node(self) -> int | None:
        return self.fp.nearest_node(self.true_pose.xy)

    @property
    def region(self) -> str | None:
        return self.fp.region_of(self.true_pose.xy)

    @property
    def human_room(self) -> str:
        return self.human.room

    @property
    def true_distribution(self) -> tuple[float, ...]:
        return distribution(self.config.sim.schedule, self.round)

    def heading_to(self, xy) -> float:
        pose = self.true_pose
        return math.atan2(xy[1] - pose.y, xy[0] - pose.x)
