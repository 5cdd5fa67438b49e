"""The floor plan as an occupancy grid with an exact wall-clearance field (no rclpy).

Cells are ``RESOLUTION`` m squares covering the outline plus ``BORDER`` m; row-major from the
cell at ``origin`` (bottom left), as ``nav_msgs/OccupancyGrid`` stores them.  ``clearance``
holds, per cell centre, the distance (m) to the nearest wall box (0 inside a wall) — computed
analytically from ``world.wall_segments``, so no rasterisation error enters the planner's
safety margins.  Obstacle points seen by the laser (``set_obstacles``) lower it further.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from rsr_ros.domains.service_robot.floorplan import FloorPlan
from rsr_ros.sim.world import wall_box, wall_segments

#: Cell size (m): Nav2's and TurtleBot3's default map resolution.
RESOLUTION = 0.05
#: Margin (m) of the grid beyond the floor plan's outline (holds the outline's outer half).
BORDER = 0.1
#: Seen obstacles lower the clearance of cells up to this far (m): beyond it nothing that
#: uses the clearance (planner margins, inflation cost) can tell the difference.
OBSTACLE_REACH = 1.0
#: OccupancyGrid cell values (ROS convention: 0 free, 100 occupied).
FREE, OCCUPIED = 0, 100


def box_distance(xy: np.ndarray, centre, half) -> np.ndarray:
    """Distance of points ``xy`` [..., 2] to an axis-aligned box (0 inside)."""
    d = np.abs(xy - np.asarray(centre, float)) - np.asarray(half, float)
    return np.hypot(np.maximum(d[..., 0], 0.0), np.maximum(d[..., 1], 0.0))


class OccupancyMap:
    """Grid geometry, the static wall clearance and the current (static + seen) clearance."""

    def __init__(self, fp: FloorPlan, resolution: float = RESOLUTION):
        self.fp, self.resolution = fp, float(resolution)
        self.origin = np.array([-BORDER, -BORDER])
        self.width = int(np.ceil((float(fp.size[0]) + 2 * BORDER) / resolution))
        self.height = int(np.ceil((float(fp.size[1]) + 2 * BORDER) / resolution))
        ix, iy = np.meshgrid(np.arange(self.width), np.arange(self.height))
        self.centres = self.origin + (np.stack([ix, iy], axis=-1) + 0.5) * resolution
        self.walls = [wall_box(w, fp.wall_thickness) for w in wall_segments(fp)]
        static = np.full((self.height, self.width), np.inf)
        for centre, half in self.walls:
            static = np.minimum(static, box_distance(self.centres, centre, half))
        self.static_clearance = static
        self.clearance = static.copy()
        self.obstacles = np.zeros((0, 2))

    # -- geometry -------------------------------------------------------------------------
    def cell(self, xy) -> tuple[int, int]:
        """(row, column) of the cell holding point xy, clipped to the grid."""
        c = np.floor((np.asarray(xy, float) - self.origin) / self.resolution).astype(int)
        return (int(np.clip(c[1], 0, self.height - 1)), int(np.clip(c[0], 0, self.width - 1)))

    def clearance_at(self, points) -> np.ndarray:
        """Current clearance (m) at each point [..., 2], read from its cell."""
        pts = np.asarray(points, float)
        c = np.floor((pts - self.origin) / self.resolution).astype(int)
        col = np.clip(c[..., 0], 0, self.width - 1)
        row = np.clip(c[..., 1], 0, self.height - 1)
        return self.clearance[row, col]

    def static_clearance_at(self, points) -> np.ndarray:
        """Wall clearance (m) of each point's cell centre (walls only, no seen obstacles)."""
        pts = np.asarray(points, float)
        c = np.floor((pts - self.origin) / self.resolution).astype(int)
        col = np.clip(c[..., 0], 0, self.width - 1)
        row = np.clip(c[..., 1], 0, self.height - 1)
        return self.static_clearance[row, col]

    def wall_clearance(self, points) -> np.ndarray:
        """Exact distance (m) of points [..., 2] to the nearest wall box."""
        pts = np.asarray(points, float)
        out = np.full(pts.shape[:-1], np.inf)
        for centre, half in self.walls:
            out = np.minimum(out, box_distance(pts, centre, half))
        return out

    # -- seen obstacles ---------------------------------------------------------------------
    def set_obstacles(self, points) -> bool:
        """Replace the seen obstacle points (m, [n, 2]); True when the clearance changed."""
        pts = np.asarray(points, float).reshape(-1, 2)
        if pts.shape == self.obstacles.shape and np.array_equal(pts, self.obstacles):
            return False
        self.obstacles = pts
        if not len(pts):
            self.clearance = self.static_clearance.copy()
        else:
            self.clearance = self.static_clearance.copy()
            (r0, c0), (r1, c1) = (self.cell(pts.min(axis=0) - OBSTACLE_REACH),
                                  self.cell(pts.max(axis=0) + OBSTACLE_REACH))
            window = (slice(r0, r1 + 1), slice(c0, c1 + 1))
            centres = self.centres[window]
            d, _ = cKDTree(pts).query(centres.reshape(-1, 2))
            self.clearance[window] = np.minimum(self.static_clearance[window],
                                                d.reshape(centres.shape[:2]))
        return True

    # -- nav_msgs/OccupancyGrid ---------------------------------------------------------
    def occupancy(self) -> np.ndarray:
        """Cell values (int8 [height, width]): OCCUPIED where a cell overlaps a wall."""
        inside = self.static_clearance <= 0.5 * self.resolution
        return np.where(inside, OCCUPIED, FREE).astype(np.int8)

    def grid_fields(self) -> dict:
        """The ``info`` and ``data`` fields of an OccupancyGrid as plain values (no header)."""
        return {'info': {'resolution': self.resolution, 'width': self.width,
                         'height': self.height,
                         'origin': {'position': {'x': float(self.origin[0]),
                                                 'y': float(self.origin[1]), 'z': 0.0},
                                    'orientation': {'w': 1.0}}},
                'data': self.occupancy().reshape(-1).tolist()}
