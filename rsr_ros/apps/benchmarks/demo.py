"""Benchmark: wall time of the closed-loop demo and the in-process engine's speed.

``run(quick)``: the in-process engine (switching policy, 30 rounds; quick: 3) — simulated
seconds per wall second — and, when switcher_node is installed, the multi-process ROS loop
for the same rounds (its wall time is the ``make demo`` loop time at REAL_TIME_FACTOR).
"""
from __future__ import annotations

import importlib.util
import json
import sys
import tempfile
import time

from rsr_ros.apps import progress
from rsr_ros.apps.loop import engine, launcher


def run(quick: bool = False) -> dict:
    rounds = 3 if quick else 30
    t0 = time.perf_counter()
    with progress.Progress('engine', rounds) as bar:
        r = engine.Engine('switching', seed=1, rounds=rounds).run(progress=bar)
    out = {'rounds': rounds,
           'engine': {'wall_s': time.perf_counter() - t0, 'sim_s': r.sim_time,
                      'real_time_factor': r.sim_time / r.wall_time, 'steps': r.steps,
                      'us_per_step': 1e6 * r.wall_time / max(1, r.steps),
                      'mean_time_to_find': r.mean_time_to_find}}
    if importlib.util.find_spec('rsr_ros.nodes.switcher_node') is None:
        out['ros_loop'] = {'skipped': 'rsr_ros.nodes.switcher_node is not installed'}
        return out
    with tempfile.TemporaryDirectory() as folder, progress.Progress('ROS loop', rounds) as bar:
        info = launcher.run(folder, rounds, seed=1, progress=bar)
    out['ros_loop'] = {'wall_s': info['wall_time'], 'real_time_factor': info['real_time_factor'],
                       'sim_s_expected': r.sim_time}
    return out


if __name__ == '__main__':
    print(json.dumps(run('--quick' in sys.argv), indent=1))
