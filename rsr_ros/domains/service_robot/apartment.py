"""Service-robot configs with c candidate rooms, for the scaling benchmark (c up to 10).

c ≤ 8: the packaged floor plan (config/service_robot.yaml) with the first c rooms of
:data:`ROOM_ORDER` as candidates (c = 3 is the paper's R1, R4, R8; c = 8 every room).
c = 9, 10: a generated 12 m × 6 m apartment of the same corridor, dock, robot and battery,
with R1 at the far left and the remaining rooms split between the corridor's two sides
(:func:`apartment`).  The candidates are the uniform p (one strategy, as the benchmark
synthesizes one strategy per c).
"""
from __future__ import annotations

import copy
import os

from rsr_ros.domains.config import config_dir, load_yaml
from rsr_ros.errors import UsageError

#: Candidate rooms of the packaged floor plan, in the order the benchmark adds them.
ROOM_ORDER = ('R1', 'R4', 'R8', 'R2', 'R3', 'R5', 'R6', 'R7')
#: Most rooms :func:`apartment` lays out (two rows of at most 5 along a 9 m corridor, + R1).
MAX_ROOMS = 11
#: Corridor x range and the row depths (m) of the generated plan (the packaged geometry).
CORRIDOR_X = (3.0, 12.0)
TOP_Y, BOTTOM_Y = (3.5, 6.0), (0.0, 2.5)
#: The look pose sits this far (m) inside the room from its door.
LOOK_DEPTH = 1.3
#: Bottom-row doors sit at this fraction of the room's width (top row: the centre), so no
#: top and bottom door share a corridor point.
BOTTOM_DOOR_AT = 0.45


def apartment(rooms: int) -> dict:
    """The packaged config with a generated floor plan of ``rooms`` rooms R1..R<rooms>.

    R1 keeps its place left of the corridor; R2.. alternate between the top and bottom row,
    each row split evenly along the corridor, top doors at the room centres, bottom doors at
    BOTTOM_DOOR_AT of the width (no two doors share a corridor point), the look pose
    LOOK_DEPTH inside.
    """
    if not 2 <= rooms <= MAX_ROOMS:
        raise UsageError(f'apartment: rooms must be 2..{MAX_ROOMS}, got {rooms}')
    cfg = load_yaml(os.path.join(config_dir(), 'service_robot.yaml'))
    plan = cfg['floorplan']
    r1 = plan['rooms']['R1']
    others = rooms - 1
    top, bottom = (others + 1) // 2, others // 2
    out = {'R1': copy.deepcopy(r1)}
    names = iter(f'R{i}' for i in range(2, rooms + 1))
    x0, x1 = CORRIDOR_X
    for count, (ylo, yhi), door_y, sign, at in ((top, TOP_Y, TOP_Y[0], 1.0, 0.5),
                                                (bottom, BOTTOM_Y, BOTTOM_Y[1], -1.0,
                                                 BOTTOM_DOOR_AT)):
        width = (x1 - x0) / count if count else 0.0
        for i in range(count):
            a, b = x0 + i * width, x0 + (i + 1) * width
            cx = round(a + at * width, 4)
            out[next(names)] = {'x': [round(a, 4), round(b, 4)], 'y': [ylo, yhi],
                                'door': [cx, door_y],
                                'look': [cx, round(door_y + sign * LOOK_DEPTH, 4)]}
    plan['rooms'] = dict(sorted(out.items(), key=lambda kv: int(kv[0][1:])))
    plan['door_width'] = min(plan['door_width'], 0.5 * min(
        v['x'][1] - v['x'][0] for k, v in out.items() if k != 'R1'))
    cfg['human']['candidate_rooms'] = list(plan['rooms'])
    cfg['human']['spots'] = {k: list(v['look']) for k, v in plan['rooms'].items()}
    return cfg


def scaling_config(c: int) -> dict:
    """The benchmark's config with c candidate rooms (see the module docstring)."""
    if c <= len(ROOM_ORDER):
        cfg = load_yaml(os.path.join(config_dir(), 'service_robot.yaml'))
        cfg['human']['candidate_rooms'] = list(ROOM_ORDER[:c])
    else:
        cfg = apartment(c)
    n = len(cfg['human']['candidate_rooms'])
    cfg['candidates'] = [[1.0 / n] * n]
    return cfg
