"""The headless service-robot simulator: world + robot + navigation + battery + human + sensing.

``Simulation(config, seed)`` owns one pybullet DIRECT client.  ``step()`` advances simulated
time by the fixed ``time_step`` (bullet sub-steps it ``physics_substeps`` times).  Everything
random (the human's rooms, detections, encoder noise) draws from generators spawned from
``seed``, so a seed fixes the whole run.  Rounds (paper §V-A): a round ends when the robot,
having reported the human seen, arrives back at the dock; the human then relocates.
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
from rsr_ros.sim.navigation import Navigator
from rsr_ros.sim.robot import Odometry, Robot
from rsr_ros.sim.sensing import Observation, Sensor
from rsr_ros.sim.world import World

#: Gravity (m/s²).
GRAVITY = 9.81
#: Physics steps run before t = 0 so the robot rests on its wheels and casters.
SETTLE_STEPS = 10


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    yaw: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


class Simulation:
    """One simulated episode; see the module docstring.  Use as a context manager or close()."""

    def __init__(self, config: SimConfig | None = None, seed: int = 0,
                 start: str = 'dock', start_yaw: float = 0.0):
        self.config = config or SimConfig.load()
        self.seed = int(seed)
        sp = self.config.sim
        rng_human, rng_sensor, rng_odom = (np.random.default_rng(s) for s in
                                           np.random.SeedSequence(self.seed).spawn(3))
        self.client = p.connect(p.DIRECT)
        c = {'physicsClientId': self.client}
        p.resetSimulation(**c)
        p.setGravity(0, 0, -GRAVITY, **c)
        p.setTimeStep(sp.time_step, **c)
        p.setPhysicsEngineParameter(numSubSteps=sp.physics_substeps,
                                    deterministicOverlappingPairs=1, **c)
        self.fp = self.config.floorplan
        self.world = World(self.client, self.fp)
        start_xy = self.fp.positions[self.fp.node(start)]
        self.robot = Robot(self.client, self.config.urdf_path, self.config.robot, start_xy,
                           start_yaw)
        self.battery = Battery(self.config.battery)
        self.navigator = Navigator(self.fp, self.config.robot.max_speed)
        self.human = Human(self.client, self.config.candidate_rooms, self.config.spots,
                           sp.schedule, rng_human)
        self.sensor = Sensor(self.client, self.fp, self.robot.body, self.config.robot.radius,
                             sp.sensor_height, sp.sensing_range, sp.missed_detection,
                             sp.false_alarm, rng_sensor)
        self.dt = sp.time_step
        self.steps = 0
        self.round = 0
        self.found = False          # human seen in this round
        self.observations: list[Observation] = []
        self._unread = 0
        for _ in range(SETTLE_STEPS):   # before t = 0: let the body settle on its wheels
            p.stepSimulation(**c)
        self._last_xy, _ = self.robot.true_pose()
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
        """Navigate to a waypoint (index or name, e.g. 'R4_look', 'dock'); returns its index."""
        return self.navigator.set_goal(goal, self.pose.xy)

    def goal_from_xy(self, xy) -> int:
        """The waypoint a goal position means: nearest in its region, else nearest overall."""
        xy = np.asarray(xy, float)
        node = self.fp.nearest_node(xy)
        if node is None:
            node = int(np.argmin(np.linalg.norm(self.fp.positions - xy, axis=1)))
        return node

    def step(self) -> None:
        """Advance simulated time by one fixed time step."""
        pose = self.pose
        was_arrived = self.navigator.arrived
        v, w = self.navigator.control(pose.xy, pose.yaw)
        if self.battery.empty_at is not None:
            v, w = 0.0, 0.0         # an empty battery stops the motors for good
        self.robot.command(v, w)
        p.stepSimulation(physicsClientId=self.client)
        self.steps += 1
        self.odometry.update(self.dt)
        xy, _ = self.robot.true_pose()
        ds = float(np.hypot(*(xy - self._last_xy)))
        self._last_xy = xy
        self.battery.update(self.dt, ds, self.docked, self.time)
        if self.navigator.arrived and not was_arrived:
            self._on_arrival(self.navigator.goal)

    def step_for(self, seconds: float) -> None:
        for _ in range(max(1, round(seconds / self.dt))):
            self.step()

    def run_to_goal(self, goal, timeout: float) -> float | None:
        """Set a goal and step until arrival; returns the time taken (s), None on timeout."""
        self.set_goal(goal)
        t0 = self.time
        while not self.navigator.arrived:
            if self.time - t0 > timeout:
                return None
            self.step()
        return self.time - t0

    def _on_arrival(self, node: int) -> None:
        name = self.fp.node_names[node]
        if name.endswith('_look'):
            room = name[:-len('_look')]
            visible = self.sensor.visible(self.robot.true_pose()[0], self.human)
            seen = self.sensor.detect(visible)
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
        xy, _ = self.robot.true_pose()
        v, w = self.robot.true_velocity()
        return (float(np.hypot(*(xy - self.fp.dock))) <= self.config.sim.dock_radius
                and abs(v) < STOPPED_SPEED and abs(w) < 10 * STOPPED_SPEED)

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
