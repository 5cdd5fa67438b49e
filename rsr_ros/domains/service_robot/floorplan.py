"""The 8-room floor plan: rooms, doors, dock and the waypoint graph derived from them.

One source of truth: the game abstraction (travel times, battery use) and the pybullet
world (walls, doors, navigation waypoints) are both built from this object, which is
read from ``config/service_robot.yaml``.
"""
from __future__ import annotations

from dataclasses import dataclass
import os

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from rsr_ros.domains.config import config_dir, in_range, interval, load_yaml, need, point, positive
from rsr_ros.errors import ConfigError

#: Corridor nodes keep this distance (m) from the corridor's end walls.
CORRIDOR_MARGIN = 0.3
#: Points this close (m) are the same waypoint.
SAME_POINT = 1e-6


@dataclass(frozen=True)
class Room:
    name: str
    x: tuple[float, float]
    y: tuple[float, float]
    door: np.ndarray
    look: np.ndarray

    def contains(self, p, margin: float = 0.0) -> bool:
        return (self.x[0] - margin <= p[0] <= self.x[1] + margin
                and self.y[0] - margin <= p[1] <= self.y[1] + margin)


class FloorPlan:
    """Rooms, corridor, dock and the waypoint graph (nodes with positions, edges in m)."""

    def __init__(self, cfg: dict, where: str = 'floorplan'):
        self.size = point(need(cfg, 'size', list, where), f'{where}.size')
        for k, axis in enumerate('xy'):
            in_range(float(self.size[k]), f'{where}.size ({axis})', 0.0, above=True)
        self.wall_thickness = positive(cfg, 'wall_thickness', where)      # m
        self.wall_height = positive(cfg, 'wall_height', where)
        self.door_width = positive(cfg, 'door_width', where)
        corridor = need(cfg, 'corridor', dict, where)
        self.corridor_x = interval(need(corridor, 'x', list, f'{where}.corridor'),
                                   f'{where}.corridor.x')
        self.corridor_y = interval(need(corridor, 'y', list, f'{where}.corridor'),
                                   f'{where}.corridor.y')
        self.dock = point(need(cfg, 'dock', list, where), f'{where}.dock')
        rooms = need(cfg, 'rooms', dict, where)
        if not rooms:
            raise ConfigError(f'config key {where}.rooms is empty')
        self.rooms: dict[str, Room] = {}
        for name, r in rooms.items():
            w = f'{where}.rooms.{name}'
            room = Room(name, interval(need(r, 'x', list, w), f'{w}.x'),
                        interval(need(r, 'y', list, w), f'{w}.y'),
                        point(need(r, 'door', list, w), f'{w}.door'),
                        point(need(r, 'look', list, w), f'{w}.look'))
            if not room.contains(room.look):
                raise ConfigError(f'config key {w}.look {room.look.tolist()} '
                                  'lies outside the room')
            if not room.contains(room.door):
                raise ConfigError(f'config key {w}.door {room.door.tolist()} is not on the room')
            self.rooms[name] = room
        if not self.in_corridor(self.dock):
            raise ConfigError(f'config key {where}.dock {self.dock.tolist()} '
                              'is not in the corridor')
        self._inside_outline(where)
        self._build_graph()

    def _inside_outline(self, where: str) -> None:
        """Every room, the corridor and the dock lie in the apartment [0, size] (metres)."""
        spans = [(f'{where}.corridor', self.corridor_x, self.corridor_y),
                 (f'{where}.dock', (self.dock[0],) * 2, (self.dock[1],) * 2)]
        spans += [(f'{where}.rooms.{r.name}', r.x, r.y) for r in self.rooms.values()]
        for field, xs, ys in spans:
            for axis, (lo, hi), top in (('x', xs, self.size[0]), ('y', ys, self.size[1])):
                if lo < 0 or hi > top:
                    raise ConfigError(f'config key {field} {axis} = [{lo:g}, {hi:g}] lies '
                                      f'outside the apartment [0, {top:g}] ({where}.size)')

    @classmethod
    def from_file(cls, path: str | None = None) -> 'FloorPlan':
        path = path or os.path.join(config_dir(), 'service_robot.yaml')
        return cls(need(load_yaml(path), 'floorplan', dict, os.path.basename(path)))

    # -- geometry ---------------------------------------------------------------------
    def in_corridor(self, p, margin: float = 0.0) -> bool:
        return (self.corridor_x[0] - margin <= p[0] <= self.corridor_x[1] + margin
                and self.corridor_y[0] - margin <= p[1] <= self.corridor_y[1] + margin)

    def region_of(self, p) -> str | None:
        """Name of the room containing p, 'corridor', or None outside the floor plan."""
        for room in self.rooms.values():
            if room.contains(p):
                return room.name
        return 'corridor' if self.in_corridor(p) else None

    # -- waypoint graph ---------------------------------------------------------------
    def _build_graph(self):
        cy = 0.5 * sum(self.corridor_y)
        lo, hi = self.corridor_x[0] + CORRIDOR_MARGIN, self.corridor_x[1] - CORRIDOR_MARGIN
        names, pos, edges = [], [], []

        def add(name, p):
            names.append(name)
            pos.append(np.asarray(p, float))
            return len(names) - 1

        dock = add('dock', self.dock)
        chain = [(float(self.dock[0]), dock)]
        for room in self.rooms.values():
            look = add(f'{room.name}_look', room.look)
            door = add(f'{room.name}_door', room.door)
            edges.append((door, look))
            cp = np.array([min(max(room.door[0], lo), hi), cy])
            if np.linalg.norm(cp - room.door) < SAME_POINT:
                chain.append((float(cp[0]), door))
            else:
                c = add(f'{room.name}_corridor', cp)
                edges.append((c, door))
                chain.append((float(cp[0]), c))
        chain.sort()
        for (x0, a), (x1, b) in zip(chain, chain[1:]):
            if abs(x1 - x0) < SAME_POINT:
                raise ConfigError(f'doors of {names[a]} and {names[b]} share a corridor point')
            edges.append((a, b))
        self.node_names: tuple[str, ...] = tuple(names)
        self.positions = np.array(pos)
        self.edges: tuple[tuple[int, int], ...] = tuple(edges)
        length = np.array([np.linalg.norm(self.positions[a] - self.positions[b])
                           for a, b in edges])
        src = np.array([a for a, _ in edges] + [b for _, b in edges])
        dst = np.array([b for _, b in edges] + [a for a, _ in edges])
        n = len(names)
        self.adjacency = csr_matrix((np.concatenate([length, length]), (src, dst)), shape=(n, n))
        self.distance, self._pred = dijkstra(self.adjacency, return_predecessors=True)
        self._points: dict = {}     # (i, j) -> path_points(i, j)

    def node(self, name: str) -> int:
        try:
            return self.node_names.index(name)
        except ValueError:
            raise ConfigError(f'unknown waypoint {name!r}') from None

    def neighbours(self, i: int) -> list[int]:
        row = self.adjacency.getrow(i)
        return sorted(int(j) for j in row.indices)

    def edge_length(self, i: int, j: int) -> float:
        return float(np.linalg.norm(self.positions[i] - self.positions[j]))

    def path(self, i: int, j: int) -> list[int]:
        """Shortest waypoint path from node i to node j (inclusive)."""
        out = [j]
        while out[-1] != i:
            prev = int(self._pred[i, out[-1]])
            if prev < 0:
                raise ValueError(f'no path from {self.node_names[i]} to {self.node_names[j]}')
            out.append(prev)
        return out[::-1]

    def path_points(self, i: int, j: int) -> tuple:
        """The waypoints of :meth:`path` as ((x, y), …) floats, kept per pair: the runtime
        checks every pose of a move against it (projection, horizon, monitor)."""
        pts = self._points.get((i, j))
        if pts is None:
            pts = self._points[i, j] = tuple(
                (float(x), float(y)) for x, y in self.positions[self.path(i, j)])
        return pts

    def nearest_node(self, p) -> int | None:
        """Waypoint nearest to p among those in p's region, None outside the plan."""
        region = self.region_of(p)
        if region is None:
            return None
        if region == 'corridor':
            cands = [i for i, n in enumerate(self.node_names)
                     if n == 'dock' or n.endswith('_corridor')
                     or (n.endswith('_door') and self.in_corridor(self.positions[i]))]
        else:
            cands = [self.node(f'{region}_look'), self.node(f'{region}_door')]
        d = np.linalg.norm(self.positions[cands] - np.asarray(p, float), axis=1)
        return int(cands[int(np.argmin(d))])
