"""Benchmark of τ's choice min{i | p ∈ S_i}: N = 100 candidates, n = 10 (target < 100 µs).

Three implementations side by side on the same query points: the per-polytope loop
(``region_of``), the stacked matmul ``Chooser(polys)`` and ``Chooser.from_costs``, which
uses the structure of (6)–(7).  Their answers are compared on every query.  Also times
the coverage LP and ε_min (cutting planes) on the same synthetic problem.
"""
from __future__ import annotations

import time

import numpy as np

from rsr_ros.core import cover
from rsr_ros.core.polytopes import Chooser, halfspaces, proposition1_epsilon, region_of

#: The per-call latency the switcher must stay below (µs).
TARGET_US = 100.0
#: Problem size of the benchmark.
N, DIM, STRATEGIES = 100, 10, 400


def _problem(seed: int = 0):
    """Strategies R (C*(p) = min_k R[k]·p), candidates, their optimal rows, ℓ, oracle."""
    rng = np.random.default_rng(seed)
    R = rng.uniform(1.0, 50.0, size=(STRATEGIES, DIM))
    cand = rng.dirichlet(np.ones(DIM), size=N)
    C = R[np.argmin(cand @ R.T, axis=1)]
    return R, C, R.min(axis=0), cand, (lambda p: R[int(np.argmin(R @ p))])


def _time_calls(fn, points) -> np.ndarray:
    out = np.empty(len(points))
    clock = time.perf_counter_ns
    for k, p in enumerate(points):
        t0 = clock()
        fn(p)
        out[k] = (clock() - t0) / 1e3
    return out


def _first(polys):
    def f(p):
        r = region_of(polys, p)
        return r[0] if r else None
    return f


def run(quick: bool = False) -> dict:
    """Median / p99 µs per τ choice for the three implementations, plus LP timings."""
    m = 300 if quick else 5_000
    R, C, ell, cand, oracle = _problem()
    eps = proposition1_epsilon(C, ell, cand)
    polys = halfspaces(C, ell, eps)
    rng = np.random.default_rng(1)
    # half the queries near candidates (inside some S_i), half uniform on the simplex
    near = cand[rng.integers(0, N, m // 2)] + rng.normal(0, 0.01, (m // 2, DIM))
    near = np.clip(near, 0, None)
    points = np.vstack([near / near.sum(axis=1, keepdims=True),
                        rng.dirichlet(np.ones(DIM), m - m // 2)])
    stacked, structured = Chooser(polys), Chooser.from_costs(C, ell, eps)
    loop = _first(polys)
    n_loop = min(m, 300)
    answers = [(stacked.first(p), structured.first(p)) for p in points]
    agree = sum(a == b for a, b in answers)
    agree_loop = sum(loop(p) == answers[k][0] for k, p in enumerate(points[:n_loop]))
    times = {'loop': _time_calls(loop, points[:n_loop]),
             'stacked': _time_calls(stacked.first, points),
             'structured': _time_calls(structured.first, points)}
    t0 = time.perf_counter()
    gap, _ = cover.coverage_gap(C, ell)
    t_gap = time.perf_counter() - t0
    t0 = time.perf_counter()
    eps_min, _, rows = cover.epsilon_min(ell, oracle, C)
    t_emin = time.perf_counter() - t0
    med = {k: float(np.median(v)) for k, v in times.items()}
    return {
        'N': N, 'n': DIM, 'queries': m, 'target_us': TARGET_US,
        'in_union_fraction': float(np.mean([a is not None for a, _ in answers])),
        'median_us': med,
        'p99_us': {k: float(np.percentile(v, 99)) for k, v in times.items()},
        'speedup_vs_loop': {k: med['loop'] / med[k] for k in ('stacked', 'structured')},
        'meets_target': bool(min(med['stacked'], med['structured']) < TARGET_US),
        'agreement': {'stacked_vs_structured': agree / m, 'stacked_vs_loop': agree_loop / n_loop},
        'coverage_lp': {'gap': gap, 'epsilon': eps, 'seconds': t_gap},
        'epsilon_min': {'value': eps_min, 'rows': int(len(rows)), 'seconds': t_emin},
    }
