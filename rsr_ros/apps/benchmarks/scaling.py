"""Benchmark: exact cost-optimal synthesis for the service robot against the number c of
candidate rooms, the knowledge DP (``rsr_ros.domains.service_robot.knowledge_dp``)
beside the explicit dense game (``ServiceRobot`` + ``core.gr1`` + ``core.optimal``).

Each (method, c) runs in its own subprocess, so its peak resident memory
(``resource.getrusage``, ``ru_maxrss``; ``baseline_rss_mb`` is the interpreter with the
imports, before the work) is its own; the time is build + solve of C*(p) at the uniform p
(one strategy); the explicit method computes its winning region with ``core.gr1``.
Rooms: ``rsr_ros.domains.service_robot.apartment.scaling_config`` (the packaged plan up to
c = 8, a generated 10-room plan beyond).  Where both methods run, their
C* must agree bit for bit.  Plot: bench/scaling.png.
"""
from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
import warnings

from rsr_ros.apps import executor, progress
from rsr_ros.apps.plots.scaling import plot
from rsr_ros.domains.service_robot import ServiceRobot
from rsr_ros.domains.service_robot.apartment import scaling_config
from rsr_ros.domains.service_robot.knowledge_dp import KnowledgeDP

#: Candidate-room counts per method (full run, quick run).
DP_ROOMS, DP_ROOMS_QUICK = tuple(range(3, 11)), (3, 4, 5, 6, 8)
EXPLICIT_ROOMS, EXPLICIT_ROOMS_QUICK = (3, 4, 5, 6), (3, 4)
#: The brief's targets on the 2-core machine: c = 8 under 10 s, c = 10 under 60 s, < 4 GB.
TARGET_S = {8: 10.0, 10: 60.0}
TARGET_MB = 4096.0
#: A subprocess run gives up after this long (s).
CHILD_TIMEOUT_S = 900
PLOT = os.path.join('bench', 'scaling.png')


def measure(method: str, c: int) -> dict:
    """Build and solve in this process (the subprocess side); JSON-able facts."""
    warnings.simplefilter('ignore')        # the premise warning: expected beyond c = 3
    cfg = scaling_config(c)
    p = cfg['candidates'][0]
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    t0 = time.perf_counter()
    if method == 'dp':
        robot = ServiceRobot(cfg, f'scaling c={c}', build=False)
        res = KnowledgeDP(robot).solve(p)
        value, size = res.value, {'knowledge_states': len(res.knowledge),
                                  'graph_vertices': res.vertices, 'sweeps': res.sweeps}
    else:
        robot = ServiceRobot(cfg, f'scaling c={c}')
        robot.__dict__['win'] = robot.gr1_winning_region()     # the generic fixpoint
        value = robot.optimum(p)
        size = {'game_states': robot.game.num_states, 'winning_states': int(robot.win.sum())}
    seconds = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {'method': method, 'c': c, 'seconds': round(seconds, 3), 'value': value,
            'peak_rss_mb': round(peak, 1), 'baseline_rss_mb': round(rss0, 1),
            'waypoints': len(robot.floorplan.node_names), **size}


def _child(method: str, c: int) -> dict:
    code = ('import json, sys; from rsr_ros.apps.benchmarks.scaling import measure; '
            f'print(json.dumps(measure({method!r}, {c})))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=CHILD_TIMEOUT_S, check=False)
    if out.returncode:
        return {'method': method, 'c': c, 'error': out.stderr.strip().splitlines()[-1:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def point(task) -> dict:
    """One sweep point ``(method, c)``, measured in its own subprocess."""
    return _child(*task)


def run(quick: bool = False, scheduler: str | None = None) -> dict:
    """Time and peak memory against c for both methods; the plot; the agreement.  The
    points run one after another here, or side by side on the Dask ``scheduler``."""
    points = [('dp', c) for c in (DP_ROOMS_QUICK if quick else DP_ROOMS)]
    points += [('explicit', c) for c in (EXPLICIT_ROOMS_QUICK if quick else EXPLICIT_ROOMS)]
    with progress.Progress('scaling', len(points), 'points') as bar:
        rows = executor.run(point, points, jobs=1, scheduler=scheduler, progress=bar,
                            done=lambda i, row: bar.update(1, key=i)).results
    dp = {r['c']: r for r in rows if r['method'] == 'dp' and 'value' in r}
    ex = {r['c']: r for r in rows if r['method'] == 'explicit' and 'value' in r}
    agree = {c: dp[c]['value'] == ex[c]['value'] for c in sorted(set(dp) & set(ex))}
    targets = {c: {'target_s': t, 'seconds': dp[c]['seconds'], 'met': dp[c]['seconds'] < t
                   and dp[c]['peak_rss_mb'] < TARGET_MB} for c, t in TARGET_S.items() if c in dp}
    os.makedirs(os.path.dirname(PLOT), exist_ok=True)
    plot(rows, PLOT)
    return {'rows': rows, 'bit_for_bit_agreement': {str(c): v for c, v in agree.items()},
            'targets': {str(c): v for c, v in targets.items()}, 'target_mb': TARGET_MB,
            'plot': PLOT, 'p': 'uniform over the candidate rooms',
            'rooms': ('c <= 8: the packaged plan; c > 8: '
                      'domains.service_robot.apartment.apartment(c)')}
