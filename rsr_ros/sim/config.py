"""Simulator settings: the service-robot YAML (floor plan, robot, battery, human) plus the
simulator's own parameters (time step, sensing rates, the human's schedule).

The floor plan is the one in ``config/service_robot.yaml`` (one source of truth); the
simulator-only numbers come from ``config/sim_node.yaml`` or keyword overrides.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
import os

import numpy as np
import yaml

from rsr_ros.domains.config import config_dir, load_yaml, need, nonnegative, point, positive
from rsr_ros.domains.service_robot.floorplan import FloorPlan
from rsr_ros.domains.service_robot.robot import check_robot
from rsr_ros.errors import ConfigError
from rsr_ros.sim.failures import FailureRates

#: Probabilities of a schedule entry must sum to 1 within this.
PROB_SUM_TOL = 1e-6
#: Navigator modes: the waypoint graph, or free-space planning (Nav2-like).
NAVIGATION_MODES = ('waypoints', 'planner')
#: Most laser rays per scan.
MAX_RAYS = 3600


@dataclass(frozen=True)
class ScheduleEntry:
    """From round ``from_round`` on, the human is in candidate room j with probability p[j]."""

    from_round: int
    p: tuple[float, ...]


def parse_schedule(value, n_rooms: int, where: str = 'schedule') -> tuple[ScheduleEntry, ...]:
    """A schedule from a list of ``{from_round, p}`` mappings (or its YAML text)."""
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value) if value.strip() else []
        except yaml.YAMLError:
            raise ConfigError(f'{where} is not valid YAML: {value!r}') from None
    if not isinstance(value, list) or not value:
        raise ConfigError(f'{where} must be a non-empty list of {{from_round, p}}, got {value!r}')
    out = []
    for k, entry in enumerate(value):
        w = f'{where}[{k}]'
        start = need(entry, 'from_round', int, w)
        p = need(entry, 'p', list, w)
        if len(p) != n_rooms or not all(isinstance(q, (int, float)) and not isinstance(q, bool)
                                        and q >= 0 for q in p):
            raise ConfigError(f'{w}.p must be {n_rooms} non-negative numbers, got {p!r}')
        if abs(sum(p) - 1.0) > PROB_SUM_TOL:
            raise ConfigError(f'{w}.p must sum to 1, got {p!r} (sum {sum(p)})')
        if start < 0 or (out and start <= out[-1].from_round):
            raise ConfigError(f'{w}.from_round must be >= 0 and increasing, got {start}')
        out.append(ScheduleEntry(start, tuple(float(q) for q in p)))
    if out[0].from_round != 0:
        raise ConfigError(f'{where}[0].from_round must be 0, got {out[0].from_round}')
    return tuple(out)


@dataclass(frozen=True)
class RobotParams:
    urdf: str
    wheel_radius: float
    wheel_separation: float
    max_speed: float
    nav_speed: float
    radius: float


@dataclass(frozen=True)
class BatteryParams:
    capacity: float
    drain_per_metre: float
    drain_per_second: float
    charge_per_second: float


#: Bullet sub-steps per step by default, with ground-truth odometry and with encoders.
SUBSTEPS_TRUTH, SUBSTEPS_ENCODERS = 1, 2


@dataclass(frozen=True)
class SimParams:
    """Simulator-only parameters (``config/sim_node.yaml``); defaults are the documented ones."""

    time_step: float = 0.02          # s of simulated time per Simulation.step()
    physics_substeps: int | None = None     # bullet sub-steps per step; None: see substeps
    missed_detection: float = 0.0    # P(not seen | human visible)
    false_alarm: float = 0.0         # P(seen | human not visible)
    sensing_range: float = 4.0       # m
    sensor_height: float = 0.18      # m above the floor (TurtleBot3 LDS)
    dock_radius: float = 0.15        # m: charging when this close to the dock and stopped
    encoder_noise: float = 0.0       # relative std-dev of wheel-encoder increments; 0 = truth
    schedule: tuple[ScheduleEntry, ...] = ()
    navigation: str = 'waypoints'    # 'waypoints' (graph) or 'planner' (free space, pathnav)
    fail_abort: float = 0.0          # P(an injected abort) per goal, planner mode
    fail_detour: float = 0.0         # P(an injected detour) per goal, planner mode
    fail_stall: float = 0.0          # P(an injected stall) per goal, planner mode
    stall_duration: float = 5.0      # s an injected stall lasts
    scan_rate: float = 0.0           # Hz of simulated time of laser scans; 0 = no laser
    scan_rays: int = 360             # rays per scan
    scan_range: float = 3.5          # m, laser range_max

    @property
    def substeps(self) -> int:
        """Bullet sub-steps per step: ``physics_substeps`` if set, else one with ground-truth
        odometry (travel times within 0.2 s of two sub-steps, at ~2/3 of the CPU) and two
        with wheel-encoder dead reckoning (at 50 Hz the wheels slip more: it drifts
        metres; docs/sim.md)."""
        if self.physics_substeps is not None:
            return self.physics_substeps
        return SUBSTEPS_TRUTH if self.encoder_noise == 0.0 else SUBSTEPS_ENCODERS

    @property
    def failures(self) -> FailureRates:
        return FailureRates(self.fail_abort, self.fail_detour, self.fail_stall,
                            self.stall_duration)

    def validate(self, n_rooms: int) -> 'SimParams':
        checks = [('time_step', 0 < self.time_step <= 0.1),
                  ('physics_substeps', self.physics_substeps is None or (
                      isinstance(self.physics_substeps, int)
                      and 1 <= self.physics_substeps <= 50)),
                  ('missed_detection', 0 <= self.missed_detection <= 1),
                  ('false_alarm', 0 <= self.false_alarm <= 1),
                  ('sensing_range', self.sensing_range > 0),
                  ('sensor_height', self.sensor_height > 0),
                  ('dock_radius', self.dock_radius > 0),
                  ('encoder_noise', 0 <= self.encoder_noise < 1),
                  ('navigation', self.navigation in NAVIGATION_MODES),
                  ('scan_rate', 0 <= self.scan_rate < float('inf')),
                  ('scan_rays', isinstance(self.scan_rays, int) and 1 <= self.scan_rays
                   <= MAX_RAYS),
                  ('scan_range', 0 < self.scan_range < float('inf'))]
        for name, ok in checks:
            if not ok:
                raise ConfigError(f'sim parameter {name} out of range: {getattr(self, name)!r}')
        self.failures.validate()
        if self.failures.enabled and self.navigation != 'planner':
            raise ConfigError('injected navigation failures (fail_abort, fail_detour, '
                              "fail_stall) need navigation 'planner'")
        if not self.schedule:
            uniform = [1.0 / n_rooms] * n_rooms
            return replace(self, schedule=(ScheduleEntry(0, tuple(uniform)),))
        if any(len(e.p) != n_rooms for e in self.schedule):
            raise ConfigError(f'sim parameter schedule: every p needs {n_rooms} entries')
        return self


@dataclass(frozen=True)
class SimConfig:
    """Everything a :class:`~rsr_ros.sim.simulation.Simulation` is built from."""

    floorplan: FloorPlan
    robot: RobotParams
    battery: BatteryParams
    candidate_rooms: tuple[str, ...]
    spots: dict[str, np.ndarray]
    sim: SimParams = field(default_factory=SimParams)
    config_folder: str = ''

    @classmethod
    def load(cls, path: str | None = None, **sim_overrides) -> 'SimConfig':
        """Read ``service_robot.yaml`` (default: the packaged one); keywords set SimParams."""
        path = path or os.path.join(config_dir(), 'service_robot.yaml')
        data = load_yaml(path)
        return cls.from_dict(data, os.path.dirname(os.path.abspath(path)), **sim_overrides)

    @classmethod
    def from_dict(cls, data: dict, folder: str, **sim_overrides) -> 'SimConfig':
        fp = FloorPlan(need(data, 'floorplan', dict, 'service_robot'))
        r = need(data, 'robot', dict, 'service_robot')
        robot = RobotParams(need(r, 'urdf', str, 'robot'), **check_robot(r))
        b = need(data, 'battery', dict, 'service_robot')
        battery = BatteryParams(positive(b, 'capacity', 'battery'),
                                nonnegative(b, 'drain_per_metre', 'battery'),
                                nonnegative(b, 'drain_per_second', 'battery'),
                                positive(b, 'charge_per_second', 'battery'))
        h = need(data, 'human', dict, 'service_robot')
        rooms = tuple(need(h, 'candidate_rooms', list, 'human'))
        spots_cfg = need(h, 'spots', dict, 'human')
        spots = {}
        for room in rooms:
            if room not in fp.rooms:
                raise ConfigError(f'config key human.candidate_rooms: unknown room {room!r}')
            spot = point(spots_cfg.get(room), f'human.spots.{room}')
            if fp.region_of(spot) != room:
                raise ConfigError(f'config key human.spots.{room} {spot.tolist()} '
                                  f'is not in {room}')
            spots[room] = spot
        if 'schedule' in sim_overrides and not isinstance(sim_overrides['schedule'], tuple):
            sim_overrides['schedule'] = parse_schedule(sim_overrides['schedule'], len(rooms))
        try:
            sim = SimParams(**sim_overrides)
        except TypeError as exc:
            raise ConfigError(f'unknown sim parameter: {exc}') from None
        return cls(fp, robot, battery, rooms, spots, sim.validate(len(rooms)), folder)

    def with_sim(self, **sim_overrides) -> 'SimConfig':
        """A copy with some SimParams replaced (schedule may be a list or YAML text)."""
        if 'schedule' in sim_overrides and not isinstance(sim_overrides['schedule'], tuple):
            sim_overrides['schedule'] = parse_schedule(sim_overrides['schedule'],
                                                       len(self.candidate_rooms))
        return replace(self, sim=replace(self.sim, **sim_overrides).validate(
            len(self.candidate_rooms)))

    @property
    def urdf_path(self) -> str:
        return os.path.join(self.config_folder or config_dir(), self.robot.urdf)
