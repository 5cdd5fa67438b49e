"""Benchmark: the closed-loop demo's game, as ``rsr demo`` plays it, and how fast it runs.

``run(quick)``, 30 rounds (quick: 3), seed 1, the demo's game (``engine.DEMO_DOMAIN``: misses,
reserve, idle drain): the in-process engine (switching policy) — simulated seconds per wall
second — and, when switcher_node is installed, the four-process ROS loop exactly as
``rsr demo --only loop`` runs it (``compare.run_loop``: lock-stepped, the library on) with
its replay and report (``report.analyse``: every decision reproduced, C*(p) per round).
The loop's log stays in ``runs/bench-demo/<time>/`` (to compare, field by field, with a run
under load).
"""
from __future__ import annotations

import importlib.util
import json
import os
import sys
import time

from rsr_ros import domains
from rsr_ros.apps import progress
from rsr_ros.apps.loop import compare, engine
from rsr_ros.apps.plots import report

#: Where the benchmark's ROS loop logs go (runs/ is not committed).
RUNS_DIR = os.path.join('runs', 'bench-demo')


def run(quick: bool = False) -> dict:
    rounds, seed = (3 if quick else 30), 1
    domain = domains.get(engine.DEMO_DOMAIN)
    t0 = time.perf_counter()
    with progress.Progress('engine', rounds) as bar:
        r = engine.Engine('switching', seed=seed, rounds=rounds, domain=domain).run(progress=bar)
    out = {'rounds': rounds, 'seed': seed, 'domain': domain.name,
           'engine': {'policy': 'switching', 'wall_s': time.perf_counter() - t0,
                      'sim_s': r.sim_time, 'real_time_factor': r.sim_time / r.wall_time,
                      'steps': r.steps, 'us_per_step': 1e6 * r.wall_time / max(1, r.steps),
                      'mean_time_to_find': r.mean_time_to_find}}
    if importlib.util.find_spec('rsr_ros.nodes.switcher_node') is None:
        out['ros_loop'] = {'skipped': 'rsr_ros.nodes.switcher_node is not installed'}
        return out
    folder = os.path.join(RUNS_DIR, time.strftime('%Y%m%d-%H%M%S'))
    info = compare.run_loop(folder, rounds, seed)
    t0 = time.perf_counter()
    summary = report.analyse(info['mcap'])
    out['ros_loop'] = {'policy': 'library', 'lock_step': info.get('lock_step'),
                       'wall_s': info['wall_time'],
                       'sim_s': info.get('sim_time'),
                       'real_time_factor': (info['sim_time'] / info['wall_time']
                                            if info.get('sim_time') else None),
                       'replay_s': time.perf_counter() - t0,
                       'replay_ok': summary['replay']['ok'],
                       'decisions': summary['replay']['decisions'],
                       'rounds': summary['rounds'],
                       'mean_time_to_find': summary['mean_time_to_find'],
                       'violations': summary['violations']['total'], 'log': info['mcap']}
    return out


if __name__ == '__main__':
    print(json.dumps(run('--quick' in sys.argv), indent=1))
