"""Benchmark of one θ/τ step (``Switcher.step``): median and p99 latency.

Cases: (a) bundle-sized, N = 3 candidates, p ∈ R^3, 3 guarantees (target < 20 µs);
(b) N = 100 candidates, p ∈ R^10 (target < 100 µs).  Random cost matrices, regions
(6)–(7) at Proposition 1's ε, random W_i and F_j over S states; the played transitions
and beliefs are random, so V fills and switches do happen.  Each case is timed with the
stacked-polytope chooser (``Switcher(...)`` from arrays) and with the structured one a bundle
gives (``Chooser.from_costs``).  If the service-robot bundle exists it is timed too.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

from rsr_ros import domains
from rsr_ros.bundle import format as bundles
from rsr_ros.core.polytopes import Chooser, halfspaces, proposition1_epsilon
from rsr_ros.core.switching import Switcher

#: Per-step latency targets (µs) for the two cases.
TARGET_US = {'bundle_sized': 20.0, 'large': 100.0}
#: (N candidates, dim p, guarantees, game states) per case.
CASES = {'bundle_sized': (3, 3, 3, 2000), 'large': (100, 10, 3, 2000)}


def _problem(N: int, dim: int, goals: int, S: int, seed: int):
    rng = np.random.default_rng(seed)
    cand = rng.dirichlet(np.ones(dim), size=N)
    R = rng.uniform(1.0, 50.0, size=(4 * N, dim))
    C = R[np.argmin(cand @ R.T, axis=1)]               # each candidate's optimal row
    ell = R.min(axis=0)
    eps = proposition1_epsilon(C, ell, cand)
    W = [rng.random(S) < 0.9 for _ in range(N)]
    F = [rng.random(S) < 0.2 for _ in range(goals)]
    return C, ell, eps, W, F, rng


def _time_steps(sw: Switcher, S: int, dim: int, steps: int, rng) -> dict:
    ps = rng.dirichlet(np.ones(dim), size=1024)
    gs = rng.integers(0, S, size=1025).tolist()
    sw.reset(gs[0], ps[0])
    clock = time.perf_counter_ns
    out = np.empty(steps)
    switches = 0
    for k in range(steps):
        j = k % 1024
        t0 = clock()
        d = sw.step(gs[j], 0, 0, gs[j + 1], ps[j])
        out[k] = (clock() - t0) / 1e3
        switches += d.switched
    return {'median_us': round(float(np.median(out)), 2),
            'p99_us': round(float(np.percentile(out, 99)), 2),
            'steps': steps, 'switch_fraction': round(switches / steps, 4)}


def _bundle_case(steps: int) -> dict | None:
    path = bundles.default_path('service_robot')
    if not os.path.exists(path):
        return None
    b = bundles.load(path)
    sw = Switcher.from_bundle(b)
    res = _time_steps(sw, b.num_states, len(b['labels']), steps, np.random.default_rng(7))
    res.update(N=sw.N, dim_p=len(b['labels']), guarantees=sw.n, states=b.num_states,
               target_us=TARGET_US['bundle_sized'])
    res['vs_resynthesis'] = _step_vs_resynthesis(sw, b, repeats=3 if steps < 10000 else 10)
    return res


def _step_vs_resynthesis(sw: Switcher, b, repeats: int) -> dict:
    """One θ/τ step and one exact re-synthesis at the same p, side by side (the paper's point)."""
    robot = domains.get(b['domain'])
    robot.win  # the winning region is computed once per domain, not per p
    p = np.array([0.6, 0.3, 0.1])
    g = robot.round_start
    sw.reset(g, p)
    step, resynth = [], []
    for _ in range(repeats):
        for _ in range(100):
            t0 = time.perf_counter_ns()
            sw.step(g, 0, 0, g, p)
            step.append((time.perf_counter_ns() - t0) / 1e3)
        t0 = time.perf_counter_ns()
        robot.synthesize(p)
        resynth.append((time.perf_counter_ns() - t0) / 1e3)
    step_us, resynth_us = float(np.median(step)), float(np.median(resynth))
    return {'p': p.tolist(), 'step_median_us': round(step_us, 2),
            'resynthesis_median_us': round(resynth_us, 1),
            'ratio_resynthesis_over_step': round(resynth_us / step_us, 1)}


def run(quick: bool = False) -> dict:
    """Median/p99 of one step per case and chooser; JSON-able."""
    steps = 3000 if quick else 30000
    results = {}
    for name, (N, dim, goals, S) in CASES.items():
        C, ell, eps, W, F, rng = _problem(N, dim, goals, S, seed=len(name))
        polys = halfspaces(C, ell, eps)
        stacked = Switcher(polys, W, F, C)
        structured = Switcher(polys, W, F, C, chooser=Chooser.from_costs(C, ell, eps))
        results[name] = {
            'N': N, 'dim_p': dim, 'guarantees': goals, 'states': S,
            'target_us': TARGET_US[name],
            'stacked_chooser': _time_steps(stacked, S, dim, steps, np.random.default_rng(1)),
            'structured_chooser': _time_steps(structured, S, dim, steps,
                                              np.random.default_rng(1)),
        }
    robot = _bundle_case(steps)
    if robot is not None:
        results['service_robot_bundle'] = robot
    return results


if __name__ == '__main__':
    print(json.dumps(run(quick=True), indent=2))
