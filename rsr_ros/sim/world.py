"""The pybullet world built from the FloorPlan: floor, wall boxes with door gaps, dock marker.

Walls are the union of every room's and the corridor's rectangle edges plus the outline;
collinear overlapping edges are merged and each room's door cuts a ``door_width`` gap
into the edge it lies on.  Positions are metres in frame ``map`` (z up, floor at z = 0).
"""
from __future__ import annotations

from dataclasses import dataclass

import pybullet as p

from rsr_ros.domains.service_robot.floorplan import FloorPlan
from rsr_ros.errors import ConfigError

#: Coordinates closer than this (m) are the same line / the same interval end.
GEOM_EPS = 1e-6
#: Wall pieces shorter than this (m) are dropped.
MIN_WALL = 1e-3


@dataclass(frozen=True)
class Wall:
    """An axis-aligned wall segment: ``axis`` 'x' runs along x at y = ``at``, 'y' along y."""

    axis: str
    at: float
    lo: float
    hi: float


def _union(intervals):
    out = []
    for lo, hi in sorted((float(a), float(b)) for a, b in intervals):
        if out and lo <= out[-1][1] + GEOM_EPS:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return out


def _subtract(intervals, gaps):
    for g_lo, g_hi in gaps:
        nxt = []
        for lo, hi in intervals:
            if g_hi <= lo or g_lo >= hi:
                nxt.append([lo, hi])
                continue
            if g_lo - lo > MIN_WALL:
                nxt.append([lo, g_lo])
            if hi - g_hi > MIN_WALL:
                nxt.append([g_hi, hi])
        intervals = nxt
    return intervals


def wall_segments(fp: FloorPlan) -> list[Wall]:
    """The wall centre-lines of the floor plan, door gaps cut out (pure geometry)."""
    rects = [(r.x, r.y) for r in fp.rooms.values()]
    rects.append((fp.corridor_x, fp.corridor_y))
    rects.append(((0.0, float(fp.size[0])), (0.0, float(fp.size[1]))))
    lines: dict[tuple[str, float], list] = {}
    for (x0, x1), (y0, y1) in rects:
        for y in (y0, y1):
            lines.setdefault(('x', round(y, 6)), []).append((x0, x1))
        for x in (x0, x1):
            lines.setdefault(('y', round(x, 6)), []).append((y0, y1))
    gaps: dict[tuple[str, float], list] = {}
    half = 0.5 * fp.door_width
    for room in fp.rooms.values():
        dx, dy = room.door
        on = [('x', round(y, 6), dx) for y in room.y if abs(dy - y) < GEOM_EPS]
        on += [('y', round(x, 6), dy) for x in room.x if abs(dx - x) < GEOM_EPS]
        if not on:
            raise ConfigError(f'config key floorplan.rooms.{room.name}.door '
                              f'{room.door.tolist()} is not on a wall of the room')
        for axis, at, c in on:
            gaps.setdefault((axis, at), []).append((c - half, c + half))
    walls = []
    for (axis, at), ivs in sorted(lines.items()):
        for lo, hi in _subtract(_union(ivs), gaps.get((axis, at), [])):
            walls.append(Wall(axis, at, lo, hi))
    return walls


def wall_box(wall: Wall, thickness: float) -> tuple[list[float], list[float]]:
    """(centre xy, half extents xy) of a wall's box.  Ends are not extended (that would
    narrow door gaps); only the outline's outer corners keep a thickness/2 notch."""
    t = 0.5 * thickness
    mid, half = 0.5 * (wall.lo + wall.hi), 0.5 * (wall.hi - wall.lo)
    if wall.axis == 'x':
        return [mid, wall.at], [half, t]
    return [wall.at, mid], [t, half]


class World:
    """Static bodies of the apartment in a pybullet client; ``wall_ids`` for ray tests."""

    def __init__(self, client: int, fp: FloorPlan):
        self.client = client
        self.fp = fp
        self.walls = wall_segments(fp)
        c = {'physicsClientId': client}
        sx, sy = (float(v) for v in fp.size)
        floor = p.createCollisionShape(p.GEOM_PLANE, **c)
        self.floor_id = p.createMultiBody(0, floor, basePosition=[0.5 * sx, 0.5 * sy, 0.0], **c)
        p.changeDynamics(self.floor_id, -1, lateralFriction=1.0, **c)
        h = 0.5 * fp.wall_height
        self.wall_ids = []
        for wall in self.walls:
            (x, y), (hx, hy) = wall_box(wall, fp.wall_thickness)
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[hx, hy, h], **c)
            self.wall_ids.append(p.createMultiBody(0, shape, basePosition=[x, y, h], **c))
        # The dock: a flat marker without collision (the robot parks on it).
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=0.15, length=0.005,
                                  rgbaColor=[0.1, 0.6, 0.1, 1], **c)
        self.dock_id = p.createMultiBody(0, -1, vis, basePosition=[*fp.dock, 0.0025], **c)
