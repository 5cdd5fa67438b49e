"""Benchmark of the simulator's navigators: grid planning time between all decision points,
and the real-time factor of the episode dock → R1 → dock → R4 → dock → R8 → dock with the
waypoint navigator, the planner, and the planner with its 5 Hz laser (quick: dock → R4 →
dock, one repetition).
"""
from __future__ import annotations

import time

from rsr_ros.apps.benchmarks.sim import episode, FULL_EPISODE, QUICK_EPISODE, REPEATS
from rsr_ros.sim.config import SimConfig
from rsr_ros.sim.mapgrid import OccupancyMap
from rsr_ros.sim.planner import GridPlanner

#: The navigator configurations compared (SimParams overrides).
MODES = {'waypoints': {'navigation': 'waypoints'},
         'planner': {'navigation': 'planner'},
         'planner_laser_5hz': {'navigation': 'planner', 'scan_rate': 5.0}}


def plan_times(config: SimConfig) -> dict:
    """Milliseconds per plan over every ordered pair of the dock and the look poses."""
    fp = config.floorplan
    t0 = time.perf_counter()
    grid = OccupancyMap(fp)
    build = time.perf_counter() - t0
    planner = GridPlanner(grid, config.robot.radius)
    names = ['dock'] + [f'{r}_look' for r in fp.rooms]
    pts = [fp.positions[fp.node(n)] for n in names]
    times = []
    for a in pts:
        for b in pts:
            if a is not b:
                t0 = time.perf_counter()
                planner.plan(a, b)
                times.append(time.perf_counter() - t0)
    return {'map_build_ms': round(1e3 * build, 2), 'plans': len(times),
            'plan_ms_mean': round(1e3 * sum(times) / len(times), 2),
            'plan_ms_max': round(1e3 * max(times), 2)}


def run(quick: bool = False) -> dict:
    base = SimConfig.load()
    goals = QUICK_EPISODE if quick else FULL_EPISODE
    out = {'planning': plan_times(base), 'episode': list(goals)}
    for name, overrides in MODES.items():
        runs = [episode(base.with_sim(**overrides), goals)
                for _ in range(1 if quick else REPEATS)]
        best = max(runs, key=lambda r: r['rtf'])
        out[name] = {'rtf': round(best['rtf'], 1), 'step_us': round(best['step_us'], 1),
                     'sim_s': round(best['sim_s'], 2)}
    return out
