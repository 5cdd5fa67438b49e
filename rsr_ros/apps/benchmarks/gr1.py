"""Benchmark of the GR(1) solver, strategy extraction and the SCC checker on ring games."""
from __future__ import annotations

import time

import numpy as np

from rsr_ros.core.check import strategy_region
from rsr_ros.core.game import Game, GR1
from rsr_ros.core.gr1 import solve, synthesize


def ring_game(S: int, seed: int = 0):
    """A ring of S states (step 1 or 2), two goals half a ring apart, two assumptions."""
    rng = np.random.default_rng(seed)
    nxt = np.stack([(np.arange(S) + 1) % S, (np.arange(S) + 2) % S], axis=1)
    game = Game(delta=np.repeat(nxt[:, None, :], 2, axis=1), init=np.arange(S) == 0)
    spec = GR1(env_safe=np.ones((S, 2), bool), sys_safe=np.ones((S, 2, 2), bool),
               assumptions=tuple(rng.random(S) < 0.3 for _ in range(2)),
               guarantees=(np.arange(S) == 0, np.arange(S) == S // 2))
    return game, spec


def run(quick: bool = False) -> dict:
    """Seconds for solve / synthesize / strategy_region per ring size, measured in one run."""
    out = []
    for S in ((100, 300) if quick else (100, 300, 1000)):
        game, spec = ring_game(S)
        t0 = time.perf_counter()
        sol = solve(game, spec)
        t1 = time.perf_counter()
        strat = synthesize(game, spec, require_init=False, solution=sol)
        t2 = time.perf_counter()
        W = strategy_region(game, spec, strat)
        t3 = time.perf_counter()
        out.append({'states': S, 'winning': int(sol.win.sum()),
                    'rings': [len(r) - 1 for r in sol.rings],
                    'solve_s': round(t1 - t0, 4), 'synthesize_s': round(t2 - t1, 4),
                    'check_s': round(t3 - t2, 4),
                    'check_agrees': bool(np.array_equal(W, sol.win))})
    return {'ring_games': out}
