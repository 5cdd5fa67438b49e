"""The differential-drive robot in pybullet: URDF body, velocity-controlled wheel joints,
and odometry (ground truth, or dead reckoning from wheel encoders with optional noise).

Physics moves the robot: commands become wheel target velocities
(``VELOCITY_CONTROL``); only the initial placement sets a pose directly.
"""
from __future__ import annotations

import math

import numpy as np
import pybullet as p

from rsr_ros.errors import ConfigError
from rsr_ros.sim.config import RobotParams

#: Wheel motor torque limit (N m): enough to reach top speed in a few tenths of a second.
WHEEL_FORCE = 1.0
#: TurtleBot3 Burger's top turn rate (rad/s).
MAX_TURN_RATE = 2.84
#: Wheel and caster friction coefficients (casters slide: they are ball casters).
WHEEL_FRICTION, CASTER_FRICTION = 1.0, 0.0


def wheel_speeds(v: float, w: float, params: RobotParams) -> tuple[float, float]:
    """Wheel angular velocities (rad/s) for body speed v (m/s) and turn rate w (rad/s), scaled
    together so that neither wheel's rim exceeds ``max_speed`` (shape of the arc is kept)."""
    half = 0.5 * params.wheel_separation
    left, right = v - w * half, v + w * half
    peak = max(abs(left), abs(right))
    if peak > params.max_speed:
        left, right = left * params.max_speed / peak, right * params.max_speed / peak
    return left / params.wheel_radius, right / params.wheel_radius


def yaw_of(quat) -> float:
    x, y, z, w = quat
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class Robot:
    """The TurtleBot-like body; ``command(v, w)`` sets wheel targets for the next steps."""

    def __init__(self, client: int, urdf_path: str, params: RobotParams, start_xy,
                 start_yaw: float = 0.0):
        self.client = client
        self.params = params
        c = {'physicsClientId': client}
        z = params.wheel_radius + 0.001
        try:
            self.body = p.loadURDF(urdf_path, [float(start_xy[0]), float(start_xy[1]), z],
                                   p.getQuaternionFromEuler([0, 0, start_yaw]), **c)
        except p.error:
            raise ConfigError(f'robot.urdf: cannot load {urdf_path}') from None
        joints = {p.getJointInfo(self.body, j, **c)[1].decode(): j
                  for j in range(p.getNumJoints(self.body, **c))}
        try:
            self.left, self.right = joints['wheel_left_joint'], joints['wheel_right_joint']
        except KeyError:
            raise ConfigError(f'{urdf_path}: needs wheel_left_joint and wheel_right_joint') \
                from None
        for name, j in joints.items():
            friction = WHEEL_FRICTION if j in (self.left, self.right) else CASTER_FRICTION
            p.changeDynamics(self.body, j, lateralFriction=friction, rollingFriction=0.0,
                             spinningFriction=0.0, **c)
        self._wheels = None         # the wheel targets the motors hold
        self.command(0.0, 0.0)

    def command(self, v: float, w: float) -> None:
        """Drive at v (m/s) forward and w (rad/s) counter-clockwise via the wheel motors
        (the motors keep a target until it changes, so an unchanged one is not re-sent)."""
        w = max(-MAX_TURN_RATE, min(MAX_TURN_RATE, w))
        wheels = wheel_speeds(v, w, self.params)
        if wheels == self._wheels:
            return
        self._wheels = wheels
        for joint, target in zip((self.left, self.right), wheels):
            p.setJointMotorControl2(self.body, joint, p.VELOCITY_CONTROL,
                                    targetVelocity=target, force=WHEEL_FORCE,
                                    physicsClientId=self.client)

    def true_pose(self) -> tuple[np.ndarray, float]:
        """Ground-truth (xy, yaw) of base_link in ``map``."""
        pos, quat = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return np.array(pos[:2]), yaw_of(quat)

    def state(self) -> tuple[np.ndarray, float, float, float]:
        """Ground truth in one read, for the simulator's step: (xy, yaw, forward speed,
        yaw rate), the values of ``true_pose`` and ``true_velocity``."""
        pos, quat = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        lin, ang = p.getBaseVelocity(self.body, physicsClientId=self.client)
        yaw = yaw_of(quat)
        return np.array(pos[:2]), yaw, lin[0] * math.cos(yaw) + lin[1] * math.sin(yaw), ang[2]

    def true_velocity(self) -> tuple[float, float]:
        """Ground-truth (forward speed m/s, yaw rate rad/s) of base_link."""
        lin, ang = p.getBaseVelocity(self.body, physicsClientId=self.client)
        _, yaw = self.true_pose()
        return lin[0] * math.cos(yaw) + lin[1] * math.sin(yaw), ang[2]

    def wheel_angles(self) -> tuple[float, float]:
        s = p.getJointStates(self.body, [self.left, self.right], physicsClientId=self.client)
        return s[0][0], s[1][0]


class Odometry:
    """Pose estimate: ground truth when ``noise`` is 0, else wheel-encoder dead reckoning with
    each increment scaled by (1 + N(0, noise²)) from a seeded generator."""

    def __init__(self, robot: Robot, noise: float, rng: np.random.Generator):
        self.robot, self.noise, self.rng = robot, noise, rng
        self.xy, self.yaw = robot.true_pose()
        self._angles = robot.wheel_angles()
        self.v, self.w = 0.0, 0.0

    def update(self, dt: float, state=None) -> None:
        """Advance by dt; ``state``: the robot's ``state()`` of this step, if read already."""
        if self.noise == 0.0:
            self.xy, self.yaw, self.v, self.w = self.robot.state() if state is None else state
            return
        angles = self.robot.wheel_angles()
        r, sep = self.robot.params.wheel_radius, self.robot.params.wheel_separation
        dl, dr = ((a - b) * r * (1.0 + self.noise * self.rng.standard_normal())
                  for a, b in zip(angles, self._angles))
        self._angles = angles
        ds, dth = 0.5 * (dl + dr), (dr - dl) / sep
        mid = self.yaw + 0.5 * dth
        self.xy = self.xy + ds * np.array([math.cos(mid), math.sin(mid)])
        self.yaw = math.atan2(math.sin(self.yaw + dth), math.cos(self.yaw + dth))
        self.v, self.w = ds / dt, dth / dt
