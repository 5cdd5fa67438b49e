"""The human: a cylinder standing at ``human.spots[room]`` in one candidate room.

Between rounds it relocates to a room drawn from the schedule's true distribution for the
new round (the last entry with ``from_round`` ≤ round), with a seeded generator; it never
moves during a round (the paper's environment assumption, §V-A).
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from rsr_ros.sim.config import ScheduleEntry

#: Body size (m): a standing person, taller than the walls so rays at sensor height hit it.
HUMAN_RADIUS, HUMAN_HEIGHT = 0.15, 1.7


def distribution(schedule: tuple[ScheduleEntry, ...], round_index: int) -> tuple[float, ...]:
    """The true p for a round: the last schedule entry starting at or before it."""
    current = schedule[0].p
    for entry in schedule:
        if entry.from_round <= round_index:
            current = entry.p
    return current


def placements(seed: int, rooms, schedule: tuple[ScheduleEntry, ...], rounds: int) -> list:
    """The human's room in rounds 0 … rounds−1 of a run on ``seed``: the draws of the
    simulators' human generator (spawn key 0 of the seed; :class:`Human`, the kinematic
    robot), which depend on the seed and the schedule alone, not on the robot."""
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(1)[0])
    out = []
    for k in range(int(rounds)):
        q = np.asarray(distribution(schedule, k))
        out.append(rooms[int(rng.choice(len(rooms), p=q / q.sum()))])
    return out


class Human:
    """The human's pybullet body and room; ``relocate(round)`` draws the next room."""

    def __init__(self, client: int, rooms: tuple[str, ...], spots: dict[str, np.ndarray],
                 schedule: tuple[ScheduleEntry, ...], rng: np.random.Generator):
        self.client, self.rooms, self.spots = client, rooms, spots
        self.schedule, self.rng = schedule, rng
        c = {'physicsClientId': client}
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=HUMAN_RADIUS, height=HUMAN_HEIGHT,
                                     **c)
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=HUMAN_RADIUS, length=HUMAN_HEIGHT,
                                  rgbaColor=[0.9, 0.6, 0.2, 1], **c)
        self.room = rooms[0]
        self.body = p.createMultiBody(0, col, vis, basePosition=self._pos(self.room), **c)
        self.relocate(0)

    def _pos(self, room: str) -> list[float]:
        x, y = self.spots[room]
        return [float(x), float(y), 0.5 * HUMAN_HEIGHT]

    @property
    def xy(self) -> np.ndarray:
        return np.asarray(self.spots[self.room], float)

    def place(self, room: str) -> None:
        """Put the human in a candidate room (tests, scripted scenarios)."""
        if room not in self.spots:
            raise ValueError(f'{room!r} is not a candidate room ({", ".join(self.rooms)})')
        self.room = room
        p.resetBasePositionAndOrientation(self.body, self._pos(room), [0, 0, 0, 1],
                                          physicsClientId=self.client)

    def relocate(self, round_index: int) -> str:
        """Draw the room for ``round_index`` from the schedule and move there."""
        q = np.asarray(distribution(self.schedule, round_index))
        self.place(self.rooms[int(self.rng.choice(len(self.rooms), p=q / q.sum()))])
        return self.room
