"""What the run looks like: visualization_msgs/Marker contents as plain dicts (no rclpy).

Field names and constants are those of ``visualization_msgs/msg/Marker``, so the same dicts
become rclpy messages in sim_node and CDR records in the in-process loop's MCAP writer.
Everything is in frame ``map``.  ``static_markers`` (rooms, waypoint graph, dock) change
never; ``state_markers`` (goal, planned path, belief per room, active strategy) are
rebuilt on every change.  Namespaces let a viewer toggle each group.
"""
from __future__ import annotations

import math

import numpy as np

from rsr_ros.domains.service_robot.floorplan import FloorPlan

#: visualization_msgs/Marker type and action constants.
CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, SPHERE_LIST, TEXT = 1, 2, 3, 4, 5, 7, 9
ADD, DELETE = 0, 2
#: Colours (r, g, b, a).
WALL_GREY = (0.55, 0.55, 0.6, 1.0)
WAYPOINT_GREY = (0.6, 0.6, 0.6, 0.8)
DOCK_GREEN = (0.1, 0.7, 0.2, 0.9)
GOAL_ORANGE = (1.0, 0.55, 0.0, 0.9)
PATH_BLUE = (0.1, 0.4, 1.0, 0.9)
BELIEF_PURPLE = (0.6, 0.2, 0.8, 0.7)
TEXT_WHITE = (1.0, 1.0, 1.0, 1.0)
#: Sizes (m): line widths, sphere diameters, text height, the belief bar at p = 1.
LINE, WAYPOINT, TEXT_SIZE, BELIEF_BAR = 0.03, 0.08, 0.3, 1.5


def stamp(t: float) -> dict:
    sec = int(math.floor(t))
    return {'sec': sec, 'nanosec': min(999_999_999, int(round((t - sec) * 1e9)))}


def point(x, y, z=0.0) -> dict:
    return {'x': float(x), 'y': float(y), 'z': float(z)}


def marker(t: float, ns: str, mid: int, kind: int, *, xy=(0.0, 0.0), z=0.0,
           scale=(1.0, 1.0, 1.0), color=TEXT_WHITE, points=(), text='', action=ADD) -> dict:
    """One Marker as a dict (identity orientation, lifetime 0 = until replaced)."""
    return {'header': {'stamp': stamp(t), 'frame_id': 'map'}, 'ns': ns, 'id': int(mid),
            'type': kind, 'action': action,
            'pose': {'position': point(xy[0], xy[1], z), 'orientation': {'w': 1.0}},
            'scale': dict(zip('xyz', (float(s) for s in scale))),
            'color': dict(zip('rgba', (float(c) for c in color))),
            'points': list(points), 'text': text}


def static_markers(fp: FloorPlan, t: float = 0.0) -> list[dict]:
    """Room outlines and names, the waypoint graph, the dock."""
    out = []
    for k, room in enumerate(fp.rooms.values()):
        (x0, x1), (y0, y1) = room.x, room.y
        corners = [point(x0, y0), point(x1, y0), point(x1, y1), point(x0, y1), point(x0, y0)]
        out.append(marker(t, 'rooms', k, LINE_STRIP, scale=(LINE, 0, 0), color=WALL_GREY,
                          points=corners))
        out.append(marker(t, 'room_names', k, TEXT, xy=(0.5 * (x0 + x1), 0.5 * (y0 + y1)),
                          z=0.5, scale=(0, 0, TEXT_SIZE), text=room.name))
    pos = fp.positions
    out.append(marker(t, 'waypoints', 0, SPHERE_LIST,
                      scale=(WAYPOINT, WAYPOINT, WAYPOINT), color=WAYPOINT_GREY,
                      points=[point(*q) for q in pos]))
    out.append(marker(t, 'waypoints', 1, LINE_LIST, scale=(0.5 * LINE, 0, 0),
                      color=WAYPOINT_GREY,
                      points=[point(*pos[i]) for edge in fp.edges for i in edge]))
    out.append(marker(t, 'dock', 0, CYLINDER, xy=fp.dock, z=0.01, scale=(0.3, 0.3, 0.02),
                      color=DOCK_GREEN))
    return out


def state_markers(fp: FloorPlan, t: float, goal=None, path=(), belief=None,
                  strategy: str | None = None) -> list[dict]:
    """Goal (a sphere, deleted when None), the planned path, a bar and a label per room
    of ``belief`` ({room: p}), and the active strategy's name above the map."""
    out = []
    if goal is None:
        out.append(marker(t, 'goal', 0, SPHERE, action=DELETE))
    else:
        out.append(marker(t, 'goal', 0, SPHERE, xy=goal, z=0.1, scale=(0.25, 0.25, 0.25),
                          color=GOAL_ORANGE))
    pts = [point(*q, 0.02) for q in path]
    if len(pts) >= 2:
        out.append(marker(t, 'path', 0, LINE_STRIP, scale=(LINE, 0, 0), color=PATH_BLUE,
                          points=pts))
    else:
        out.append(marker(t, 'path', 0, LINE_STRIP, action=DELETE))
    for k, (room, p) in enumerate(sorted((belief or {}).items())):
        r = fp.rooms.get(room)
        if r is None:
            continue
        centre = np.array([0.5 * sum(r.x), 0.5 * sum(r.y)])
        height = max(1e-3, BELIEF_BAR * float(p))
        out.append(marker(t, 'belief', k, CYLINDER, xy=centre + [0.0, -0.5],
                          z=0.5 * height, scale=(0.4, 0.4, height), color=BELIEF_PURPLE))
        out.append(marker(t, 'belief_text', k, TEXT, xy=centre + [0.0, -0.5],
                          z=height + 0.2, scale=(0, 0, TEXT_SIZE), text=f'{room} {p:.2f}'))
    if strategy is not None:
        out.append(marker(t, 'strategy', 0, TEXT, xy=(0.5 * fp.size[0], fp.size[1] + 0.6),
                          z=0.5, scale=(0, 0, 1.5 * TEXT_SIZE),
                          text=f'active strategy: {strategy}'))
    return out
