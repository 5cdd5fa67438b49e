"""Benchmark of the service-robot game: build time, size, GR(1) region, per-strategy synthesis.

Times (wall clock, best of ``repeats``) for building the knowledge game, the GR(1)
winning region (computed once per domain and cached), cost-optimal synthesis for each
config candidate, the independent check of that strategy, and C*(p) by re-synthesis.
"""
from __future__ import annotations

import time

import numpy as np

from rsr_ros.core.check import check_strategy
from rsr_ros.core.gr1 import winning_region
from rsr_ros.domains.service_robot import ServiceRobot

#: The per-strategy synthesis time the brief asks for (s) on the 2-core machine.
TARGET_S = 1.0


def _best(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def run(quick: bool = False, config: str | None = None) -> dict:
    """Measure the robot domain built from ``config`` (default: the packaged one)."""
    repeats = 1 if quick else 5
    build_s, robot = _best(lambda: ServiceRobot.from_config(config), repeats)
    win_s, win = _best(lambda: winning_region(robot.game, robot.spec), 1 if quick else 3)
    robot.__dict__['win'] = win                              # fill the cache
    game = robot.game
    per = []
    for p in robot.candidates:
        t_syn, strategy = _best(lambda: robot.synthesize(p), repeats)
        t_chk, res = _best(lambda: check_strategy(game, robot.spec, strategy, win), repeats)
        c = robot.costs(strategy)
        per.append({'p': p.tolist(), 'synthesis_s': round(t_syn, 5), 'check_s': round(t_chk, 5),
                    'checked': bool(res.ok), 'sweeps': strategy.meta['sweeps'],
                    'costs': np.round(c, 4).tolist(), 'expected': round(float(c @ p), 4),
                    'visit_order': robot.visit_order(strategy),
                    'describe': robot.describe(strategy)})
    q = np.array([0.6, 0.3, 0.1])
    opt_s, opt = _best(lambda: robot.optimum(q), repeats)
    return {
        'game': {'states': game.num_states, 'inputs': game.num_inputs,
                 'outputs': game.num_outputs,
                 'transitions': int((robot.spec.sys_safe
                                     & robot.spec.env_safe[:, :, None]).sum()),
                 'winning_states': int(win.sum()), 'battery_levels': robot.battery.B},
        'build_s': round(build_s, 5), 'winning_region_s': round(win_s, 5),
        'strategies': per, 'optimum': {'p': q.tolist(), 'value': round(opt, 4),
                                       'seconds': round(opt_s, 5)},
        'vertex_optimum': np.round(robot.vertex_optimum(), 4).tolist(),
        'target_s': TARGET_S,
        'within_target': all(s['synthesis_s'] < TARGET_S for s in per) and opt_s < TARGET_S,
    }
