"""Human detection by pybullet ray casts, with seeded missed detections and false alarms.

The human is *visible* from the robot when (1) both are in the same FloorPlan region,
(2) the human is within ``sensing_range`` and (3) at least one of three rays at sensor
height (to the human's centre and its left/right edges) hits the human before anything
else (walls block rays).  A *detection* is the visible flag passed through the sensor
model: P(seen | visible) = 1 - missed_detection, P(seen | not visible) = false_alarm.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from rsr_ros.domains.service_robot.floorplan import FloorPlan
from rsr_ros.sim.human import Human, HUMAN_RADIUS

#: Rays start this far (m) outside the robot's body so they do not hit the robot itself.
RAY_START_CLEARANCE = 0.02
#: Edge rays aim this fraction of the human's radius off its centre.
EDGE_FRACTION = 0.8


@dataclass(frozen=True)
class Observation:
    """One look into a room: ``seen`` is what the sensor reports, the rest is ground truth."""

    time: float          # s, simulated
    room: str            # room looked into
    seen: bool           # sensor output (after missed detection / false alarm)
    visible: bool        # ground truth line of sight
    human_room: str      # where the human actually is
    round_index: int     # round the look belongs to


class Sensor:
    """Ray-cast line-of-sight test plus the seeded detection model."""

    def __init__(self, client: int, fp: FloorPlan, robot_body: int, robot_radius: float,
                 height: float, sensing_range: float, missed: float, false_alarm: float,
                 rng: np.random.Generator):
        self.client, self.fp, self.robot_body = client, fp, robot_body
        self.robot_radius, self.height, self.range = robot_radius, height, sensing_range
        self.missed, self.false_alarm, self.rng = missed, false_alarm, rng

    def visible(self, xy, human: Human) -> bool:
        """Ground truth: same region, in range and an unobstructed ray (see module doc)."""
        xy = np.asarray(xy, float)
        if self.fp.region_of(xy) != human.room:
            return False
        delta = human.xy - xy
        dist = float(np.hypot(*delta))
        if dist > self.range:
            return False
        if dist < 1e-9:
            return True
        u = delta / dist
        side = np.array([-u[1], u[0]]) * HUMAN_RADIUS * EDGE_FRACTION
        start = xy + u * (self.robot_radius + RAY_START_CLEARANCE)
        z = self.height
        froms = [[*start, z]] * 3
        tos = [[*(human.xy + s), z] for s in (np.zeros(2), side, -side)]
        hits = p.rayTestBatch(froms, tos, physicsClientId=self.client)
        return any(h[0] == human.body for h in hits)

    def detect(self, visible: bool) -> bool:
        """The sensor model: one seeded draw per look (always drawn, for reproducibility)."""
        u = self.rng.random()
        return u >= self.missed if visible else u < self.false_alarm
