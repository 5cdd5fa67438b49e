"""Benchmark of the runtime strategy library: the worker's latency per synthesis, and the θ/τ
step while a synthesis runs.

The worker (``rsr_ros.runtime.worker.SynthesisWorker``, a spawned process) runs the demo
domain's own ``synthesize(p)`` with the checker and both cost rows at random beliefs; per
request: the wall time from submit to the outcome in this process, and the worker's own wall
and CPU time.  Its start-up (imports, building the game) is reported apart.  The θ/τ step
(``Switcher.step``, as ``benchmarks/switching`` times it) is timed on the bundle's N = 3
strategies idle and while the worker synthesizes (the robot's situation), side by side, and
on the set grown by the learned strategies (θ/τ over the library's S_k, ``Switcher.regrown``).
"""
from __future__ import annotations

import os
import time

import numpy as np

from rsr_ros import domains
from rsr_ros.bundle import format as bundles
from rsr_ros.core.library import Held, offline_held, strategy_hash, StrategyLibrary
from rsr_ros.core.switching import Switcher
from rsr_ros.runtime.worker import OK, Request, SynthesisWorker, WorkerSpec

#: The domain ``rsr demo`` runs (the comparison's game).
DOMAIN = 'service_robot_robust'
#: Goal for the step's p99 while a synthesis runs (µs, N = 3).
TARGET_P99_US = 100.0
#: Steps timed per window (idle, or while one synthesis runs).
STEPS = 20000


def _steps(sw: Switcher, rng, until=None, steps: int = STEPS) -> np.ndarray:
    """Per-step latency (µs) of ``steps`` θ/τ steps at random states and beliefs; with
    ``until`` (a callable), stop as soon as it says so (the synthesis finished)."""
    S, n = sw.tables.S, sw.chooser.n
    ps = rng.dirichlet(np.ones(n), size=1024)
    gs = rng.integers(0, S, size=1025).tolist()
    sw.reset(gs[0], ps[0])
    clock = time.perf_counter_ns
    out = []
    for k in range(steps):
        j = k % 1024
        t0 = clock()
        sw.step(gs[j], 0, 0, gs[j + 1], ps[j])
        out.append((clock() - t0) / 1e3)
        if until is not None and k % 256 == 0 and until():
            break
    return np.array(out)


def _stats(us: np.ndarray) -> dict:
    return {'median_us': round(float(np.median(us)), 2),
            'p99_us': round(float(np.percentile(us, 99)), 2), 'steps': int(us.size)}


def run(quick: bool = False) -> dict:
    rng = np.random.default_rng(17)
    domain = domains.get(DOMAIN)
    bundle = bundles.load(bundles.default_path(DOMAIN))
    sw = Switcher.from_bundle(bundle)
    worker = SynthesisWorker(WorkerSpec(domain.name, domain.config_path), supersede=False)
    points = rng.dirichlet(np.ones(len(domain.labels)), size=2 if quick else 5)
    latency, busy, learned = [], [], []
    try:
        t0 = time.perf_counter()
        worker.submit([Request(0, tuple(points[0]))])
        first = worker.wait()
        startup = time.perf_counter() - t0 - first[0].seconds
        for k, p in enumerate(points[1:], start=1):
            done = []

            def finished():
                done.extend(worker.collect())
                return bool(done)
            t0 = time.perf_counter()
            worker.submit([Request(k, tuple(float(v) for v in p))])
            while not done:             # the step runs while the worker synthesizes
                busy.append(_steps(sw, rng, finished))
            o = done[0]
            latency.append({'p': [round(float(v), 4) for v in p], 'status': o.status,
                            'wall_s': round(time.perf_counter() - t0, 3),
                            'worker_wall_s': round(o.seconds, 3),
                            'worker_cpu_s': round(o.cpu_seconds, 3)})
            if o.status == OK:
                learned.append(o)
    finally:
        worker.close()
    idle = _steps(sw, rng)
    grown = None
    if learned:
        ids = [strategy_hash(bundle.strategy(i)) for i in range(len(bundle['strategies']))]
        lib = StrategyLibrary(offline_held(bundle.C, bundle.P, ids), bundle.ell,
                              float(bundle['epsilon']))
        winning = [bundle.winning(i) for i in range(len(ids))]
        for o in learned:
            row = np.asarray(o.message['costs'], dtype=float)
            if lib.duplicate(row) is None:
                lib.add(Held(o.message['id'], np.asarray(o.p), row, False), 0)
                winning.append(o.winning)
        big = sw.regrown(winning, lib.C, lib.chooser)
        grown = {'N': big.N, **_stats(_steps(big, rng))}
    busy_us = np.concatenate(busy) if busy else np.array([np.nan])
    walls = [x['worker_wall_s'] for x in latency]
    return {
        'domain': DOMAIN, 'worker_startup_s': round(startup, 2),
        'synthesis': latency,
        'synthesis_wall_s_median': round(float(np.median(walls)), 3) if walls else None,
        'step_idle': {'N': sw.N, **_stats(idle)},
        'step_during_synthesis': {'N': sw.N, **_stats(busy_us)},
        'step_grown': grown, 'target_p99_us': TARGET_P99_US,
        'load_average_1min': round(os.getloadavg()[0], 2),    # a shared machine: say so
    }
