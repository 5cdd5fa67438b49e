"""Human detection by pybullet ray casts, with seeded missed detections and false alarms.

The human is *visible* from the robot when (1) both are in the same FloorPlan region,
(2) the human is within ``sensing_range`` and (3) at least one of three rays at sensor
height (to the human's centre and its left/right edges) hits the human before anything
else (walls block rays).  A *detection* is the visible flag passed through the sensor
model: P(seen | visible) = 1 - missed_detection, P(seen | not visible) = false_alarm.

The draws are common random numbers (:class:`LookDraws`): the k-th look into room j in
round r reads u[r, j, k], a function of the seed alone, and misses iff u < missed_detection.
Every robot that makes the same looks on the same seed gets the same outcomes, whatever
it did before, so policies compared on one seed differ by their decisions, not by luck.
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
#: The seed's SeedSequence child the look draws descend from (the human's is 0): u[r, j, ·]
#: is the stream of spawn key (LOOK_STREAM, r, j).  Simulation and PointRobot spawn their
#: generators in the same order, so both read the same draws on one seed.
LOOK_STREAM = 1
#: Draws taken at once from a (round, room) stream (more follow when a round needs them).
LOOK_BLOCK = 8


@dataclass(frozen=True)
class Observation:
    """One look into a room: ``seen`` is what the sensor reports, the rest is ground truth."""

    time: float          # s, simulated
    room: str            # room looked into
    seen: bool           # sensor output (after missed detection / false alarm)
    visible: bool        # ground truth line of sight
    human_room: str      # where the human actually is
    round_index: int     # round the look belongs to


class LookDraws:
    """Common random numbers for the looks: u[r, j, k] in [0, 1) for the k-th look (k = 0,
    1, ...) into room j (its index in ``rooms``) in round r, a pure function of the seed.

    :meth:`draw` hands out the draw of the next look into a room in a round and counts it;
    only the current round's streams are kept (looks always belong to the current round).
    """

    def __init__(self, seed: int, rooms):
        self.seed = int(seed)
        self.index = {name: j for j, name in enumerate(rooms)}
        self._round: int | None = None
        self._streams: dict = {}        # room index -> (generator, draws so far)
        self._looks: dict = {}          # room index -> looks made this round

    def u(self, round_index: int, room: str, k: int) -> float:
        """u[r, j, k], without counting a look (tests, analyses)."""
        seq = np.random.SeedSequence(self.seed, spawn_key=(LOOK_STREAM, int(round_index),
                                                           self.index[room]))
        return float(np.random.default_rng(seq).random(int(k) + 1)[int(k)])

    def looks(self, round_index: int, room: str) -> int:
        """Looks into ``room`` counted so far in round ``round_index``."""
        return self._looks.get(self.index[room], 0) if round_index == self._round else 0

    def draw(self, round_index: int, room: str) -> float:
        """The draw of the next look into ``room`` in round ``round_index`` (counted)."""
        if round_index != self._round:
            self._round, self._streams, self._looks = int(round_index), {}, {}
        j = self.index[room]
        k = self._looks.get(j, 0)
        if j not in self._streams:
            seq = np.random.SeedSequence(self.seed, spawn_key=(LOOK_STREAM, self._round, j))
            self._streams[j] = (np.random.default_rng(seq), [])
        rng, drawn = self._streams[j]
        while len(drawn) <= k:
            drawn.extend(rng.random(LOOK_BLOCK).tolist())
        self._looks[j] = k + 1
        return drawn[k]


def detected(u: float, visible: bool, missed: float, false_alarm: float) -> bool:
    """The sensor model on one draw: a visible human is missed iff u < missed, an absent
    one is reported iff u < false_alarm."""
    return u >= missed if visible else u < false_alarm


class Sensor:
    """Ray-cast line-of-sight test plus the seeded detection model."""

    def __init__(self, client: int, fp: FloorPlan, robot_body: int, robot_radius: float,
                 height: float, sensing_range: float, missed: float, false_alarm: float,
                 draws: LookDraws):
        self.client, self.fp, self.robot_body = client, fp, robot_body
        self.robot_radius, self.height, self.range = robot_radius, height, sensing_range
        self.missed, self.false_alarm, self.draws = missed, false_alarm, draws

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

    def detect(self, visible: bool, round_index: int, room: str) -> bool:
        """The sensor model on this look's common random number (module docstring)."""
        return detected(self.draws.draw(round_index, room), visible, self.missed,
                        self.false_alarm)
