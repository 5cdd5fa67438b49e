"""A 2-D laser scanner from pybullet ray casts (``p.rayTestBatch``), LDS-01-like.

``n`` rays at ``height`` above the floor, counter-clockwise from ``angle_min`` = -π in the
robot's frame (REP 103: x forward), each from just outside the robot's body to
``range_max``.  A ray that hits nothing reports ``inf`` (REP 117: no return in range).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import pybullet as p

#: TurtleBot3 LDS-01: 360 rays, 0.12–3.5 m.
DEFAULT_RAYS, RANGE_MIN, DEFAULT_RANGE = 360, 0.12, 3.5
#: Rays start this far (m) outside the robot's body so they never hit the robot.
START_CLEARANCE = 0.01


@dataclass(frozen=True)
class Scan:
    """One sweep: ranges (m, inf = nothing in range) at ``angles`` (rad, robot frame),
    taken at ``time`` from pose (x, y, yaw)."""

    time: float
    pose: tuple[float, float, float]
    angle_min: float
    angle_increment: float
    ranges: np.ndarray
    range_max: float

    @property
    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))

    def points(self) -> np.ndarray:
        """Hit points (m, map frame) [k, 2] of the rays that returned."""
        x, y, yaw = self.pose
        ok = np.isfinite(self.ranges)
        a = self.angles[ok] + yaw
        r = self.ranges[ok]
        return np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])


class Lidar:
    """Casts ``n`` rays per scan around the robot body in a pybullet client."""

    def __init__(self, client: int, robot_radius: float, height: float,
                 n: int = DEFAULT_RAYS, range_max: float = DEFAULT_RANGE):
        self.client, self.height, self.n, self.range_max = client, height, int(n), range_max
        self.start = max(RANGE_MIN, robot_radius + START_CLEARANCE)
        self.angle_min, self.angle_increment = -math.pi, 2.0 * math.pi / self.n

    def scan(self, time: float, x: float, y: float, yaw: float) -> Scan:
        """Ranges measured from the sensor at (x, y) heading ``yaw`` (rad)."""
        a = yaw + self.angle_min + self.angle_increment * np.arange(self.n)
        u = np.column_stack([np.cos(a), np.sin(a)])
        z = np.full((self.n, 1), self.height)
        froms = np.hstack([np.array([x, y]) + self.start * u, z])
        tos = np.hstack([np.array([x, y]) + self.range_max * u, z])
        hits = p.rayTestBatch(froms.tolist(), tos.tolist(), physicsClientId=self.client)
        frac = np.array([h[2] if h[0] >= 0 else np.inf for h in hits])
        ranges = self.start + frac * (self.range_max - self.start)
        return Scan(time, (x, y, yaw), self.angle_min, self.angle_increment, ranges,
                    self.range_max)
