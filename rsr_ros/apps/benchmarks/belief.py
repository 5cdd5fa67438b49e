"""Benchmark of the belief filter: time of one observe() (target < 50 µs) and end_round()."""
from __future__ import annotations

import json
import time

import numpy as np

from rsr_ros.runtime.belief import BeliefFilter, ROOMS

#: The per-observation latency the belief node must stay below (µs).
TARGET_US = 50.0


def _time_calls(fn, args_list) -> np.ndarray:
    """Wall time (µs) of ``fn(*args)`` for each args, one perf_counter_ns pair per call."""
    out = np.empty(len(args_list))
    clock = time.perf_counter_ns
    for k, args in enumerate(args_list):
        t0 = clock()
        fn(*args)
        out[k] = (clock() - t0) / 1e3
    return out


def run(quick: bool = False) -> dict:
    """Median and p99 of one ``observe()`` and one ``end_round()`` on the 3 candidate rooms."""
    n = 2_000 if quick else 50_000
    rng = np.random.default_rng(0)
    filt = BeliefFilter(ROOMS)
    # Mostly "not seen" looks (as in a real search); reset the posterior every 8 looks so it
    # never collapses to a point mass, which keeps every call doing the same work.
    looks = [(ROOMS[int(i)], bool(s)) for i, s in
             zip(rng.integers(0, len(ROOMS), n), rng.random(n) < 0.2)]
    observe = np.empty(n)
    for start in range(0, n, 8):
        filt.end_round(ROOMS[start % len(ROOMS)])
        observe[start:start + 8] = _time_calls(filt.observe, looks[start:start + 8])
    end_round = _time_calls(filt.end_round, [(ROOMS[int(i)],) for i in
                                             rng.integers(0, len(ROOMS), n // 8)])
    return {
        'rooms': len(ROOMS),
        'calls': n,
        'observe_us': {'median': float(np.median(observe)),
                       'p99': float(np.quantile(observe, 0.99))},
        'end_round_us': {'median': float(np.median(end_round)),
                         'p99': float(np.quantile(end_round, 0.99))},
        'target_us': TARGET_US,
        'observe_p99_meets_target': bool(np.quantile(observe, 0.99) < TARGET_US),
    }


if __name__ == '__main__':
    print(json.dumps(run(), indent=2))
